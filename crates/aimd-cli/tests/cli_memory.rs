//! Absurd sizes fail fast with exit status 2 and a message naming the key, the bytes needed
//! and the limit; `--max-memory` lowers or raises the limit. None of these runs allocates
//! the size it asks for.

mod cli_common;

use cli_common::*;
use std::path::Path;

/// The paper's resources with `agents` and `rest` appended.
fn scenario(dir: &Path, agents: &str, rest: &str) -> String {
    let text = format!(
        "[[resources]]\nname = \"RAM\"\ncapacity = 32\nalpha = 0.025\nbeta = 0.7\ngamma_norm = 0.011111111111111112\n\
         [[resources]]\nname = \"CPU\"\ncapacity = 20\nalpha = 0.02\nbeta = 0.85\ngamma_norm = 0.011111111111111112\n\
         [[resources]]\nname = \"disk\"\ncapacity = 25\nalpha = 0.0225\nbeta = 0.75\ngamma_norm = 0.011111111111111112\n\
         [agents]\n{agents}\n{rest}"
    );
    let path = dir.join("s.toml");
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

/// Runs `args`, expects exit status 2 and a memory message naming `key`; returns stderr.
fn refused(args: &[&str], key: &str) -> String {
    let a = cli().args(args).assert().code(2);
    let e = String::from_utf8_lossy(&a.get_output().stderr).to_string();
    assert!(!e.contains("panicked") && !e.contains("memory allocation of"), "{e}");
    assert!(e.starts_with("error: ") && e.contains(key), "{e}");
    assert!(e.contains(" bytes) of memory, more than the limit of "), "{e}");
    e
}

#[test]
fn tourist_counts_beyond_memory_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    for count in ["1000000000000", "9223372036854775807"] {
        let s = scenario(dir.path(), &format!("tourist = {{ count = {count} }}"), "");
        for cmd in ["validate", "run"] {
            let e = refused(&[cmd, &s], "agents.tourist.count");
            assert!(e.contains(&format!("= {count} needs")), "{e}");
        }
    }
}

#[test]
fn max_memory_lowers_and_raises_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario(
        dir.path(),
        "tourist = { count = 200000 }",
        "[defaults]\nsteps = 10\noptimum = false\n",
    );
    // Tourist costs take 4 bytes per agent: 800 KB here.
    let e = refused(&["validate", &s, "--max-memory", "512K"], "agents.tourist.count");
    assert!(e.contains("524288 bytes, the limit given"), "{e}");
    cli().args(["validate", &s, "--max-memory", "1G"]).assert().success();
    for bad in ["lots", "0", "-1G", "12Q"] {
        let a = cli()
            .args(["validate", &s, &format!("--max-memory={bad}")])
            .assert()
            .code(2);
        let e = String::from_utf8_lossy(&a.get_output().stderr).to_string();
        assert!(e.contains("--max-memory = ") && e.contains("512M"), "{bad}: {e}");
    }
}

#[test]
fn traces_and_records_over_absurd_steps_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario(
        dir.path(),
        "tourist = { count = 60 }",
        "[defaults]\nsteps = 1000000000000\ntrace = [0]\nrecord_every = 1000000000000\n",
    );
    refused(&["validate", &s], "runs[deterministic].trace");
    refused(&["run", &s, "--steps", "1000000000000"], "runs[deterministic].trace");
    let out = dir.path().join("out");
    cli()
        .args(["run", "-q", &s, "--steps", "20", "--out", &out.display().to_string()])
        .assert()
        .success();
}

#[test]
fn random_churn_is_drawn_over_the_steps_that_run() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario(
        dir.path(),
        "tourist = { count = 60 }",
        "[defaults]\nsteps = 1000000000000\nrecord_every = 1000000000\noptimum = false\n\
         population = { random = { initial = 30, arrival_rate = 0.5, mean_lifetime = 1.0, cap = 60, seed = 2 } }\n",
    );
    refused(&["validate", &s], "runs[deterministic].population.random");
    let out = dir.path().join("out");
    cli()
        .args(["run", "-q", &s, "--steps", "50", "--out", &out.display().to_string()])
        .assert()
        .success();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("deterministic/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["steps"], 50);
    assert_eq!(summary["config"]["absent_at_start"], 30);
    let changes = summary["config"]["population_changes"].as_u64().unwrap();
    // 30 initial agents with a mean life of one step, about 0.5 arrivals a step: some dozens.
    assert!((30..=200).contains(&changes), "{changes}");
}

#[cfg(unix)]
#[test]
fn an_agents_csv_that_never_ends_fails_fast() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario(dir.path(), "csv = \"/dev/zero\"", "");
    for cmd in ["validate", "run"] {
        let a = cli()
            .args([cmd, &s])
            .timeout(std::time::Duration::from_secs(60))
            .assert()
            .code(2);
        let e = String::from_utf8_lossy(&a.get_output().stderr).to_string();
        assert!(e.contains("/dev/zero:1: the line is longer than 4096 bytes"), "{e}");
    }
    let a = cli()
        .args(["validate", "/dev/zero"])
        .timeout(std::time::Duration::from_secs(60))
        .assert()
        .code(2);
    let e = String::from_utf8_lossy(&a.get_output().stderr).to_string();
    assert!(e.contains("/dev/zero") && e.contains("longer than"), "{e}");
}

/// A sweep whose runs each fit but not all together is refused naming what sets its size:
/// the number of runs, what they sweep over and the records each keeps.
#[test]
fn a_sweep_too_large_in_all_names_its_runs_and_records() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario(
        dir.path(),
        "tourist = { count = 60 }",
        "[defaults]\nsteps = 100000\nrecord_every = 1\noptimum = false\n[sweep]\nseeds = 1000\n",
    );
    let out = dir.path().join("out").display().to_string();
    let e = refused(&["run", "-q", &s, "--max-memory", "1G", "--out", &out], "sweep");
    assert!(
        e.contains("sweep = 1000 runs over seed, each keeping up to 100002 records (steps / record_every) needs"),
        "{e}"
    );
}
