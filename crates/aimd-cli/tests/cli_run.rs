//! End-to-end tests of `aimd-cli run`, `optimum`, `validate` and `init`: the files the
//! binary writes must hold exactly what the core computes in-process for the same scenario.

mod cli_common;

use aimd_core::{RunConfig, RunResult, ScenarioFile, TIMESERIES_COLUMNS, Timeseries, simulate};
use cli_common::*;
use std::path::Path;

/// Runs `run` of `file` in-process with `steps` steps.
fn in_process(file: &ScenarioFile, run: usize, steps: Option<u64>) -> RunResult {
    let mut config: RunConfig = file.runs[run].config.clone();
    if let Some(s) = steps {
        config.steps = s;
    }
    simulate(&file.scenario, &config).unwrap()
}

/// Checks every output file of one run against the in-process result.
fn check_run(dir: &Path, file: &ScenarioFile, run: usize, r: &RunResult) {
    check_summary(dir, file, run, r);
    check_agents(dir, file, r);
    check_timeseries(dir, file, run, r);
    check_traces(dir, file, run, r);
}

/// The resource names and `(n, m)` of the run's scenario.
fn shape(file: &ScenarioFile) -> (Vec<String>, usize, usize) {
    let names: Vec<String> = file.scenario.resources().iter().map(|x| x.name.clone()).collect();
    let (n, m) = (file.scenario.n_agents(), names.len());
    (names, n, m)
}

/// summary.json: the run's counts, final record, optimum and predicted events.
fn check_summary(dir: &Path, file: &ScenarioFile, run: usize, r: &RunResult) {
    let (names, n, _) = shape(file);
    let s = summary(dir);
    assert_eq!(s["run"], file.runs[run].name.as_str());
    assert_eq!(s["algorithm"], r.algorithm.name());
    assert_eq!(s["steps"], r.steps);
    assert_eq!(s["requested_steps"], r.requested_steps);
    assert_eq!(s["complete"], true);
    assert_eq!(s["agents"], n);
    assert_eq!(s["resources"], serde_json::json!(names));
    assert_eq!(json_u64s(&s["events"]), r.events, "events");
    assert_eq!(json_u64s(&s["lambda_clamped"]), r.lambda_clamped);
    assert!(s["wall_seconds"].as_f64().unwrap() >= 0.0);
    let last = r.last_record().unwrap();
    assert_eq!(s["final"]["step"], last.step);
    for (a, b) in json_f64s(&s["final"]["derivative_spread"]).iter().zip(&last.gradient) {
        same(*a, b.spread, "derivative_spread");
    }
    for (a, b) in json_f64s(&s["final"]["sum_average"]).iter().zip(&last.sum_average) {
        same(*a, *b, "sum_average");
    }
    match (&r.optimum, &last.distance) {
        (Some(o), Some(d)) => {
            for (a, b) in json_f64s(&s["optimum"]["prices"]).iter().zip(&o.prices) {
                same(*a, *b, "prices");
            }
            same(s["optimum"]["objective"].as_f64().unwrap(), o.objective, "objective");
            assert_eq!(s["optimum"]["method"], o.method.name());
            for (a, b) in json_f64s(&s["final"]["mean_rel_distance"]).iter().zip(&d.mean_rel) {
                same(*a, *b, "mean_rel_distance");
            }
            for (a, b) in json_f64s(&s["final"]["max_abs_distance"]).iter().zip(&d.max_abs) {
                same(*a, *b, "max_abs_distance");
            }
            same(s["final"]["cost_ratio"].as_f64().unwrap(), d.cost_ratio, "cost_ratio");
        }
        (None, None) => {
            assert!(s["optimum"].is_null());
            assert!(s["final"]["mean_rel_distance"].is_null());
            assert!(s["final"]["cost_ratio"].is_null());
        }
        _ => panic!("optimum and distance disagree"),
    }
    // The predicted events beside the counted ones: the core's prediction for the run's steps.
    let mut config = file.runs[run].config.clone();
    config.steps = r.steps;
    match aimd_core::predict_events(&file.scenario, &config, r.optimum.as_deref()) {
        Ok(p) => {
            let got = &s["predicted_events"];
            assert_eq!(got["law"], p.law.name());
            assert_eq!(json_f64s(&got["rate"]), p.rate, "predicted rate");
            assert_eq!(json_f64s(&got["events"]), p.events, "predicted events");
            same(got["bits_per_step"].as_f64().unwrap(), p.bits_per_step, "bits_per_step");
            assert_eq!(got["caveats"], serde_json::json!(p.caveats));
        }
        Err(_) => assert!(s["predicted_events"].is_null(), "{}", s["predicted_events"]),
    }
}

