//! Capacities that move, end to end: a schedule that holds the capacities writes the same
//! bytes as none, a moving one adds its columns and its summary, a run's own schedule
//! replaces the file's, and every bad trace is an exit status 2 naming its line and column.

mod cli_common;

use cli_common::*;
use std::path::Path;

/// `tests/data/small.toml` with `extra` appended, in a directory of its own beside a copy of
/// its agents' CSV (and any `files`), returning the directory.
fn scenario(extra: &str, files: &[(&str, &str)]) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(repo("tests/data/small.toml")).unwrap();
    // The file's first run gets the schedule keys before its [[runs]] tables.
    let (head, runs) = base.split_once("[[runs]]").unwrap();
    std::fs::write(dir.path().join("s.toml"), format!("{head}{extra}\n[[runs]]{runs}")).unwrap();
    std::fs::copy(repo("tests/data/small_agents.csv"), dir.path().join("small_agents.csv")).unwrap();
    for (name, body) in files {
        std::fs::write(dir.path().join(name), body).unwrap();
    }
    dir
}

fn run(dir: &Path) -> std::path::PathBuf {
    let out = dir.join("out");
    cli()
        .arg("run")
        .arg(dir.join("s.toml"))
        .arg("-o")
        .arg(&out)
        .arg("--quiet")
        .assert()
        .success();
    out
}

