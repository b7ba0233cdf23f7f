//! End-to-end tests of the command line's output for scripts and logs: `--json` (run table
//! and `optimum`), `validate -`, and progress lines when stderr is not a terminal. Parquet
//! tables are tested in `cli_parquet.rs`.

mod cli_common;

use cli_common::*;
use std::path::Path;

#[test]
fn run_json_is_one_document_with_every_run() {
    let out = tempfile::tempdir().unwrap();
    let assert = cli()
        .arg("run")
        .arg(repo("tests/data/small.toml"))
        .arg("-o")
        .arg(out.path())
        .arg("--json")
        .assert()
        .success();
    let doc: serde_json::Value = serde_json::from_slice(&assert.get_output().stdout).unwrap();
    let runs = doc["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 3);
    for r in runs {
        let dir = Path::new(r["dir"].as_str().unwrap());
        let s = summary(dir);
        assert_eq!(r["run"], s["run"]);
        assert_eq!(r["events"], s["events"]);
        assert_eq!(r["steps"], s["steps"]);
        assert_eq!(r["resources"], s["resources"]);
        assert_eq!(r["mean_rel_distance"], s["final"]["mean_rel_distance"]);
        assert_eq!(r["cost_ratio"], s["final"]["cost_ratio"]);
    }
    assert!(runs[2]["cost_ratio"].is_null(), "classic runs without the optimum");
    // --quiet keeps the document (scripts asked for it) but drops the chatter.
    let quiet = cli()
        .arg("run")
        .arg(repo("tests/data/small.toml"))
        .arg("-o")
        .arg(out.path())
        .args(["--json", "--quiet"])
        .assert()
        .success();
    let doc: serde_json::Value = serde_json::from_slice(&quiet.get_output().stdout).unwrap();
    assert_eq!(doc["runs"].as_array().unwrap().len(), 3);
    assert!(quiet.get_output().stderr.is_empty());
}

#[test]
fn optimum_json_carries_the_core_struct_without_x() {
    let path = repo("tests/data/small.toml");
    let out = cli()
        .args(["optimum", "--json", "--method", "separable"])
        .arg(&path)
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let doc: serde_json::Value = serde_json::from_slice(&out).unwrap();
    let file = aimd_core::ScenarioFile::from_path(&path).unwrap();
    let o = aimd_core::optimum::solve(&file.scenario, aimd_core::OptimumMethod::Separable).unwrap();
    let mut expected = serde_json::to_value(&o).unwrap();
    expected.as_object_mut().unwrap().remove("x");
    // The CLI adds the certificate's verdict beside its status (docs/cli.md).
    expected
        .as_object_mut()
        .unwrap()
        .insert("success".into(), serde_json::Value::Bool(o.success()));
    assert!(o.success(), "the small scenario's optimum is certified optimal");
    let mut got = doc["optimum"].clone();
    // Wall time differs from one solve to the next.
    for v in [&mut expected, &mut got] {
        v.as_object_mut().unwrap().remove("seconds");
    }
    assert_eq!(got, expected);
    assert!(doc["optimum"]["seconds"].as_f64().is_some());
    assert_eq!(doc["agents"], 5);
    assert_eq!(doc["resources"][1]["name"], "cpu, shared");
    same(doc["resources"][0]["price"].as_f64().unwrap(), o.prices[0], "price");
    let n = file.scenario.n_agents();
    same(
        doc["resources"][1]["sum_x"].as_f64().unwrap(),
        o.x[n..2 * n].iter().sum(),
        "sum_x",
    );
    // The event-rate law of every run, as the core predicts it at this optimum.
    let predicted = doc["predicted_events"].as_array().unwrap();
    assert_eq!(predicted.len(), file.runs.len());
    for (got, run) in predicted.iter().zip(&file.runs) {
        assert_eq!(got["run"], run.name.as_str());
        assert_eq!(got["steps"], run.config.steps);
        let want = aimd_core::predict_events(&file.scenario, &run.config, Some(&o)).unwrap();
        assert_eq!(got["prediction"]["law"], want.law.name());
        for (j, (&rate, &events)) in want.rate.iter().zip(&want.events).enumerate() {
            same(got["prediction"]["rate"][j].as_f64().unwrap(), rate, "predicted rate");
            same(
                got["prediction"]["events"][j].as_f64().unwrap(),
                events,
                "predicted events",
            );
        }
    }
}

#[test]
fn validate_reads_standard_input_as_init_writes_it() {
    let example = cli().args(["init", "-"]).assert().success().get_output().stdout.clone();
    let out = cli()
        .args(["validate", "-"])
        .write_stdin(example)
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    let out = String::from_utf8(out).unwrap();
    assert!(out.starts_with("<stdin>: ok: 60 agents"), "{out}");
    assert!(out.contains("run \"s-aimd\""), "{out}");
    let err = cli()
        .args(["validate", "-"])
        .write_stdin("[[resources]]\nname = ")
        .assert()
        .code(2)
        .get_output()
        .stderr
        .clone();
    let err = String::from_utf8(err).unwrap();
    assert!(
        err.starts_with("error: <stdin>: TOML parse error at line 2, column 8"),
        "{err}"
    );
}

#[test]
fn without_a_terminal_progress_is_plain_lines_unless_quiet() {
    let out = tempfile::tempdir().unwrap();
    let path = repo("tests/data/small.toml");
    let run = |quiet: bool| {
        let mut cmd = cli();
        cmd.arg("run")
            .arg(&path)
            .arg("-o")
            .arg(out.path())
            .args(["--steps", "20000"])
            .env("AIMD_PROGRESS_INTERVAL", "0");
        if quiet {
            cmd.arg("--quiet");
        }
        String::from_utf8(cmd.assert().success().get_output().stderr.clone()).unwrap()
    };
    let err = run(false);
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("run det: ")).collect();
    assert!(lines.len() >= 2, "{err}");
    for l in &lines {
        assert!(l.contains("/20000 steps (") && l.contains("elapsed, ETA"), "{l}");
        assert!(
            !l.contains('\r') && !l.contains('\u{1b}'),
            "no terminal control codes: {l:?}"
        );
    }
    assert!(!run(true).contains("steps ("));

    // A sweep counts runs.
    let err = String::from_utf8(
        cli()
            .arg("run")
            .arg(repo("tests/data/sweep.toml"))
            .arg("-o")
            .arg(out.path())
            .env("AIMD_PROGRESS_INTERVAL", "0")
            .assert()
            .success()
            .get_output()
            .stderr
            .clone(),
    )
    .unwrap();
    assert!(err.contains("sweep: 12/12 runs (100%)"), "{err}");
}
