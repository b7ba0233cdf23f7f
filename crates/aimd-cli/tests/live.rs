//! `aimd-cli keygen / serve / agents` end to end over loopback UDP: the live run in lockstep
//! writes, byte for byte, the `agents.csv` and `timeseries.csv` of `aimd-cli run` (and its
//! summary.json, wall times aside) for D-AIMD, S-AIMD and classic AIMD with delay and churn;
//! the control unit's own timeseries carries the run's totals, events and thresholds; a
//! host of agents with the wrong keys gets a clear error at start.

use std::path::PathBuf;
use std::process::Command;

mod cli_common;
use cli_common::bin;
use cli_common::live::{Reaper, agents_to_the_end, paper_head, read, run_ok, same_columns, same_files, serve, udp};

/// The scenario of these tests: scenario runs over the paper's resources.
fn scenario_text() -> String {
    format!("{}{}", paper_head([32.0, 20.0, 25.0], 60, 1), SCENARIO_RUNS)
}

const SCENARIO_RUNS: &str = r#"
[defaults]
steps = 400
record_every = 25
trace = [42]

[[runs]]
name = "d-aimd"
algorithm = "deterministic"

[[runs]]
name = "s-aimd"
algorithm = "stochastic"
seed = 3
delay = 2

[[runs]]
name = "classic"
algorithm = "classic"
delay = 3
population = { leave = [{ step = 100, agents = [1, 2, 42] }], join = [{ step = 250, agents = [1] }] }
"#;

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

struct Dirs {
    _tmp: tempfile::TempDir,
    scenario: PathBuf,
    keys: PathBuf,
    root: PathBuf,
}

fn setup() -> Dirs {
    let tmp = tmp();
    let root = tmp.path().to_path_buf();
    let scenario = root.join("live.toml");
    std::fs::write(&scenario, scenario_text()).unwrap();
    let keys = root.join("keys");
    run_ok(&["keygen", "--out", keys.to_str().unwrap(), "--agents", "0..60"]);
    Dirs {
        _tmp: tmp,
        scenario,
        keys,
        root,
    }
}

#[test]
fn lockstep_live_runs_write_the_files_of_aimd_cli_run() {
    let d = setup();
    let (s, root) = (d.scenario.to_str().unwrap(), &d.root);
    let sim = root.join("sim");
    run_ok(&["run", s, "--out", sim.to_str().unwrap(), "--quiet"]);
    let (cu, agents) = (root.join("cu"), root.join("agents"));
    let keys = d.keys.to_str().unwrap();
    let served = serve(&[
        s,
        "--listen",
        "127.0.0.1:0",
        "--keys",
        keys,
        "--out",
        cu.to_str().unwrap(),
        "--quiet",
    ]);
    let addr = udp(&served);
    let mut reaper = Reaper(vec![served.child]);
    agents_to_the_end(s, &addr, &d.keys.join("agents"), &agents, &mut reaper);
    let runs = ["d-aimd", "s-aimd", "classic"];
    for run in runs {
        assert!(
            sim.join(run).join("traces.csv").exists(),
            "{run}: the scenario traces agent 42"
        );
    }
    same_files(&sim, &agents, &runs);
    // The control unit's step, resource, total_demand, events and threshold are the run's.
    let cols = ["step", "resource", "total_demand", "events", "threshold"];
    for run in runs {
        same_columns(
            &sim.join(run).join("timeseries.csv"),
            &cu.join(run).join("timeseries.csv"),
            &cols,
            run,
        );
    }
    // The comparison can fail: another run's files differ.
    assert_ne!(
        read(&sim.join("d-aimd/agents.csv")),
        read(&agents.join("s-aimd/agents.csv"))
    );
}

#[test]
fn agents_with_keys_of_another_control_unit_get_a_clear_error_at_start() {
    let d = setup();
    let s = d.scenario.to_str().unwrap();
    let other = d.root.join("other");
    run_ok(&["keygen", "--out", other.to_str().unwrap(), "--agents", "0..60"]);
    let keys = d.keys.to_str().unwrap();
    let served = serve(&[
        s,
        "--listen",
        "127.0.0.1:0",
        "--keys",
        keys,
        "--start-timeout",
        "20s",
        "--quiet",
    ]);
    let addr = udp(&served);
    let _reaper = Reaper(vec![served.child]);
    let wrong = other.join("agents");
    let out = Command::new(bin())
        .args([
            "agents",
            s,
            "--connect",
            &addr,
            "--keys",
            wrong.to_str().unwrap(),
            "--join-timeout",
            "2s",
        ])
        .args(["--bind", "127.0.0.1", "--run", "d-aimd"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("no welcome") && err.contains("agents.keys"), "{err}");
    // The control unit's secrets are refused on the agents' side, naming the file.
    let out = Command::new(bin())
        .args(["agents", s, "--connect", &addr, "--keys", keys])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("master.key"), "{err}");
}

#[test]
fn a_secret_key_readable_by_others_is_refused_naming_the_file_and_mode() {
    use std::os::unix::fs::PermissionsExt;
    let d = setup();
    let master = d.keys.join("master.key");
    std::fs::set_permissions(&master, std::fs::Permissions::from_mode(0o644)).unwrap();
    let out = Command::new(bin())
        .args(["serve", d.scenario.to_str().unwrap(), "--listen", "127.0.0.1:0"])
        .args(["--keys", d.keys.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("master.key") && err.contains("0644") && err.contains("chmod 600"),
        "{err}"
    );
}