/// agents.csv: one row per agent and resource, agent-major.
fn check_agents(dir: &Path, file: &ScenarioFile, r: &RunResult) {
    let (names, n, m) = shape(file);
    let a = Csv::read(&dir.join("agents.csv"));
    assert_eq!(
        a.header,
        ["agent", "resource", "demand", "average", "gradient", "optimum"]
    );
    assert_eq!(a.rows.len(), n * m);
    for i in 0..n {
        for (j, name) in names.iter().enumerate() {
            let row = i * m + j;
            let k = j * n + i;
            assert_eq!(a.s(row, "agent"), i.to_string());
            assert_eq!(a.s(row, "resource"), name);
            same(a.f(row, "demand"), r.demand[k], "demand");
            same(a.f(row, "average"), r.average[k], "average");
            same(a.f(row, "gradient"), r.gradient[k], "gradient");
            match &r.optimum {
                Some(o) => same(a.f(row, "optimum"), o.x[k], "optimum"),
                None => assert_eq!(a.s(row, "optimum"), ""),
            }
        }
    }
}

/// timeseries.csv: the core's long format, resources by name.
fn check_timeseries(dir: &Path, file: &ScenarioFile, run: usize, r: &RunResult) {
    let (names, _, m) = shape(file);
    let t = Csv::read(&dir.join("timeseries.csv"));
    assert_eq!(t.header, TIMESERIES_COLUMNS);
    let ts = Timeseries::from_records(&r.records);
    assert_eq!(t.rows.len(), r.records.len() * m);
    assert_eq!(t.rows.len(), ts.len());
    let every = file.runs[run].config.record_every;
    assert_eq!(
        r.records.len() as u64,
        r.steps / every + u64::from(!r.steps.is_multiple_of(every))
    );
    for row in 0..ts.len() {
        assert_eq!(t.s(row, "step"), ts.step[row].to_string());
        assert_eq!(t.s(row, "resource"), names[ts.resource[row]]);
        assert_eq!(t.s(row, "events"), ts.events[row].to_string());
        assert_eq!(t.s(row, "lambda_clamped"), ts.lambda_clamped[row].to_string());
        for (col, v) in [
            ("total_demand", &ts.total_demand),
            ("sum_average", &ts.sum_average),
            ("grad_min", &ts.grad_min),
            ("grad_max", &ts.grad_max),
            ("grad_mean", &ts.grad_mean),
            ("grad_std", &ts.grad_std),
            ("grad_spread", &ts.grad_spread),
            ("cost_average", &ts.cost_average),
            ("cost_demand", &ts.cost_demand),
            ("threshold", &ts.threshold),
        ] {
            same(t.f(row, col), v[row], col);
        }
        for (col, v) in [
            ("mean_rel_distance", &ts.mean_rel_distance),
            ("max_abs_distance", &ts.max_abs_distance),
            ("cost_ratio", &ts.cost_ratio),
        ] {
            match v {
                Some(v) => same(t.f(row, col), v[row], col),
                None => assert_eq!(t.s(row, col), "", "{col} must be empty without an optimum"),
            }
        }
    }
}

/// traces.csv: every step 0..=K of every traced agent.
fn check_traces(dir: &Path, file: &ScenarioFile, run: usize, r: &RunResult) {
    let (names, n, m) = shape(file);
    let traced = &file.runs[run].config.trace;
    if traced.is_empty() {
        assert!(!dir.join("traces.csv").exists());
    } else {
        let tr = Csv::read(&dir.join("traces.csv"));
        assert_eq!(
            tr.header,
            ["step", "agent", "resource", "demand", "average", "gradient"]
        );
        let len = r.steps as usize + 1;
        assert_eq!(tr.rows.len(), traced.len() * len * m);
        for (a, trace) in r.traces.iter().enumerate() {
            assert_eq!(trace.agent, traced[a]);
            for k in 0..len {
                for (j, name) in names.iter().enumerate() {
                    let row = (a * len + k) * m + j;
                    assert_eq!(tr.s(row, "step"), k.to_string());
                    assert_eq!(tr.s(row, "agent"), trace.agent.to_string());
                    assert_eq!(tr.s(row, "resource"), name);
                    same(tr.f(row, "demand"), trace.demand[k * m + j], "trace demand");
                    same(tr.f(row, "average"), trace.average[k * m + j], "trace average");
                    same(tr.f(row, "gradient"), trace.gradient[k * m + j], "trace gradient");
                }
            }
        }
        // The traced agent's last row is its final state in agents.csv.
        let i = traced[0];
        same(
            tr.f(len * m - 1, "average"),
            r.average[(m - 1) * n + i],
            "trace end = final average",
        );
    }
}

