//! `--format parquet` in a build with or without the `parquet` feature: written, or refused
//! as bad input before any run with a message that says how to get it. The test command runs
//! this file in the default build (without the feature) as well as in the workspace's.

mod cli_common;

use cli_common::*;

#[test]
fn parquet_is_written_or_refused_by_what_was_built() {
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().join("results");
    let assert = cli()
        .arg("run")
        .arg(repo("tests/data/small.toml"))
        .arg("-o")
        .arg(&dir)
        .args(["-q", "--format", "parquet"])
        .assert();
    if cfg!(feature = "parquet") {
        assert.success();
        assert!(dir.join("det/agents.parquet").exists());
        return;
    }
    let got = assert.code(2).get_output().clone();
    let stderr = String::from_utf8_lossy(&got.stderr);
    for words in [
        "--format parquet",
        "built without Parquet",
        "--features parquet",
        "--format csv",
    ] {
        assert!(stderr.contains(words), "{words:?} missing from: {stderr}");
    }
    assert!(!dir.exists(), "a refused format created {}", dir.display());
}
