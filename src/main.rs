fn main() -> std::process::ExitCode {
    vsynth::cli::main()
}
