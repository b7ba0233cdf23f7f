//! Agents that come and go: released demand, own-life averages, metrics over the
//! participants only, the optimum re-solved for them, and reproducibility.

use aimd_core::{
    Algorithm, ChangeKind, OptimumMethod, PopulationChange, PopulationSchedule, RunConfig, RunResult, Scenario,
    Timeseries, optimum, recovery_steps, recovery_steps_long, simulate,
};
use std::sync::Arc;

fn run(s: &Arc<Scenario>, algorithm: Algorithm, steps: u64, population: PopulationSchedule) -> RunResult {
    let mut c = RunConfig::new(algorithm, steps);
    c.record_every = 100;
    c.population = population;
    c.trace = vec![0, 5, 59];
    simulate(s, &c).unwrap()
}

#[test]
fn leaving_agents_release_their_demand_and_leave_the_metrics() {
    let s = Arc::new(Scenario::paper(3).unwrap());
    let leavers: Vec<usize> = (0..60).step_by(4).collect(); // 15 agents, agent 0 among them
    let r = run(
        &s,
        Algorithm::Deterministic,
        6_000,
        PopulationSchedule::default().leave_at(3_000, leavers.clone()),
    );
    let n = 60;
    for &i in &leavers {
        for j in 0..3 {
            assert_eq!(r.demand[j * n + i], 0.0, "agent {i} left: its demand is released");
            assert_eq!(r.optimum.as_ref().unwrap().x[j * n + i], 0.0);
        }
    }
    // The traced leaver holds still after step 3000: zero demand, frozen average.
    let t = &r.traces[0];
    assert_eq!(t.agent, 0);
    assert!(t.demand[2_999 * 3] > 0.0);
    assert_eq!(t.demand[3_000 * 3], 0.0);
    assert_eq!(t.average[3_001 * 3], t.average[6_000 * 3]);
    // Metrics after the change are over the 45 participants against their own optimum.
    let stayers: Vec<usize> = (0..60).filter(|i| i % 4 != 0).collect();
    let sub = optimum::solve(&s.subset(&stayers).unwrap(), OptimumMethod::Auto).unwrap();
    let last = r.last_record().unwrap();
    for j in 0..3 {
        let sum_avg: f64 = stayers.iter().map(|&i| r.average[j * n + i]).sum();
        assert!((last.sum_average[j] - sum_avg).abs() <= 1e-9 * sum_avg);
        let dist: f64 = stayers
            .iter()
            .enumerate()
            .map(|(k, &i)| (r.average[j * n + i] - sub.x[j * 45 + k]).abs())
            .sum();
        let total: f64 = sub.x[j * 45..(j + 1) * 45].iter().sum();
        let rel = last.distance.as_ref().unwrap().mean_rel[j];
        assert!(
            (rel - dist / total).abs() <= 1e-9,
            "resource {j}: {rel} vs {}",
            dist / total
        );
        // The 45 participants fill the capacity after the change.
        let c = s.resources()[j].capacity;
        assert!(
            (last.total_demand[j] / c - 1.0).abs() < 0.25,
            "resource {j}: total {}",
            last.total_demand[j]
        );
    }
    assert_eq!(r.optimum.as_ref().unwrap().prices, sub.prices);
}

#[test]
fn joining_agents_start_at_zero_and_average_over_their_own_life() {
    let s = Arc::new(Scenario::paper(1).unwrap());
    let r = run(
        &s,
        Algorithm::Stochastic,
        4_000,
        PopulationSchedule::default().join_at(1_500, [5, 6, 7]),
    );
    let t = r.traces.iter().find(|t| t.agent == 5).unwrap();
    for k in 0..=1_500usize {
        assert_eq!(t.demand[k * 3], 0.0, "absent until step 1500");
    }
    for j in 0..3 {
        let mut sum = 0.0;
        for k in 1_500..=4_000usize {
            sum += t.demand[k * 3 + j];
            let mean = sum / (k - 1_500 + 1) as f64;
            assert!(
                (t.average[k * 3 + j] - mean).abs() <= 1e-12 * mean.max(1e-300),
                "step {k}"
            );
        }
    }
    // Before the join the optimum is for 57 agents, after it for all 60: it was re-solved.
    let full = optimum::solve(&s, OptimumMethod::Auto).unwrap();
    assert_eq!(r.optimum.as_ref().unwrap().x, full.x);
    let early = &r.records[0];
    assert_eq!(early.step, 100);
    assert!(early.distance.is_some());
}

