//! A live run under moving capacities: the scenario's schedule (a step change; a ramp under
//! a periodic profile with the integral controller) gives in lockstep the files of
//! `aimd-cli run` byte for byte, the control unit recording `C_j(k)`; `serve
//! --capacity-meter` takes the capacities from a command, step by step, and acts on them
//! exactly as the simulated run of the same capacities does, also beside `--meter`; a
//! capacity meter that answers 0, a negative number, NaN, the wrong count, ends or hangs
//! stops the run naming the step and the line, writing nothing.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod cli_common;
use cli_common::bin;
use cli_common::live::{
    Reaper, agents_to_the_end, columns, json, paper_head, read, run_ok, same_columns, same_files, serve, udp,
};

/// The paper's resources and agents of these tests.
fn resources() -> String {
    paper_head([32.0, 20.0, 25.0], 30, 1)
}

const RUNS: &str = r#"
[defaults]
steps = 400
record_every = 20
trace = [7]

[[runs]]
name = "step"
algorithm = "deterministic"
capacity = { change = [{ step = 150, scale = 0.7 }, { step = 300, value = [20, 25, 32] }] }

[[runs]]
name = "ramp"
algorithm = "stochastic"
seed = 3
delay = 2
control = { policy = "integral", gain = 0.05 }
capacity = { ramp = [{ from = 100, to = 250, scale = [0.6, 1.2, 0.8] }], periodic = { period = 80, amplitude = [0.1, 0.05, 0.2], phase = 10 } }

[[runs]]
name = "constant"
algorithm = "classic"
"#;

struct Dirs {
    tmp: tempfile::TempDir,
    keys: PathBuf,
}

impl Dirs {
    fn new() -> Self {
        let tmp = tempfile::tempdir().unwrap();
        let keys = tmp.path().join("keys");
        run_ok(&["keygen", "--out", keys.to_str().unwrap(), "--agents", "0..30"]);
        Self { tmp, keys }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.tmp.path().join(name)
    }

