//! The generated clients as real tests (issue 17): a Python client
//! (`openapi-python-client`, PyPI) and a TypeScript client (`openapi-typescript`
//! types + `openapi-fetch`, npm, pinned in tests/clients/package.json) are
//! generated from the committed `openapi/openapi.json` and each runs a short
//! script against a real server on port 0: upload an asset, submit a
//! `background.median` job, wait for it, fetch its output, read a 422 problem
//! and its `field`. The TypeScript script is type-checked (`tsc --noEmit`)
//! against the generated types first, so a contract change that breaks
//! clients fails here. Missing tools skip with a notice, or fail under
//! `VSYNTH_REQUIRE_ALL=1` (CI installs them: `.ci/run`).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::*;
use vsynth_core::video::OutputFormat;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn clients_dir() -> PathBuf {
    root().join("tests/clients")
}

fn spec() -> PathBuf {
    root().join("openapi/openapi.json")
}

/// Whether `program args` runs and exits 0.
fn runs(program: &str, args: &[&str]) -> bool {
    Command::new(program)
        .args(args)
        .output()
        .is_ok_and(|o| o.status.success())
}

/// Run a command to completion; its output, or a panic naming it.
fn run(cmd: &mut Command, what: &str) -> Output {
    cmd.output()
        .unwrap_or_else(|e| panic!("{what} could not start: {e}"))
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A small procedural Y4M clip in the test dir, the file both scripts upload.
fn clip(t: &TestServer) -> PathBuf {
    let path = t.dir.path().join("clip.y4m");
    write_video(&mut shapes_scene(64, 48, 8), &path, OutputFormat::Y4m);
    path
}

/// Each script prints one `ok <step>` line per step; all must be there.
fn assert_all_steps(out: &str, script: &str) {
    for step in [
        "ok upload ",
        "ok kinds ",
        "ok submit ",
        "ok wait succeeded",
        "ok output background ",
        "ok problem 422 params.step",
    ] {
        assert!(
            out.contains(step),
            "{script} did not report `{step}`:\n{out}"
        );
    }
}

fn smoke_env<'a>(cmd: &'a mut Command, t: &TestServer, clip: &Path) -> &'a mut Command {
    cmd.env("VSYNTH_URL", t.url(""))
        .env("VSYNTH_KEY", &t.server.key)
        .env("VSYNTH_CLIP", clip)
}

#[tokio::test]
async fn the_generated_python_client_uploads_submits_waits_fetches_and_reads_a_problem() {
    let have = runs("python3", &["-m", "openapi_python_client", "--version"]);
    if !vsynth_core::testing::require(
        "python3 with openapi-python-client (pip install openapi-python-client)",
        have,
    ) {
        return;
    }
    let t = TestServer::start();
    let clip = clip(&t);
    // Generate into the test's temporary dir (nothing generated is committed).
    let package = t.dir.path().join("py/vsynth_client");
    let gen = run(
        Command::new("python3")
            .args(["-m", "openapi_python_client", "generate"])
            .arg("--path")
            .arg(spec())
            .args(["--meta", "none", "--overwrite"])
            .arg("--config")
            .arg(clients_dir().join("python-client.yaml"))
            .arg("--output-path")
            .arg(&package),
        "openapi-python-client",
    );
    let log = text(&gen);
    assert!(gen.status.success(), "generation failed:\n{log}");
    // The generator drops what it cannot model (with a warning) and still
    // exits 0: any warning is a schema that clients do not get.
    assert!(
        !log.contains("Warning") && !log.contains("Unable to"),
        "openapi-python-client could not use all of the document:\n{log}"
    );
    assert!(package.join("api/jobs/create_job.py").is_file(), "{log}");

    let out = run(
        smoke_env(&mut Command::new("python3"), &t, &clip)
            .arg(clients_dir().join("python_smoke.py"))
            .env("PYTHONPATH", package.parent().expect("a parent")),
        "python3",
    );
    let log = text(&out);
    assert!(out.status.success(), "python_smoke.py failed:\n{log}");
    eprintln!("python_smoke.py:\n{log}");
    assert_all_steps(&log, "python_smoke.py");
}

/// Generate the TypeScript types from `spec` into tests/clients/generated and
/// type-check ts_smoke.ts against them.
fn generate_and_type_check(spec: &Path) -> (Output, Output) {
    let gen = run(
        Command::new("node")
            .current_dir(clients_dir())
            .arg("generate.mjs")
            .arg(spec)
            .arg("generated/vsynth.d.ts"),
        "node generate.mjs",
    );
    assert!(
        gen.status.success(),
        "openapi-typescript failed:\n{}",
        text(&gen)
    );
    let tsc = run(
        Command::new("node").current_dir(clients_dir()).args([
            "node_modules/typescript/bin/tsc",
            "-p",
            ".",
        ]),
        "tsc",
    );
    (gen, tsc)
}

#[tokio::test]
async fn the_generated_typescript_client_type_checks_and_runs_the_same_flow() {
    let modules = clients_dir().join("node_modules");
    let have = runs("node", &["--version"])
        && ["openapi-typescript", "openapi-fetch", "typescript", "tsx"]
            .iter()
            .all(|m| modules.join(m).join("package.json").is_file());
    if !vsynth_core::testing::require(
        "node with tests/clients/node_modules (npm ci --prefix tests/clients)",
        have,
    ) {
        return;
    }
    let t = TestServer::start();
    let clip = clip(&t);

    // A contract change that breaks the script fails the type check: the same
    // document without the problem's `field` property.
    let mut broken: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(spec()).expect("openapi.json"))
            .expect("JSON");
    broken["components"]["schemas"]["Problem"]["properties"]
        .as_object_mut()
        .expect("Problem has properties")
        .remove("field")
        .expect("Problem.field");
    let broken_path = t.dir.path().join("broken-openapi.json");
    std::fs::write(&broken_path, broken.to_string()).expect("write");
    let (_, tsc) = generate_and_type_check(&broken_path);
    assert!(
        !tsc.status.success() && text(&tsc).contains("field"),
        "tsc accepted ts_smoke.ts against a document without Problem.field:\n{}",
        text(&tsc)
    );

    let (_, tsc) = generate_and_type_check(&spec());
    assert!(
        tsc.status.success(),
        "ts_smoke.ts does not type-check against the generated client:\n{}",
        text(&tsc)
    );
    let out = run(
        smoke_env(&mut Command::new("node"), &t, &clip)
            .current_dir(clients_dir())
            .args(["node_modules/tsx/dist/cli.mjs", "ts_smoke.ts"]),
        "tsx",
    );
    let log = text(&out);
    assert!(out.status.success(), "ts_smoke.ts failed:\n{log}");
    eprintln!("ts_smoke.ts:\n{log}");
    assert_all_steps(&log, "ts_smoke.ts");
}