#[test]
fn churn_is_bit_identical_on_one_and_two_threads() {
    let s = Arc::new(Scenario::paper_scaled(20_000, 2).unwrap());
    let schedule = PopulationSchedule::default()
        .leave_at(50, (0..20_000).step_by(3))
        .join_at(120, [1, 4096, 19_999]);
    for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic] {
        let go = |threads| {
            let mut c = RunConfig::new(algorithm, 200);
            c.population = schedule.clone();
            c.threads = Some(threads);
            c.seed = 3;
            c.record_every = 50;
            simulate(&s, &c).unwrap()
        };
        let (a, b) = (go(1), go(2));
        assert_eq!(a.demand, b.demand);
        assert_eq!(a.average, b.average);
        assert_eq!(a.records, b.records);
    }
}

#[test]
fn a_fixed_schedule_changes_nothing() {
    let s = Arc::new(Scenario::paper(2).unwrap());
    let a = run(&s, Algorithm::Deterministic, 2_000, PopulationSchedule::default());
    // Leaving after the last step: the churn path, but no change inside the run.
    let b = run(
        &s,
        Algorithm::Deterministic,
        2_000,
        PopulationSchedule::default().leave_at(5_000, [3]),
    );
    assert_eq!(a.demand, b.demand);
    assert_eq!(a.average, b.average);
    assert_eq!(a.records, b.records);
}

#[test]
fn bad_schedules_are_named() {
    let s = Arc::new(Scenario::paper(1).unwrap());
    let mut c = RunConfig::new(Algorithm::Deterministic, 100);
    c.population = PopulationSchedule::default().leave_at(10, [60]);
    let e = simulate(&s, &c).unwrap_err().to_string();
    assert_eq!(
        e,
        "population.changes[0].agent = 60 is out of range: expected an agent index in 0..60"
    );
}

#[test]
fn a_step_without_participants_is_legal_and_its_metrics_are_empty() {
    // Everyone leaves at step 300, half come back at 600: the run completes, the records
    // of the empty steps have zero sums and costs, zero gradient statistics and no
    // distance (there is no optimum for nobody), and the optimum is solved again for the
    // returning agents.
    let s = Arc::new(Scenario::paper(2).unwrap());
    let back: Vec<usize> = (0..60).step_by(2).collect();
    let mut changes = PopulationSchedule::default().leave_at(300, 0..60).changes;
    changes.extend(back.iter().map(|&agent| PopulationChange {
        step: 600,
        agent,
        kind: ChangeKind::Join,
    }));
    let schedule = PopulationSchedule::from_changes(changes);
    let r = run(&s, Algorithm::Deterministic, 900, schedule);
    assert!(r.complete);
    let empty: Vec<_> = r.records.iter().filter(|x| (300..600).contains(&x.step)).collect();
    assert_eq!(empty.len(), 3);
    for rec in &empty {
        assert!(rec.distance.is_none(), "step {}", rec.step);
        assert_eq!((rec.cost_average, rec.cost_demand), (0.0, 0.0));
        assert!(rec.total_demand.iter().chain(&rec.sum_average).all(|&v| v == 0.0));
        for g in &rec.gradient {
            assert_eq!([g.min, g.max, g.mean, g.std, g.spread], [0.0; 5]);
        }
    }
    let before = r.records.iter().find(|x| x.step == 200).unwrap();
    assert!(before.distance.is_some());
    let last = r.last_record().unwrap();
    let d = last.distance.as_ref().expect("the returning agents have an optimum");
    assert!(d.mean_rel.iter().chain([&d.cost_ratio]).all(|v| v.is_finite()));
    let o = r.optimum.as_ref().unwrap();
    let sub = optimum::solve(&s.subset(&back).unwrap(), OptimumMethod::Auto).unwrap();
    assert_eq!(o.x[0], sub.x[0]);
    assert_eq!(o.x[1], 0.0, "agent 1 did not come back");

    // The long table keeps its distance columns, with no value (NaN) on the empty steps.
    let ts = Timeseries::from_records(&r.records);
    let rel = ts.mean_rel_distance.as_ref().unwrap();
    assert_eq!(rel.len(), ts.len());
    for (row, &step) in ts.step.iter().enumerate() {
        assert_eq!(rel[row].is_nan(), (300..600).contains(&step), "step {step}");
    }

    // Nobody at the end: the run still completes, with no optimum to report.
    let gone = run(
        &s,
        Algorithm::Stochastic,
        500,
        PopulationSchedule::default().leave_at(250, 0..60),
    );
    assert!(gone.complete && gone.optimum.is_none());
    assert!(gone.last_record().unwrap().distance.is_none());
    assert!(gone.demand.iter().all(|&x| x == 0.0));
}