#[test]
fn paper_scenario_outputs_match_the_core() {
    let out = tempfile::tempdir().unwrap();
    let path = repo("scenarios/paper.toml");
    let assert = cli()
        .args(["run", "--quiet", "--steps", "400", "--out"])
        .arg(out.path())
        .arg(&path)
        .assert()
        .success();
    assert!(assert.get_output().stdout.is_empty(), "--quiet prints no table");
    let file = ScenarioFile::from_path(&path).unwrap();
    assert_eq!(file.scenario.n_agents(), 60);
    assert_eq!(file.runs.len(), 2);
    for (k, run) in file.runs.iter().enumerate() {
        let r = in_process(&file, k, Some(400));
        check_run(&out.path().join(&run.name), &file, k, &r);
    }
    assert_clean_outputs(out.path());
}

#[test]
fn paper_scenario_is_the_papers_experiment() {
    let file = ScenarioFile::from_path(&repo("scenarios/paper.toml")).unwrap();
    assert_eq!(file.scenario.resources(), aimd_core::Resource::paper().as_slice());
    let algorithms: Vec<_> = file.runs.iter().map(|r| r.config.algorithm).collect();
    assert_eq!(
        algorithms,
        [aimd_core::Algorithm::Deterministic, aimd_core::Algorithm::Stochastic]
    );
    for r in &file.runs {
        assert_eq!(r.config.steps, 30_000);
        assert_eq!(r.config.trace, [42]);
        assert_eq!(r.config.delay, 1);
        assert!(r.config.optimum.is_some());
    }
    let million = ScenarioFile::from_path(&repo("scenarios/million.toml")).unwrap();
    assert_eq!(million.scenario.n_agents(), 1_000_000);
    assert!(million.runs.iter().all(|r| r.config.optimum.is_some()));
}

#[test]
fn csv_agents_scenario_with_three_algorithms_matches_the_core() {
    let out = tempfile::tempdir().unwrap();
    let path = repo("tests/data/small.toml");
    let assert = cli()
        .arg("run")
        .arg(&path)
        .arg("--out")
        .arg(out.path())
        .assert()
        .success();
    let stdout = String::from_utf8_lossy(&assert.get_output().stdout).to_string();
    let file = ScenarioFile::from_path(&path).unwrap();
    let names: Vec<_> = file.runs.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(names, ["det", "sto", "classic"]);
    for (k, run) in file.runs.iter().enumerate() {
        let r = in_process(&file, k, None);
        check_run(&out.path().join(&run.name), &file, k, &r);
        // The table names each run on its first line, then one line per resource with
        // the resource's events.
        let at = stdout
            .lines()
            .position(|l| l.starts_with(&format!("{} ", run.name)))
            .unwrap_or_else(|| panic!("{stdout}"));
        let lines: Vec<&str> = stdout.lines().skip(at).take(r.events.len()).collect();
        for ((line, e), name) in lines.iter().zip(&r.events).zip(file.scenario.resources()) {
            let cells: Vec<&str> = line.split_whitespace().collect();
            let short: String = name.name.chars().take(7).collect();
            assert!(
                line.contains(&short) && cells.contains(&e.to_string().as_str()),
                "{line}"
            );
        }
    }
    for line in stdout.lines() {
        assert!(line.chars().count() < 80, "wider than a terminal: {line}");
    }
    assert_clean_outputs(out.path());
}

