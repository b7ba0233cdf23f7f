//! Absurd sizes fail fast: every allocation whose size comes from input is checked against
//! the memory limit first, with an error naming the key, the bytes needed and the limit.
//! None of these tests allocates the size it asks for (they would abort if a check were
//! missing).

use aimd_core::{
    Agents, AimdError, Algorithm, Columns, ColumnsMut, Cost, CustomCost, Engine, Gradient, MemoryLimit,
    PopulationSchedule, RandomChurn, RunConfig, Scenario, ScenarioFile, SeparablePolynomial, Simulation, Term,
    read_terms_csv, read_terms_csv_span,
};
use std::ops::Range;
use std::path::Path;
use std::sync::Arc;

/// A memory error for `key`, whose message names the bytes and the limit.
fn assert_memory(e: AimdError, key: &str) {
    let msg = e.to_string();
    match &e {
        AimdError::Memory {
            name, needed, limit, ..
        } => {
            assert_eq!(name, key, "{msg}");
            assert!(needed > &u128::from(*limit), "{msg}");
            assert!(msg.contains(&format!("{needed} bytes")), "{msg}");
            assert!(msg.contains(&format!("{limit} bytes")), "{msg}");
        }
        other => panic!("expected a memory error for {key}, got {other:?}"),
    }
    assert!(e.is_input_error(), "{msg}");
}

const RESOURCES: &str = r#"
[[resources]]
name = "RAM"
capacity = 32
alpha = 0.025
beta = 0.7
gamma_norm = 0.011111111111111112

[[resources]]
name = "CPU"
capacity = 20
alpha = 0.02
beta = 0.85
gamma_norm = 0.011111111111111112

[[resources]]
name = "disk"
capacity = 25
alpha = 0.0225
beta = 0.75
gamma_norm = 0.011111111111111112
"#;

fn parse(text: &str) -> aimd_core::Result<ScenarioFile> {
    ScenarioFile::from_toml_str(text, Path::new("."), "test.toml")
}

#[test]
fn tourist_counts_beyond_memory_are_errors() {
    for count in ["1000000000000", "9223372036854775807"] {
        let text = format!("{RESOURCES}\n[agents]\ntourist = {{ count = {count} }}\n");
        let e = parse(&text).unwrap_err();
        assert!(e.to_string().contains(count), "{e}");
        assert_memory(e, "agents.tourist.count");
    }
    assert_memory(Agents::tourist(1_000_000_000_000, 1).unwrap_err(), "agents.count");
    assert_memory(Agents::tourist(usize::MAX, 1).unwrap_err(), "agents.count");
    // A lowered limit applies to ordinary sizes, a raised one lets them through.
    // Tourist costs take 4 bytes per agent: 400 KB here.
    let small = MemoryLimit::bytes(1 << 18);
    assert_memory(small.scope(|| Agents::tourist(100_000, 1)).unwrap_err(), "agents.count");
    assert!(MemoryLimit::bytes(1 << 30).scope(|| Agents::tourist(10_000, 1)).is_ok());
}

#[test]
fn separable_terms_with_huge_indices_are_errors() {
    let t = |agent, resource| Term {
        agent,
        resource,
        coef: 1.0,
        power: 2.0,
    };
    let e = SeparablePolynomial::from_terms(1_000_000_000_001, 1, &[t(1_000_000_000_000, 0)]).unwrap_err();
    assert_memory(e, "n");
    let e = SeparablePolynomial::from_terms(10_000_000_000_000, 1, &[t(0, 0)]).unwrap_err();
    assert_memory(e, "n");
    let e = SeparablePolynomial::from_terms(1, 1 << 50, &[t(0, 0)]).unwrap_err();
    assert_memory(e, "m");
}

/// Custom costs of any size: nothing is allocated until a run starts.
struct Flat {
    n: usize,
    m: usize,
}

impl Cost for Flat {
    fn cost_block(&self, _agents: Range<usize>, _x: Columns<'_>, out: &mut [f64]) -> aimd_core::Result<()> {
        out.fill(0.0);
        Ok(())
    }
}

impl Gradient for Flat {
    fn gradient_block(&self, _agents: Range<usize>, _x: Columns<'_>, _out: ColumnsMut<'_>) -> aimd_core::Result<()> {
        Ok(())
    }
    fn gradient_ratio_at_zero(&self, _agent: usize, _j: usize, _x: Columns<'_>) -> Option<f64> {
        None
    }
}

impl CustomCost for Flat {
    fn n_agents(&self) -> usize {
        self.n
    }
    fn n_resources(&self) -> usize {
        self.m
    }
}

fn custom_scenario(n: usize) -> Arc<Scenario> {
    let agents = Agents::custom(Arc::new(Flat { n, m: 3 })).unwrap();
    Arc::new(Scenario::new(aimd_core::Resource::paper(), agents).unwrap())
}