fn bytes(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn a_schedule_that_holds_the_capacities_writes_the_same_bytes_as_none() {
    let plain = scenario("", &[]);
    let held = scenario(
        "[capacity]\nchange = [{ step = 100, scale = 1 }]\nramp = [{ from = 150, to = 200, value = [4, 3.5] }]\n",
        &[],
    );
    let (a, b) = (run(plain.path()), run(held.path()));
    for r in ["det", "sto", "classic"] {
        for f in ["timeseries.csv", "agents.csv", "traces.csv"] {
            let (x, y) = (a.join(r).join(f), b.join(r).join(f));
            if x.exists() || y.exists() {
                assert_eq!(bytes(&x), bytes(&y), "{r}/{f}");
            }
        }
        let (mut x, mut y) = (summary(&a.join(r)), summary(&b.join(r)));
        for s in [&mut x, &mut y] {
            s.as_object_mut().unwrap().remove("wall_seconds");
            s.as_object_mut().unwrap().remove("scenario");
            s.as_object_mut().unwrap().remove("agent_source");
            s["optimum"].as_object_mut().map(|o| o.remove("seconds"));
        }
        assert_eq!(x, y, "{r}/summary.json");
        assert!(y.get("capacity").is_none());
    }
}

#[test]
fn a_moving_capacity_adds_its_columns_and_a_runs_own_schedule_replaces_the_files() {
    let dir = scenario("[capacity]\nchange = [{ step = 140, scale = 0.5 }]\nband = 0.2\n", &[]);
    // The classic run (the file's third) gets a schedule of its own.
    let text = std::fs::read_to_string(dir.path().join("s.toml")).unwrap();
    let text = text.replace(
        "optimum = false\n",
        "optimum = false\ncapacity = { ramp = [{ from = 100, to = 200, value = [2, 7] }] }\n",
    );
    std::fs::write(dir.path().join("s.toml"), text).unwrap();
    let out = run(dir.path());
    let ts = Csv::read(&out.join("det/timeseries.csv"));
    let cols = ["capacity", "demand_ratio", "average_ratio"];
    assert_eq!(&ts.header[ts.header.len() - 3..], &cols);
    for row in 0..ts.rows.len() {
        let step: u64 = ts.s(row, "step").parse().unwrap();
        let full = if ts.s(row, "resource") == "memory" { 4.0 } else { 3.5 };
        let want = if step >= 140 { full * 0.5 } else { full };
        same(ts.f(row, "capacity"), want, "capacity");
        same(
            ts.f(row, "average_ratio"),
            ts.f(row, "sum_average") / want,
            "average_ratio",
        );
        same(
            ts.f(row, "demand_ratio"),
            ts.f(row, "total_demand") / want,
            "demand_ratio",
        );
    }
    let s = summary(&out.join("det"));
    let c = &s["capacity"];
    assert_eq!(json_f64s(&c["last"]), vec![2.0, 1.75]);
    assert_eq!(c["band"], 0.2);
    assert_eq!(c["changes"].as_array().unwrap().len(), 1);
    assert_eq!(
        (c["changes"][0]["start"].as_u64(), c["changes"][0]["end"].as_u64()),
        (Some(140), Some(140))
    );
    // The largest overshoot is the largest average_ratio - 1 of the rows from the change on.
    for (j, name) in ["memory", "cpu, shared"].iter().enumerate() {
        let most = (0..ts.rows.len())
            .filter(|&r| ts.s(r, "resource") == *name && ts.s(r, "step").parse::<u64>().unwrap() >= 140)
            .map(|r| ts.f(r, "average_ratio") - 1.0)
            .fold(0.0_f64, f64::max);
        same(c["changes"][0]["overshoot"][j].as_f64().unwrap(), most, name);
        assert!(most > 0.2, "{name}: {most}");
    }
    // The classic run follows its own ramp, and has no optimum to settle to.
    let classic = summary(&out.join("classic"));
    assert_eq!(json_f64s(&classic["capacity"]["last"]), vec![2.0, 7.0]);
    let change = &classic["capacity"]["changes"][0];
    assert_eq!(
        (change["start"].as_u64(), change["end"].as_u64()),
        (Some(100), Some(200))
    );
    assert!(change["settle_steps"].is_null() && classic["capacity"]["mean_distance"].is_null());
    let ts = Csv::read(&out.join("classic/timeseries.csv"));
    let at = |step: &str, res: &str| {
        (0..ts.rows.len())
            .find(|&r| ts.s(r, "step") == step && ts.s(r, "resource") == res)
            .map(|r| ts.f(r, "capacity"))
            .unwrap()
    };
    same(
        at("147", "memory"),
        4.0 + (2.0 - 4.0) * (47.0 / 100.0),
        "the ramp at 147",
    );
}

#[test]
fn every_bad_trace_is_an_input_error_naming_its_line_and_column() {
    let cases = [
        ("step,memory,cpu\n0,1,1\n", "column 3: header is \"step,memory,cpu\""),
        ("step,memory,cpu, shared\n0,1\n", "c.csv:2: 2 fields, expected 3"),
        (
            "step,memory,cpu, shared\n0,1,nan\n",
            "c.csv:2: column 3 (cpu, shared): NaN is not a finite capacity > 0",
        ),
        (
            "step,memory,cpu, shared\n0,-1,1\n",
            "c.csv:2: column 2 (memory): -1 is not",
        ),
        (
            "step,memory,cpu, shared\n5,1,1\n2,1,1\n",
            "c.csv:3: column 1 (step): 2 does not follow 5",
        ),
        (
            "step,memory,cpu, shared\n5,1,1\n900,1,1\n",
            "c.csv:3: column 1 (step): 900 is after the run's last step 300",
        ),
        ("step,memory,cpu, shared\n", "c.csv:1: no rows"),
    ];
    for (body, want) in cases {
        // The header quotes the comma'd name: a CSV reader reads it back as one field.
        let body = body.replace("cpu, shared", "\"cpu, shared\"");
        let dir = scenario("[capacity]\ntrace = \"c.csv\"\n", &[("c.csv", &body)]);
        for cmd in ["validate", "run"] {
            let mut c = cli();
            c.arg(cmd).arg(dir.path().join("s.toml"));
            if cmd == "run" {
                c.arg("-o").arg(dir.path().join("out"));
            }
            let a = c.assert().code(2);
            let e = String::from_utf8_lossy(&a.get_output().stderr).to_string();
            assert!(
                e.contains(want) && !e.contains("panicked"),
                "{cmd} {body:?}\n  gave: {e}\n  want: {want}"
            );
            assert!(!dir.path().join("out").exists(), "nothing written on bad input");
        }
    }
    let ok = scenario(
        "[capacity]\ntrace = \"c.csv\"\n",
        &[("c.csv", "step,memory,\"cpu, shared\"\n0,4,3.5\n150,2,1\n")],
    );
    let out = run(ok.path());
    assert_eq!(
        json_f64s(&summary(&out.join("det"))["capacity"]["last"]),
        vec![2.0, 1.0]
    );
}

#[test]
fn the_shipped_capacity_scenario_validates() {
    cli()
        .arg("validate")
        .arg(repo("scenarios/capacity.toml"))
        .assert()
        .success();
}