#[test]
fn overrides_threads_and_default_output_directory() {
    let work = tempfile::tempdir().unwrap();
    for f in ["small.toml", "small_agents.csv"] {
        std::fs::copy(repo(&format!("tests/data/{f}")), work.path().join(f)).unwrap();
    }
    // No --out: out/<scenario stem>/<run>/ under the working directory.
    cli()
        .current_dir(work.path())
        .args([
            "run",
            "-q",
            "small.toml",
            "--steps",
            "120",
            "--seed",
            "9",
            "--threads",
            "1",
        ])
        .assert()
        .success();
    cli()
        .current_dir(work.path())
        .args([
            "run",
            "-q",
            "small.toml",
            "--steps",
            "120",
            "--seed",
            "9",
            "--threads",
            "2",
            "--out",
            "two",
        ])
        .assert()
        .success();
    let file = ScenarioFile::from_path(&work.path().join("small.toml")).unwrap();
    for run in ["det", "sto", "classic"] {
        let one = work.path().join("out/small").join(run);
        let s = summary(&one);
        assert_eq!(s["steps"], 120);
        assert_eq!(s["config"]["seed"], 9);
        assert_eq!(s["config"]["threads"], 1);
        // The thread count changes nothing in the numbers.
        for f in ["agents.csv", "timeseries.csv"] {
            let a = std::fs::read(one.join(f)).unwrap();
            let b = std::fs::read(work.path().join("two").join(run).join(f)).unwrap();
            assert!(a == b, "{run}/{f} differs between 1 and 2 threads");
        }
    }
    // The seed override reaches S-AIMD: same events as in-process with seed 9.
    let mut config = file.runs[1].config.clone();
    config.steps = 120;
    config.seed = 9;
    let r = simulate(&file.scenario, &config).unwrap();
    assert_eq!(
        json_u64s(&summary(&work.path().join("out/small/sto"))["events"]),
        r.events
    );
    // --no-optimum: empty distance columns.
    cli()
        .current_dir(work.path())
        .args([
            "run",
            "-q",
            "small.toml",
            "--steps",
            "50",
            "--no-optimum",
            "--out",
            "noopt",
        ])
        .assert()
        .success();
    let t = Csv::read(&work.path().join("noopt/det/timeseries.csv"));
    assert!(t.rows.iter().all(|r| r[t.col("cost_ratio")].is_empty()));
    assert!(summary(&work.path().join("noopt/det"))["optimum"].is_null());
}

#[test]
fn optimum_command_prints_prices_and_writes_x() {
    let out = tempfile::tempdir().unwrap();
    let csv = out.path().join("x.csv");
    let path = repo("tests/data/small.toml");
    let assert = cli()
        .args(["optimum", "--method", "separable", "--out"])
        .arg(&csv)
        .arg(&path)
        .assert()
        .success();
    let stdout = String::from_utf8_lossy(&assert.get_output().stdout).to_string();
    let file = ScenarioFile::from_path(&path).unwrap();
    let o = aimd_core::optimum::solve(&file.scenario, aimd_core::OptimumMethod::Separable).unwrap();
    for (r, p) in file.scenario.resources().iter().zip(&o.prices) {
        let line = stdout
            .lines()
            .find(|l| l.starts_with(&r.name))
            .unwrap_or_else(|| panic!("{stdout}"));
        assert!(line.contains(&p.to_string()), "price of {} missing: {line}", r.name);
    }
    // Every run's predicted events, as the core computes them.
    for run in &file.runs {
        let p = aimd_core::predict_events(&file.scenario, &run.config, Some(&o)).unwrap();
        let line = stdout
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("run {:?}", run.name)))
            .unwrap_or_else(|| panic!("no prediction for {}: {stdout}", run.name));
        for (r, (rate, events)) in file.scenario.resources().iter().zip(p.rate.iter().zip(&p.events)) {
            let want = format!("{} {events:.0} (rate {rate:.4})", r.name);
            assert!(line.contains(&want), "{want} missing: {line}");
        }
    }
    let x = Csv::read(&csv);
    assert_eq!(x.header, ["agent", "resource", "optimum"]);
    let n = file.scenario.n_agents();
    assert_eq!(x.rows.len(), n * 2);
    for i in 0..n {
        for j in 0..2 {
            same(x.f(i * 2 + j, "optimum"), o.x[j * n + i], "x*");
        }
    }
}

#[test]
fn validate_checks_and_runs_nothing() {
    let work = tempfile::tempdir().unwrap();
    let assert = cli()
        .current_dir(work.path())
        .arg("validate")
        .arg(repo("scenarios/paper.toml"))
        .assert()
        .success();
    let stdout = String::from_utf8_lossy(&assert.get_output().stdout).to_string();
    assert!(
        stdout.contains("ok: 60 agents") && stdout.contains("\"s-aimd\""),
        "{stdout}"
    );
    assert_eq!(
        std::fs::read_dir(work.path()).unwrap().count(),
        0,
        "validate wrote files"
    );
}

