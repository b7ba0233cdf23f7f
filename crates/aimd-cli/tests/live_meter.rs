//! `aimd-cli serve --meter COMMAND`: the control unit senses the totals with a command of its
//! own instead of the agents' reports. The totals it records and the bits it sends follow
//! the meter (a meter that always reads over capacity makes an event of every step), and a
//! meter that answers nonsense stops the run with a message naming the step and the line,
//! writing no results.

use std::path::Path;
use std::process::{Command, Stdio};

mod cli_common;
use cli_common::bin;
use cli_common::live::{Reaper, json, paper_head, read, run_ok, serve};

/// The scenario of these tests: scenario runs over the paper's resources.
fn scenario_text() -> String {
    format!("{}{}", paper_head([4.0, 3.0, 3.5], 6, 1), SCENARIO_RUNS)
}

const SCENARIO_RUNS: &str = r#"
[[runs]]
name = "d-aimd"
algorithm = "deterministic"
steps = 120
record_every = 10
optimum = false
"#;

fn agents(scenario: &Path, addr: &str, keys: &Path, out: &Path) -> Command {
    let mut c = Command::new(bin());
    c.args(["agents", scenario.to_str().unwrap(), "--connect", addr, "--keys"])
        .arg(keys.join("agents"))
        .args(["--bind", "127.0.0.1", "--quiet", "--resend-after", "50ms", "--out"])
        .arg(out)
        .stdout(Stdio::null());
    c
}

fn setup() -> (tempfile::TempDir, std::path::PathBuf, std::path::PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = tmp.path().join("meter.toml");
    std::fs::write(&scenario, scenario_text()).unwrap();
    let keys = tmp.path().join("keys");
    run_ok(&["keygen", "--out", keys.to_str().unwrap(), "--agents", "0..6"]);
    (tmp, scenario, keys)
}

#[test]
fn the_control_unit_acts_on_what_its_meter_reads_not_on_the_reports() {
    let (tmp, scenario, keys) = setup();
    let cu = tmp.path().join("cu");
    // Over capacity on RAM at every step, never on CPU or disk.
    let meter = "while read k; do echo \"9.5 0.5 0.5\"; done";
    let s = serve(&[
        scenario.to_str().unwrap(),
        "--listen",
        "127.0.0.1:0",
        "--keys",
        keys.to_str().unwrap(),
        "--meter",
        meter,
        "--out",
        cu.to_str().unwrap(),
        "--quiet",
    ]);
    let addr = s.listening.strip_prefix("udp ").unwrap().to_string();
    let mut reaper = Reaper(vec![s.child]);
    let host = agents(&scenario, &addr, &keys, &tmp.path().join("agents"))
        .output()
        .unwrap();
    assert!(host.status.success(), "{}", String::from_utf8_lossy(&host.stderr));
    assert!(reaper.0[0].wait().unwrap().success());
    let summary = json(&cu.join("d-aimd/summary.json"));
    assert_eq!(summary["meter"], format!("command {meter:?}"));
    assert_eq!(summary["events"], serde_json::json!([120, 0, 0]), "{summary}");
    let ts = read(&cu.join("d-aimd/timeseries.csv"));
    let totals: Vec<&str> = ts.lines().skip(1).map(|l| l.split(',').nth(2).unwrap()).collect();
    assert_eq!(totals.len(), 36, "{ts}");
    assert!(totals.chunks(3).all(|t| t == ["9.5", "0.5", "0.5"]), "{ts}");
    // Without the meter the reports decide: the same run has fewer RAM events.
    let plain = tmp.path().join("plain");
    run_ok(&[
        "run",
        scenario.to_str().unwrap(),
        "--out",
        plain.to_str().unwrap(),
        "--quiet",
    ]);
    let events = &json(&plain.join("d-aimd/summary.json"))["events"];
    assert!(
        events[0].as_u64().unwrap() < 120 && events[1].as_u64().unwrap() > 0,
        "{events}"
    );
}

#[test]
fn a_meter_that_answers_nonsense_stops_the_run_naming_the_step_and_writes_nothing() {
    let (tmp, scenario, keys) = setup();
    let cu = tmp.path().join("cu");
    let s = serve(&[
        scenario.to_str().unwrap(),
        "--listen",
        "127.0.0.1:0",
        "--keys",
        keys.to_str().unwrap(),
        "--meter",
        "while read k; do if [ \"$k\" = 40 ]; then echo 'lots 2 2'; else echo '1 1 1'; fi; done",
        "--out",
        cu.to_str().unwrap(),
    ]);
    let addr = s.listening.strip_prefix("udp ").unwrap().to_string();
    let rest = s.rest.clone();
    let mut reaper = Reaper(vec![s.child]);
    // The agents wait for a control unit to come back; the reaper ends them.
    let host = agents(&scenario, &addr, &keys, &tmp.path().join("agents"))
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    reaper.0.push(host);
    let status = reaper.0[0].wait().unwrap();
    assert_eq!(status.code(), Some(1));
    cli_common::live::until("serve's message", || {
        let said = rest.lock().unwrap().join("\n");
        said.contains("asked for step 40") && said.contains("\"lots\" for RAM is not a finite number")
    });
    assert!(!cu.join("d-aimd/summary.json").exists());
    assert!(!tmp.path().join("agents/d-aimd/summary.json").exists());
}