    fn scenario(&self, name: &str, text: &str) -> PathBuf {
        let p = self.path(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    /// A control unit with `extra` options, every agent of `scenario` against it; both
    /// must succeed.
    fn live(&self, scenario: &Path, cu: &Path, agents: &Path, extra: &[&str]) {
        let (s, keys) = (scenario.to_str().unwrap(), self.keys.to_str().unwrap());
        let mut args = vec![s, "--listen", "127.0.0.1:0", "--keys", keys, "--quiet"];
        args.extend(["--out", cu.to_str().unwrap()]);
        args.extend(extra);
        let served = serve(&args);
        let addr = udp(&served);
        let mut reaper = Reaper(vec![served.child]);
        agents_to_the_end(s, &addr, &self.keys.join("agents"), agents, &mut reaper);
    }

    /// `serve` of `scenario` waiting for no agent (a meter senses the totals, or nobody
    /// demands anything), to the end.
    fn serve_alone(&self, scenario: &Path, cu: &Path, extra: &[&str]) -> Output {
        Command::new(bin())
            .arg("serve")
            .arg(scenario)
            .args(["--listen", "127.0.0.1:0", "--keys", self.keys.to_str().unwrap()])
            .args(["--expect", "0", "--quiet", "--out", cu.to_str().unwrap()])
            .args(extra)
            .output()
            .unwrap()
    }
}

const CONTROL: [&str; 6] = ["step", "resource", "total_demand", "events", "threshold", "capacity"];

#[test]
fn a_lockstep_run_under_a_moving_schedule_writes_the_files_of_aimd_cli_run() {
    let d = Dirs::new();
    let scenario = d.scenario("moving.toml", &format!("{}{RUNS}", resources()));
    let sim = d.path("sim");
    run_ok(&[
        "run",
        scenario.to_str().unwrap(),
        "--out",
        sim.to_str().unwrap(),
        "--quiet",
    ]);
    let (cu, agents) = (d.path("cu"), d.path("agents"));
    d.live(&scenario, &cu, &agents, &[]);
    let runs = ["step", "ramp", "constant"];
    same_files(&sim, &agents, &runs);
    for run in ["step", "ramp"] {
        let want = read(&sim.join(run).join("timeseries.csv"));
        let caps: std::collections::BTreeSet<String> = columns(&want, &["capacity"]).into_iter().collect();
        assert!(caps.len() >= 6, "{run}: the capacities move: {caps:?}");
        same_columns(
            &sim.join(run).join("timeseries.csv"),
            &cu.join(run).join("timeseries.csv"),
            &CONTROL,
            run,
        );
        let summary = json(&cu.join(run).join("summary.json"));
        assert_eq!(summary["capacity"]["from"], "schedule", "{summary}");
        assert_eq!(
            summary["capacity"]["last"],
            json(&sim.join(run).join("summary.json"))["capacity"]["last"],
            "{run}"
        );
    }
    // Constant capacities: the control unit's files are as they were, no capacity in them.
    let constant = read(&cu.join("constant/timeseries.csv"));
    assert_eq!(
        constant.lines().next().unwrap(),
        "step,resource,total_demand,events,threshold,agents_alive,reports_late,reports_missing,frames_rejected"
    );
    assert!(json(&cu.join("constant/summary.json")).get("capacity").is_none());
    // The comparison can fail: the same run without its change sends other bits.
    assert_ne!(
        json(&sim.join("step/summary.json"))["events"],
        json(&sim.join("constant/summary.json"))["events"]
    );
}

/// The capacity meter of the test: RAM 32 until step 150, then 14; CPU and disk their own.
const DROP: &str = "while read k; do if [ \"$k\" -lt 150 ]; then echo '32 20 25'; else echo '14, 20, 25'; fi; done";

#[test]
fn a_capacity_meter_sets_each_steps_capacities_and_the_bits_follow_them() {
    let d = Dirs::new();
    let plain = format!(
        "{}[[runs]]\nname = \"d-aimd\"\nsteps = 300\noptimum = false\nrecord_every = 10\n",
        resources()
    );
    let scenario = d.scenario("plain.toml", &plain);
    // What the meter reads, as a schedule of the simulated run.
    let dropped = plain.replace(
        "record_every = 10\n",
        "record_every = 10\ncapacity = { change = [{ step = 150, value = [14, 20, 25] }] }\n",
    );
    let twin = d.scenario("dropped.toml", &dropped);
    let (sim, sim_plain) = (d.path("sim"), d.path("sim-plain"));
    run_ok(&["run", twin.to_str().unwrap(), "--out", sim.to_str().unwrap(), "--quiet"]);
    run_ok(&[
        "run",
        scenario.to_str().unwrap(),
        "--out",
        sim_plain.to_str().unwrap(),
        "--quiet",
    ]);
    // Neither side's scenario has a schedule: only the control unit's meter knows.
    let (cu, agents) = (d.path("cu"), d.path("agents"));
    d.live(&scenario, &cu, &agents, &["--capacity-meter", DROP]);
    let got = read(&cu.join("d-aimd/timeseries.csv"));
    assert!(
        got.lines().next().unwrap().ends_with(",frames_rejected,capacity"),
        "{got}"
    );
    for row in columns(&got, &["step", "resource", "capacity"]) {
        let cells: Vec<&str> = row.split(',').collect();
        let step: u64 = cells[0].parse().unwrap();
        let printed = match (cells[1], step < 150) {
            ("RAM", true) => "32",
            ("RAM", false) => "14",
            ("CPU", _) => "20",
            _ => "25",
        };
        assert_eq!(cells[2], printed, "the capacity recorded at step {step}: {row}");
    }
    let summary = json(&cu.join("d-aimd/summary.json"));
    assert_eq!(summary["capacity"]["from"], format!("command {DROP:?}"), "{summary}");
    assert_eq!(summary["capacity"]["last"], serde_json::json!([14.0, 20.0, 25.0]));
    // The bits are those of the simulated run under the same capacities, step by step.
    same_columns(
        &sim.join("d-aimd/timeseries.csv"),
        &cu.join("d-aimd/timeseries.csv"),
        &CONTROL,
        "d-aimd",
    );
    assert_eq!(summary["events"], json(&sim.join("d-aimd/summary.json"))["events"]);
    assert_eq!(
        read(&agents.join("d-aimd/agents.csv")),
        read(&sim.join("d-aimd/agents.csv")),
        "the agents moved as under the drop"
    );
    // ... which are not those of the capacities the scenario says.
    let unmoved = json(&sim_plain.join("d-aimd/summary.json"))["events"].clone();
    assert!(
        summary["events"][0].as_u64().unwrap() > unmoved[0].as_u64().unwrap(),
        "{} against {unmoved}",
        summary["events"]
    );
}

/// The scenario of these tests: small runs over the paper's resources.
fn small() -> String {
    format!("{}{}", paper_head([4.0, 3.0, 3.5], 2, 1), SMALL_RUNS)
}

const SMALL_RUNS: &str = r#"
[[runs]]
name = "r"
steps = 120
record_every = 10
optimum = false
capacity = { change = [{ step = 10, scale = 0.01 }] }
"#;

#[test]
fn a_capacity_meter_and_a_meter_together_sense_headroom_and_use() {
    let d = Dirs::new();
    let scenario = d.scenario("small.toml", &small());
    let cu = d.path("cu");
    // Use 3 on RAM and 1 on CPU and disk throughout; RAM's headroom 4 until step 50, then
    // 2.5 (the meter takes precedence over the scenario's drop to 1% at step 10).
    let out = d.serve_alone(
        &scenario,
        &cu,
        &[
            "--meter",
            "while read k; do echo 3 1 1; done",
            "--capacity-meter",
            "while read k; do if [ $k -lt 50 ]; then echo 4 3 3.5; else echo 2.5 3 3.5; fi; done",
        ],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary = json(&cu.join("r/summary.json"));
    // 3 > 2.5 at steps 50..119, never 3 > 4 nor 1 > 3 or 3.5.
    assert_eq!(summary["events"], serde_json::json!([70, 0, 0]), "{summary}");
    let ts = read(&cu.join("r/timeseries.csv"));
    let ram: Vec<String> = columns(&ts, &["resource", "total_demand", "events", "capacity"])
        .into_iter()
        .filter(|r| r.starts_with("RAM"))
        .collect();
    assert_eq!(ram[3], "RAM,3,0,4", "step 40: {ts}");
    assert_eq!(ram[5], "RAM,3,10,2.5", "step 60: {ts}");
}

#[test]
fn bad_capacity_meter_answers_stop_the_run_naming_the_step_and_write_nothing() {
    let d = Dirs::new();
    let scenario = d.scenario("small.toml", &small());
    let good = "echo 4 3 3.5";
    let cases = [
        ("echo 4 0 3.5", "\"0\" for CPU is not a finite number > 0"),
        ("echo -1.5 3 3.5", "\"-1.5\" for RAM is not a finite number > 0"),
        ("echo 4 3 NaN", "\"NaN\" for disk is not a finite number > 0"),
        ("echo 4 3", "2 fields, expected 3 positive numbers (RAM, CPU, disk)"),
        ("echo 4 3 2 1", "4 fields, expected 3 positive numbers (RAM, CPU, disk)"),
        ("exit 0", "without answering"),
        ("exec sleep 30", "no answer within 0.3 s"),
    ];
    for (bad, says) in cases {
        let meter = format!("while read k; do if [ $k = 37 ]; then {bad}; else {good}; fi; done");
        let cu = d.path("cu");
        let out = d.serve_alone(
            &scenario,
            &cu,
            &["--capacity-meter", &meter, "--capacity-meter-timeout", "300ms"],
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{bad}: {err}");
        assert!(
            err.contains("the capacity meter") && err.contains("asked for step 37") && err.contains(says),
            "{bad}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
        assert!(!cu.join("r").exists(), "{bad}: no results of a failed run");
    }
    // A good meter writes them: the failures above were the answers'.
    let cu = d.path("cu");
    let out = d.serve_alone(
        &scenario,
        &cu,
        &["--capacity-meter", "while read k; do echo 4 3 3.5; done"],
    );
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(cu.join("r/summary.json").exists() && cu.join("r/timeseries.csv").exists());
    let help = Command::new(bin()).args(["serve", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(
        help.contains("--capacity-meter <COMMAND>")
            && help.contains("--capacity-meter-timeout")
            && help.contains("precedence over the scenario's capacity schedule"),
        "{help}"
    );
}
