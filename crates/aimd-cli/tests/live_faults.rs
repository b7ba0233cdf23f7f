//! Faults of a live run over loopback: an agent process killed mid-run counts as leaving
//! after `--agent-timeout` and rejoins when restarted; a control unit killed mid-run and
//! started again on the same port gets every agent back in a new session, and the run's
//! files are still those of `aimd-cli run`. Progress is read from the metrics endpoint, not
//! waited for with sleeps.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

mod cli_common;
use cli_common::bin;
use cli_common::live::{Reaper, metric, paper_head, run_ok, serve, udp, until_within};

/// How long a fault test waits for the run to reach a state.
const PATIENCE: Duration = Duration::from_secs(60);

/// The scenario of these tests: scenario runs over the paper's resources.
fn scenario_text() -> String {
    format!("{}{}", paper_head([32.0, 20.0, 25.0], 20, 2), SCENARIO_RUNS)
}

const SCENARIO_RUNS: &str = r#"
[defaults]
steps = 3000
record_every = 100
optimum = false

[[runs]]
name = "d-aimd"
algorithm = "deterministic"
"#;

fn agents(s: &str, addr: &str, keys: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(bin());
    c.args(["agents", s, "--connect", addr, "--keys", keys.to_str().unwrap()])
        .args([
            "--bind",
            "127.0.0.1",
            "--quiet",
            "--rejoin-after",
            "500ms",
            "--resend-after",
            "50ms",
        ])
        .args(extra)
        .stdout(Stdio::null());
    c
}

struct Dirs {
    _tmp: tempfile::TempDir,
    scenario: PathBuf,
    keys: PathBuf,
    root: PathBuf,
}

fn setup() -> Dirs {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().to_path_buf();
    let scenario = root.join("faults.toml");
    std::fs::write(&scenario, scenario_text()).unwrap();
    let keys = root.join("keys");
    run_ok(&["keygen", "--out", keys.to_str().unwrap(), "--agents", "0..20"]);
    Dirs {
        _tmp: tmp,
        scenario,
        keys,
        root,
    }
}

#[test]
fn a_killed_agent_times_out_as_leaving_and_rejoins_when_restarted() {
    let d = setup();
    let s = d.scenario.to_str().unwrap();
    let cu = d.root.join("cu");
    let keys = d.keys.to_str().unwrap();
    let served = serve(&[
        s,
        "--listen",
        "127.0.0.1:0",
        "--keys",
        keys,
        "--metrics",
        "127.0.0.1:0",
        "--agent-timeout",
        "1s",
        "--resend-after",
        "50ms",
        "--out",
        cu.to_str().unwrap(),
        "--quiet",
    ]);
    let (addr, m) = (udp(&served), served.metrics.clone().expect("--metrics was given"));
    let mut reaper = Reaper(vec![served.child]);
    let ak = d.keys.join("agents");
    let most = agents(s, &addr, &ak, &["--agents", "0..19"])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let one = agents(s, &addr, &ak, &["--agents", "19..20"])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    reaper.0.push(most);
    reaper.0.push(one);
    until_within("step 300", PATIENCE, || {
        metric(&m, "aimd_step").is_some_and(|k| k >= 300)
    });
    reaper.0[2].kill().unwrap(); // the process of agent 19, mid-run
    reaper.0[2].wait().unwrap();
    until_within("the timeout", PATIENCE, || {
        metric(&m, "aimd_agent_timeouts_total") == Some(1)
    });
    assert_eq!(metric(&m, "aimd_agents_alive"), Some(19));
    let at = metric(&m, "aimd_step").unwrap();
    assert!(at < 3000, "the run goes on without agent 19");
    let again = agents(s, &addr, &ak, &["--agents", "19..20"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    reaper.0.push(again);
    until_within("the rejoin", PATIENCE, || {
        metric(&m, "aimd_agent_joins_total") == Some(21)
    });
    let status = reaper.0[0].wait().unwrap();
    assert!(status.success(), "serve: {status}");
    for i in [1, 3] {
        let st = reaper.0[i].wait().unwrap();
        assert!(st.success(), "agents host {i}: {st}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cu.join("d-aimd/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["complete"], true);
    assert_eq!(summary["live"]["timeouts"], 1);
    assert_eq!(summary["live"]["joins"], 21);
    // The control unit's timeseries ends at the last step with every agent back.
    let ts = std::fs::read_to_string(cu.join("d-aimd/timeseries.csv")).unwrap();
    let last: Vec<&str> = ts.lines().last().unwrap().split(',').collect();
    assert_eq!((last[0], last[5]), ("3000", "20"), "{ts}");
}

#[test]
fn a_restarted_control_unit_gets_its_agents_back_and_the_run_is_still_the_simulated_one() {
    let d = setup();
    let s = d.scenario.to_str().unwrap();
    let keys = d.keys.to_str().unwrap();
    let sim = d.root.join("sim");
    run_ok(&["run", s, "--out", sim.to_str().unwrap(), "--quiet"]);
    let served = serve(&[
        s,
        "--listen",
        "127.0.0.1:0",
        "--keys",
        keys,
        "--metrics",
        "127.0.0.1:0",
        "--quiet",
    ]);
    let (addr, m) = (udp(&served), served.metrics.clone().expect("--metrics was given"));
    let mut reaper = Reaper(vec![served.child]);
    let out = d.root.join("agents");
    let host = agents(s, &addr, &d.keys.join("agents"), &["--out", out.to_str().unwrap()])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    reaper.0.push(host);
    until_within("step 500", PATIENCE, || {
        metric(&m, "aimd_step").is_some_and(|k| k >= 500)
    });
    reaper.0[0].kill().unwrap();
    reaper.0[0].wait().unwrap();
    let cu = d.root.join("cu");
    let again = serve(&[
        s,
        "--listen",
        &addr,
        "--keys",
        keys,
        "--metrics",
        "127.0.0.1:0",
        "--out",
        cu.to_str().unwrap(),
        "--quiet",
    ]);
    let m2 = again.metrics.clone().expect("--metrics was given");
    reaper.0[0] = again.child;
    until_within("the agents back", PATIENCE, || {
        metric(&m2, "aimd_agents_alive") == Some(20)
    });
    assert!(reaper.0[0].wait().unwrap().success());
    let mut host = reaper.0.remove(1);
    let status = host.wait().unwrap();
    let mut err = String::new();
    host.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert!(status.success(), "agents: {err}");
    assert!(err.contains("the control unit restarted"), "{err}");
    for file in ["agents.csv", "timeseries.csv"] {
        let want = std::fs::read_to_string(sim.join("d-aimd").join(file)).unwrap();
        let got = std::fs::read_to_string(out.join("d-aimd").join(file)).unwrap();
        assert!(
            want == got,
            "{file}: the run after the restart differs from aimd-cli run's"
        );
    }
}