#[test]
fn init_writes_a_valid_example_and_refuses_to_overwrite() {
    let work = tempfile::tempdir().unwrap();
    cli().current_dir(work.path()).arg("init").assert().success();
    let path = work.path().join("scenario.toml");
    assert_eq!(std::fs::read_to_string(&path).unwrap(), aimd_core::example_scenario());
    cli()
        .current_dir(work.path())
        .arg("validate")
        .arg(&path)
        .assert()
        .success();
    let again = cli().current_dir(work.path()).arg("init").assert().code(2);
    assert!(String::from_utf8_lossy(&again.get_output().stderr).contains("--force"));
    cli()
        .current_dir(work.path())
        .args(["init", "--force"])
        .assert()
        .success();
    let stdout = cli().args(["init", "-"]).assert().success().get_output().stdout.clone();
    assert_eq!(String::from_utf8(stdout).unwrap(), aimd_core::example_scenario());
    // The example runs (shortened).
    cli()
        .current_dir(work.path())
        .args(["run", "-q", "scenario.toml", "--steps", "50"])
        .assert()
        .success();
    assert!(work.path().join("out/scenario/d-aimd/summary.json").exists());
}

#[test]
fn help_documents_the_format_and_the_outputs() {
    let out = cli().arg("--help").assert().success().get_output().stdout.clone();
    let help = String::from_utf8(out).unwrap();
    for key in [
        "[[resources]]",
        "gamma_norm",
        "tourist",
        "[[runs]]",
        "record_every",
        "summary.json",
        "traces.csv",
    ] {
        assert!(help.contains(key), "--help does not mention {key}");
    }
    for col in TIMESERIES_COLUMNS {
        assert!(help.contains(col), "--help does not mention column {col}");
    }
}

/// Ctrl-C stops at a step boundary, writes what was computed with `"complete": false` and
/// exits with 130.
#[cfg(unix)]
#[test]
fn ctrl_c_writes_partial_results_and_exits_130() {
    use std::time::{Duration, Instant};
    let work = tempfile::tempdir().unwrap();
    std::fs::copy(
        repo("tests/data/small_agents.csv"),
        work.path().join("small_agents.csv"),
    )
    .unwrap();
    let text = std::fs::read_to_string(repo("tests/data/small.toml")).unwrap();
    // Far more steps than can run before the signal; no traces, sparse records.
    let text = text
        .replace("steps = 300", "steps = 1000000000")
        .replace("record_every = 7", "record_every = 100000")
        .replace("trace = [0, 3]", "trace = []");
    std::fs::write(work.path().join("long.toml"), text).unwrap();
    let mut child = std::process::Command::new(bin())
        .current_dir(work.path())
        .args(["run", "-q", "long.toml", "--out", "o"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let status = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "no exit after Ctrl-C");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.code(), Some(130));
    let dir = work.path().join("o/det");
    let s = summary(&dir);
    assert_eq!(s["complete"], false);
    let steps = s["steps"].as_u64().unwrap();
    assert!((1..1_000_000_000).contains(&steps), "{steps}");
    assert_eq!(s["requested_steps"], 1_000_000_000u64);
    // The last record is the step reached.
    let t = Csv::read(&dir.join("timeseries.csv"));
    assert_eq!(t.s(t.rows.len() - 1, "step"), steps.to_string());
    assert_eq!(Csv::read(&dir.join("agents.csv")).rows.len(), 5 * 2);
    // The runs after the interrupted one are not started.
    assert!(!work.path().join("o/sto/summary.json").exists());
    assert_clean_outputs(work.path().join("o").as_path());
}

#[test]
fn beyond_the_paper_options_run_from_toml_and_match_the_core() {
    let out = tempfile::tempdir().unwrap();
    let path = repo("tests/data/beyond.toml");
    cli()
        .arg("run")
        .arg(&path)
        .arg("--out")
        .arg(out.path())
        .arg("--quiet")
        .assert()
        .success();
    let file = ScenarioFile::from_path(&path).unwrap();
    for (k, run) in file.runs.iter().enumerate() {
        let r = in_process(&file, k, None);
        let dir = out.path().join(&run.name);
        check_run(&dir, &file, k, &r);
        let s = summary(&dir);
        assert_eq!(json_u64s(&s["bits_lost"]), r.bits_lost, "{}", run.name);
    }
    let lossy = summary(&out.path().join("lossy-late"));
    assert!(json_u64s(&lossy["bits_lost"]).iter().all(|&b| b > 0));
    assert_eq!(lossy["config"]["channel"]["loss"]["model"], "gilbert_elliott");
    let churn = summary(&out.path().join("churn-window"));
    assert_eq!(churn["config"]["population_changes"], 5);
    assert_eq!(churn["config"]["averaging"]["kind"], "window");
    assert_clean_outputs(out.path());
}
