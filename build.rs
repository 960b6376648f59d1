// Re-expand `sqlx::migrate!` when a migration is added or edited.
fn main() {
    println!("cargo:rerun-if-changed=migrations");
}