#[test]
fn the_state_of_a_run_is_checked_before_it_is_made() {
    let s = custom_scenario(1_000_000_000_000);
    let mut c = RunConfig::new(Algorithm::Deterministic, 10);
    c.optimum = None;
    assert_memory(Simulation::new(s.clone(), c.clone()).unwrap_err(), "agents");
    assert_memory(Engine::new(s, &c).unwrap_err(), "agents");
}

#[test]
fn traces_records_and_windows_are_checked() {
    let s = Arc::new(Scenario::paper(1).unwrap());
    let mut c = RunConfig::new(Algorithm::Deterministic, 1_000_000_000_000);
    c.optimum = None;
    c.trace = vec![0];
    c.record_every = c.steps;
    assert_memory(Simulation::new(s.clone(), c.clone()).unwrap_err(), "trace");
    c.trace.clear();
    c.record_every = 1;
    assert_memory(Simulation::new(s.clone(), c.clone()).unwrap_err(), "record_every");
    // The same run with a sparse record fits: nothing else grows with the steps.
    c.record_every = 1_000_000;
    assert!(Simulation::new(s.clone(), c.clone()).is_ok());
    c.steps = 100;
    c.record_every = 10;
    c.averaging = aimd_core::Averaging::Window { steps: 100_000 };
    let tight = MemoryLimit::bytes(64 << 20);
    assert_memory(
        tight.scope(|| Engine::new(s.clone(), &c)).unwrap_err(),
        "averaging.steps",
    );
    c.averaging = aimd_core::Averaging::Window { steps: 1_000 };
    assert!(
        tight
            .scope(|| Simulation::new(s.clone(), c.clone())?.run(&mut ()))
            .is_ok()
    );
}

#[test]
fn random_churn_is_drawn_over_the_steps_that_run() {
    let s = Arc::new(Scenario::paper(1).unwrap());
    let churn = RandomChurn {
        initial: 30,
        arrival_rate: 0.5,
        mean_lifetime: 1.0,
        cap: 60,
        seed: 3,
    };
    let mut c = RunConfig::new(Algorithm::Deterministic, 1_000_000_000_000);
    c.optimum = None;
    c.record_every = c.steps;
    c.population = PopulationSchedule {
        random: Some(churn.clone()),
        ..PopulationSchedule::default()
    };
    assert_memory(Simulation::new(s.clone(), c.clone()).unwrap_err(), "population.random");
    assert_memory(churn.schedule(60, c.steps).unwrap_err(), "population.random");
    // Over 50 steps (a --steps override) it is drawn for those 50 only, when the run starts.
    c.steps = 50;
    c.record_every = 10;
    let r = Simulation::new(s.clone(), c.clone()).unwrap().run(&mut ()).unwrap();
    assert_eq!(r.population, churn.schedule(60, 50).unwrap());
    assert!(r.population.changes.iter().all(|ch| ch.step <= 50));
    assert!(!r.population.changes.is_empty());
    // Without arrivals nothing is drawn per step: a long schedule is quick and small.
    let leaving = RandomChurn {
        arrival_rate: 0.0,
        ..churn
    };
    let sched = leaving.schedule(60, u64::MAX).unwrap();
    assert_eq!(sched.changes.len(), 30);
}

