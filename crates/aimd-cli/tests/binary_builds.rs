//! The binary the end-to-end tests of this package run (`CARGO_BIN_EXE_aimd-cli`) starts.

#[test]
fn binary_runs() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_aimd-cli"))
        .arg("--version")
        .output()
        .expect("the aimd-cli binary runs");
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("aimd-cli "));
}
