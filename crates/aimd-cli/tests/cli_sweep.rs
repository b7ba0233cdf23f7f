//! End-to-end tests of `aimd-cli run` on a scenario with a `[sweep]` table: the one table it
//! writes must hold what the core's sweep computes in-process, whatever the thread count.

mod cli_common;

use aimd_core::{Algorithm, ScenarioFile, SweepColumn, TIMESERIES_COLUMNS, simulate};
use cli_common::*;
use std::path::Path;

fn run_sweep(out: &Path, extra: &[&str]) -> String {
    let assert = cli()
        .arg("run")
        .arg(repo("tests/data/sweep.toml"))
        .arg("--out")
        .arg(out)
        .args(extra)
        .assert()
        .success();
    String::from_utf8_lossy(&assert.get_output().stdout).to_string()
}

#[test]
fn the_sweep_table_holds_the_core_sweep_run_by_run() {
    let out = tempfile::tempdir().unwrap();
    let stdout = run_sweep(out.path(), &["-j", "2"]);
    assert!(stdout.starts_with("sweep: 12 of 12 runs in "), "{stdout}");

    let file = ScenarioFile::from_path(&repo("tests/data/sweep.toml")).unwrap();
    let spec = file.sweep.as_ref().unwrap();
    let sweep = spec.build(file.scenario.clone(), file.runs[0].config.clone()).unwrap();
    let result = sweep.run(&()).unwrap();
    let table = result.table();

    let csv = Csv::read(&out.path().join("sweep.csv"));
    let mut header = vec!["run", "threshold_set", "delay", "seed"];
    header.extend(TIMESERIES_COLUMNS);
    assert_eq!(csv.header, header);
    // 2 thresholds x 2 delays x 3 seeds, 2 records each (steps 200 and 400), 2 resources.
    assert_eq!(csv.rows.len(), 12 * 2 * 2);
    assert_eq!(csv.rows.len(), table.run.len());
    let SweepColumn::Float(thresholds) = &table.columns[0].1 else {
        panic!()
    };
    for (r, &threshold) in thresholds.iter().enumerate() {
        assert_eq!(csv.s(r, "run"), table.run[r].to_string());
        same(csv.f(r, "threshold_set"), threshold, "threshold_set");
        same(csv.f(r, "total_demand"), table.series.total_demand[r], "total_demand");
        same(
            csv.f(r, "mean_rel_distance"),
            table.series.mean_rel_distance.as_ref().unwrap()[r],
            "mean_rel_distance",
        );
        // A fixed threshold: the recorded gamma_j(k) is the swept one.
        same(csv.f(r, "threshold"), threshold, "the recorded threshold");
    }
    // Run 7 = threshold 0.95, delay 1, seed 4 (first setting slowest, seeds innermost):
    // the same numbers as that run alone.
    let row = (0..csv.rows.len()).find(|&r| csv.s(r, "run") == "7").unwrap();
    assert_eq!(
        (csv.s(row, "threshold_set"), csv.s(row, "delay"), csv.s(row, "seed")),
        ("0.95", "1", "4")
    );
    let mut config = file.runs[0].config.clone();
    config.seed = 4;
    let mut resources = file.scenario.resources().to_vec();
    for r in &mut resources {
        r.threshold = 0.95;
    }
    let alone = std::sync::Arc::new(aimd_core::Scenario::new(resources, file.scenario.agents().clone()).unwrap());
    assert_eq!(config.algorithm, Algorithm::Stochastic);
    let single = simulate(&alone, &config).unwrap();
    let first = &single.records[0];
    same(csv.f(row, "total_demand"), first.total_demand[0], "run 7 alone");
    same(csv.f(row, "cost_average"), first.cost_average, "run 7 alone");

    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("sweep.json")).unwrap()).unwrap();
    assert_eq!(s["runs"], 12);
    assert_eq!(s["complete"], true);
    assert_eq!(s["table"], "sweep.csv");
    assert_eq!(s["rows"], 48);
    assert_eq!(s["settings"][1]["name"], "delay");
    assert_eq!(s["settings"][1]["kind"], "int");
    assert_eq!(s["optimum"]["method"], "separable");
    assert_clean_outputs(out.path());
}

#[test]
fn one_thread_or_many_write_the_same_table() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    run_sweep(a.path(), &["-j", "1", "--quiet"]);
    run_sweep(b.path(), &["-j", "3", "--quiet"]);
    let read = |d: &Path| std::fs::read(d.join("sweep.csv")).unwrap();
    assert_eq!(read(a.path()), read(b.path()));
}

#[test]
fn sweep_json_and_overrides() {
    let out = tempfile::tempdir().unwrap();
    let stdout = run_sweep(out.path(), &["--json", "--steps", "100", "--no-optimum", "--quiet"]);
    let doc: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(doc["sweep"]["runs"], 12);
    assert_eq!(doc["sweep"]["complete"], true);
    // record_every 200 > steps 100: the last step is the one record.
    assert_eq!(doc["sweep"]["rows"], 12 * 2);
    let csv = Csv::read(&out.path().join("sweep.csv"));
    assert!(csv.rows.iter().all(|r| r[csv.col("step")] == "100"));
    assert!(csv.rows.iter().all(|r| r[csv.col("mean_rel_distance")].is_empty()));
}

#[test]
fn validate_counts_the_sweep_and_bad_sweeps_are_input_errors() {
    let stdout = cli()
        .arg("validate")
        .arg(repo("tests/data/sweep.toml"))
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let stdout = String::from_utf8(stdout).unwrap();
    assert!(
        stdout.contains("sweep: 12 runs over threshold, delay, seed"),
        "{stdout}"
    );
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(repo("tests/data/sweep.toml"))
        .unwrap()
        .replace("delay = [1, 2]", "delay = [1, -2]");
    std::fs::copy(repo("tests/data/small_agents.csv"), dir.path().join("small_agents.csv")).unwrap();
    std::fs::write(dir.path().join("bad.toml"), text).unwrap();
    let err = cli()
        .arg("validate")
        .arg(dir.path().join("bad.toml"))
        .assert()
        .code(2)
        .get_output()
        .stderr
        .clone();
    let err = String::from_utf8(err).unwrap();
    assert!(
        err.contains("sweep.grid.delay = -2 is out of range: expected a non-negative integer"),
        "{err}"
    );
}