/// `recovery_steps` on a run whose agents leave: the answer is the first recorded step at
/// or after the change whose every resource's mean relative distance is within the
/// threshold, read here from the records by hand; the long-table form agrees.
#[test]
fn recovery_steps_finds_the_first_record_back_within_the_threshold() {
    let s = Arc::new(Scenario::paper(3).unwrap());
    let leave = 3_000;
    let r = run(
        &s,
        Algorithm::Deterministic,
        8_000,
        PopulationSchedule::default().leave_at(leave, (0..60).step_by(4)),
    );
    let worst = |k: usize| {
        let d = r.records[k].distance.as_ref().unwrap();
        d.mean_rel.iter().fold(0.0f64, |a, &b| a.max(b))
    };
    // The first record at or after the change, whose optimum is that of the remaining agents.
    let before = r.records.iter().position(|x| x.step >= leave).unwrap();
    let jump = worst(before);
    // A threshold between the distance right after the change and the run's final one.
    let last = worst(r.records.len() - 1);
    assert!(last < jump);
    let threshold = 0.5 * (last + jump);
    let want = (before..r.records.len()).find(|&k| worst(k) <= threshold).unwrap();
    let changes = [leave, 0, 7_900];
    let got = recovery_steps(&r.records, &changes, threshold);
    assert_eq!(got[0], Some(r.records[want].step - leave));
    assert!(got[0].unwrap() > 0);
    let from0 = (0..r.records.len()).find(|&k| worst(k) <= threshold).unwrap();
    assert_eq!(got[1], Some(r.records[from0].step));
    let late = (0..r.records.len()).find(|&k| r.records[k].step >= 7_900 && worst(k) <= threshold);
    assert_eq!(got[2], late.map(|k| r.records[k].step - 7_900));
    assert!(got[2].is_some(), "the last record is within the threshold");
    // Never within a threshold below every distance; no optimum means no answer.
    assert_eq!(recovery_steps(&r.records, &[leave], -1.0), vec![None]);
    let ts = Timeseries::from_records(&r.records);
    let rel = ts.mean_rel_distance.as_ref().unwrap();
    assert_eq!(recovery_steps_long(&ts.step, rel, &changes, threshold).unwrap(), got);
    let mut c = RunConfig::new(Algorithm::Deterministic, 500);
    c.optimum = None;
    let none = simulate(&s, &c).unwrap();
    assert_eq!(recovery_steps(&none.records, &[0], 1.0), vec![None]);
    let e = recovery_steps_long(&ts.step, &rel[1..], &changes, threshold).unwrap_err();
    assert!(e.to_string().contains("mean_rel_distance has"), "{e}");
}
