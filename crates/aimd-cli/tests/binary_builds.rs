//! Having an integration test makes `cargo test` build the `aimd-cli` binary itself (not
//! only its unit-test harness), so the end-to-end tests of the root package (`tests/cli_*.rs`)
//! run the binary of the current sources.

#[test]
fn binary_runs() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_aimd-cli"))
        .arg("--version")
        .output()
        .expect("the aimd-cli binary runs");
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("aimd-cli "));
}