#[test]
fn csv_input_has_a_size_and_a_line_bound() {
    let dir = tempfile_dir("csv");
    let long = dir.join("long.csv");
    std::fs::write(
        &long,
        format!("agent,resource,coef,power\n0,0,1,{}\n", "2".repeat(10_000)),
    )
    .unwrap();
    let e = read_terms_csv(&long).unwrap_err().to_string();
    assert!(e.contains(":2:") && e.contains("longer than 4096 bytes"), "{e}");
    let ok = dir.join("ok.csv");
    let mut text = String::from("agent,resource,coef,power\n");
    for i in 0..1000 {
        text.push_str(&format!("{i},0,1.5,2\n"));
    }
    std::fs::write(&ok, &text).unwrap();
    assert_eq!(read_terms_csv(&ok).unwrap().n_agents(), 1000);
    let e = MemoryLimit::bytes(64 << 10).scope(|| read_terms_csv(&ok)).unwrap_err();
    assert_memory(e, &ok.display().to_string());
    let big = dir.join("big.csv");
    std::fs::write(&big, "agent,resource,coef,power\n1000000000000,0,1,2\n").unwrap();
    let e = read_terms_csv(&big).unwrap_err();
    assert!(e.to_string().contains("largest agent index"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[cfg(unix)]
#[test]
fn endless_input_files_fail_fast() {
    let e = read_terms_csv("/dev/zero").unwrap_err().to_string();
    assert!(
        e.starts_with("/dev/zero:1:") && e.contains("longer than 4096 bytes"),
        "{e}"
    );
    let e = ScenarioFile::from_path(Path::new("/dev/zero")).unwrap_err();
    assert!(e.is_input_error() && e.to_string().contains("/dev/zero"), "{e}");
    let dir = tempfile_dir("zero");
    std::fs::write(
        dir.join("s.toml"),
        format!("{RESOURCES}\n[agents]\ncsv = \"/dev/zero\"\n"),
    )
    .unwrap();
    let e = ScenarioFile::from_path(&dir.join("s.toml")).unwrap_err().to_string();
    assert!(e.contains("longer than 4096 bytes"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

fn tempfile_dir(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("aimd-memory-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A rank of a sharded run streams a terms CSV and keeps its span only: the same costs,
/// term for term, as the whole file cut to the span (terms of one power added in file
/// order), and under a limit that the whole read does not fit (the file is more than an
/// eighth of it) a small span's read does. Bad rows and spans are errors naming the file.
#[test]
fn a_terms_csv_window_is_streamed_and_holds_the_window_only() {
    let dir = std::env::temp_dir().join(format!("aimd-span-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("terms.csv");
    let mut text = String::from("agent,resource,coef,power\n");
    for i in 0..3000usize {
        text.push_str(&format!("{i},0,{},2\n", 1.0 + (i % 7) as f64 / 3.0));
        text.push_str(&format!("{i},1,{},{}\n", 0.5 + (i % 5) as f64 / 7.0, [1.5, 3.0][i % 2]));
        if i % 3 == 0 {
            // A second term of the same power: added to the first.
            text.push_str(&format!("{i},0,{},2\n", 0.1 + (i % 11) as f64 / 13.0));
        }
    }
    std::fs::write(&p, &text).unwrap();
    let whole = read_terms_csv(&p).unwrap();
    for w in [0..1000, 1000..3000, 2999..3000, 0..3000, 3000..3000] {
        let part = read_terms_csv_span(&p, &|n| {
            assert_eq!(n, 3000);
            w.clone()
        })
        .unwrap();
        assert_eq!(part.stored(), w);
        assert_eq!((part.n_agents(), part.n_resources()), (3000, 2));
        let want = whole.span(w.clone()).unwrap();
        assert_eq!(part.terms(), want.terms(), "{w:?}");
        for j in 0..2 {
            assert_eq!(part.powers(j), whole.powers(j), "{w:?}");
        }
    }
    let limit = MemoryLimit::bytes(64 << 10);
    assert!(text.len() as u64 > (64 << 10) / 8);
    assert_memory(
        limit.scope(|| read_terms_csv(&p)).unwrap_err(),
        &p.display().to_string(),
    );
    let part = limit.scope(|| read_terms_csv_span(&p, &|_| 0..100)).unwrap();
    assert_eq!(part.stored(), 0..100);
    let e = read_terms_csv_span(&p, &|n| 0..n + 1).unwrap_err().to_string();
    assert!(e.contains("the span 0..3001 is not a range of the 3000 agents"), "{e}");
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "agent,resource,coef,power\n0,0,1,2\n1,0,-1,2\n").unwrap();
    let e = read_terms_csv_span(&bad, &|n| 0..n).unwrap_err().to_string();
    assert_eq!(e, read_terms_csv(&bad).unwrap_err().to_string());
    assert!(e.contains(":3:") && e.contains("coef"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A shard counts the traces of its own traced agents (and the first shard one more, in
/// transit while it writes), not every traced agent's: 20 traced agents over 10^5 steps
/// (about 288 MB of traces) all in the last of 3 shards fail that shard alone under 100 MB.
#[test]
fn a_shard_counts_only_its_own_traces() {
    use aimd_core::{Shard, ThreadGroup, shard_ranges};
    let s = Arc::new(Scenario::paper_scaled(6000, 1).unwrap());
    let mut c = RunConfig::new(Algorithm::Deterministic, 100_000);
    c.optimum = None;
    c.record_every = 100_000;
    c.trace = (4100..4120).collect();
    let g = ThreadGroup::new(3);
    let limit = MemoryLimit::bytes(100 << 20);
    let mut results: Vec<Result<Simulation, AimdError>> = shard_ranges(6000, 3)
        .into_iter()
        .map(|agents| {
            let shard = Shard {
                agents,
                group: g.clone(),
            };
            limit.scope(|| Simulation::new_shard(s.clone(), c.clone(), shard))
        })
        .collect();
    assert!(results[0].is_ok() && results[1].is_ok());
    match results.pop() {
        Some(Err(e)) => assert_memory(e, "trace"),
        _ => panic!("the shard of the traced agents fits 100 MB"),
    }
    // The whole run holds every trace.
    assert_memory(
        limit.scope(|| Simulation::new(s.clone(), c.clone())).unwrap_err(),
        "trace",
    );
}
