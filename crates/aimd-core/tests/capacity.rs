//! Capacities that move (docs/model.md section 2.3): the control unit follows `C_j(k)`, the
//! records measure against `x*(k)`, a constant schedule changes nothing, and a 30% drop
//! re-converges within the documented band on draws the settings were not chosen on.

use aimd_core::{
    Algorithm, Averaging, CapacitySchedule, ControlPolicy, Knot, RawCapacity, RunConfig, RunResult, Scenario, optimum,
    simulate,
};
use std::path::Path;
use std::sync::Arc;

mod common;

fn schedule(s: &Scenario, toml_text: &str, steps: u64) -> Arc<CapacitySchedule> {
    let raw: RawCapacity = toml::from_str(toml_text).unwrap();
    Arc::new(raw.schedule(s.resources(), steps, Path::new(".")).unwrap())
}

fn config(algorithm: Algorithm, steps: u64) -> RunConfig {
    let mut c = RunConfig::new(algorithm, steps);
    c.record_every = 50;
    c
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// The state, events and records of two runs, bit for bit (records without `capacity`).
fn same_run(a: &RunResult, b: &RunResult) {
    assert_eq!(bits(&a.demand), bits(&b.demand));
    assert_eq!(bits(&a.average), bits(&b.average));
    assert_eq!(a.events, b.events);
    assert_eq!(a.records.len(), b.records.len());
    for (x, y) in a.records.iter().zip(&b.records) {
        let (mut x, mut y) = (x.clone(), y.clone());
        x.capacity.clear();
        y.capacity.clear();
        assert_eq!(
            serde_json::to_string(&x).unwrap(),
            serde_json::to_string(&y).unwrap(),
            "step {}",
            x.step
        );
    }
}

#[test]
fn a_schedule_holding_the_scenarios_capacities_changes_nothing() {
    let s = Arc::new(Scenario::paper(1).unwrap());
    let caps = s.capacities();
    for (algorithm, control) in [
        (Algorithm::Deterministic, ControlPolicy::Fixed),
        (Algorithm::Stochastic, ControlPolicy::integral(0.01)),
    ] {
        let mut plain = config(algorithm, 3_000);
        plain.control = control.clone();
        plain.seed = 5;
        // Knots that repeat C_j: a schedule the engine reads every step, to the same bits.
        let knots = caps
            .iter()
            .map(|&c| {
                vec![
                    Knot {
                        step: 0,
                        value: c,
                        ramp: false,
                    },
                    Knot {
                        step: 1_000,
                        value: c,
                        ramp: false,
                    },
                    Knot {
                        step: 2_000,
                        value: c,
                        ramp: true,
                    },
                ]
            })
            .collect();
        let mut held = plain.clone();
        held.capacity = Arc::new(CapacitySchedule::from_knots(knots, None).unwrap());
        let (a, b) = (simulate(&s, &plain).unwrap(), simulate(&s, &held).unwrap());
        same_run(&a, &b);
        assert!(a.tracking.is_none() && a.records.iter().all(|r| r.capacity.is_empty()));
        assert_eq!(b.records[0].capacity, caps);
        // As written in a file or a dict, such a schedule is the constant one itself.
        let raw = schedule(
            &s,
            "change = [{ step = 100, scale = 1 }]\nramp = [{ from = 200, to = 300, scale = 1 }]",
            3_000,
        );
        assert!(raw.is_constant());
    }
}

#[test]
fn the_control_unit_compares_the_demands_of_step_k_with_the_capacity_of_step_k() {
    let s = Arc::new(Scenario::paper(1).unwrap());
    let mut c = config(Algorithm::Classic, 600);
    c.optimum = None;
    c.delay = 1;
    let plain = simulate(&s, &c).unwrap();
    // A drop at step 400: the same run up to it, fewer capacity and more events after.
    c.capacity = schedule(&s, "change = [{ step = 400, scale = 0.5 }]", 600);
    let dropped = simulate(&s, &c).unwrap();
    let at = |r: &RunResult, k: u64| r.records.iter().find(|x| x.step == k).unwrap().clone();
    assert_eq!(
        at(&plain, 400).events,
        at(&dropped, 400).events,
        "events of x(0..399) only"
    );
    assert_eq!(
        bits(&at(&plain, 400).total_demand),
        bits(&at(&dropped, 400).total_demand)
    );
    assert_eq!(at(&dropped, 400).capacity, vec![16.0, 10.0, 12.5]);
    // The bit of x(400) is compared with C(400) = C/2: an event on every resource at once,
    // acting on x(401) -> x(402) with delay 1.
    let e400: u64 = at(&dropped, 400).events.iter().sum();
    let e450: u64 = at(&dropped, 450).events.iter().sum();
    let p450: u64 = at(&plain, 450).events.iter().sum();
    assert!(e450 - e400 > 3 * (p450 - e400) / 2, "{e400} {e450} {p450}");
    // Classic AIMD's totals settle about the new capacity.
    let last = dropped.last_record().unwrap();
    for (j, (&t, &cap)) in last.total_demand.iter().zip(&last.capacity).enumerate() {
        assert!((t / cap - 1.0).abs() < 0.3, "resource {j}: {t} against {cap}");
    }
}

#[test]
fn distances_are_to_the_optimum_for_the_capacities_in_force() {
    let s = Arc::new(Scenario::paper(2).unwrap());
    let mut c = config(Algorithm::Deterministic, 2_000);
    c.capacity = schedule(&s, "change = [{ step = 1000, value = [20, 15, 30] }]", 2_000);
    let r = simulate(&s, &c).unwrap();
    // The result's optimum is x*(K), the one of the capacities at the end.
    let want = optimum::solve(
        &s.with_capacities(&[20.0, 15.0, 30.0]).unwrap(),
        aimd_core::OptimumMethod::Auto,
    )
    .unwrap();
    let got = r.optimum.as_ref().unwrap();
    assert_eq!(bits(&got.x), bits(&want.x));
    // Before the change the records measure against x* of C, after it against x*(k).
    let before = simulate(&s, &{
        let mut p = c.clone();
        p.capacity = Arc::default();
        p
    })
    .unwrap();
    let at = |r: &RunResult, k: u64| {
        r.records
            .iter()
            .find(|x| x.step == k)
            .unwrap()
            .distance
            .clone()
            .unwrap()
    };
    assert_eq!(at(&r, 950), at(&before, 950));
    assert_ne!(at(&r, 1_000), at(&before, 1_000));
    // The same on one thread and on two, and through the blocked steps of delay 3 (a traced
    // agent makes the engine step one at a time).
    c.delay = 3;
    c.threads = Some(1);
    let one = simulate(&s, &c).unwrap();
    c.threads = Some(2);
    c.trace = vec![7];
    let traced = simulate(&s, &c).unwrap();
    same_run(&one, &traced);
    assert_eq!(one.tracking, traced.tracking);
}

/// The settings below were chosen on tourist draws 1, 2 and 3 (D-AIMD, exponential
/// averages of weight 0.005, band 0.1: settled 500, 500 and 450 steps after the drop);
/// this test holds them to twice that on the hold-out draws `hold_out_seeds(1720, 4)`,
/// never seen while choosing.
#[test]
fn a_thirty_percent_drop_re_converges_within_the_band_on_held_out_draws() {
    for draw in common::hold_out_seeds(1720, 4) {
        let s = Arc::new(Scenario::paper(draw).unwrap());
        let mut c = config(Algorithm::Deterministic, 30_000);
        c.capacity = schedule(&s, "change = [{ step = 15000, scale = 0.7 }]\nband = 0.1", 30_000);
        c.averaging = Averaging::Exponential { weight: 0.005 };
        let r = simulate(&s, &c).unwrap();
        let t = r.tracking.as_ref().unwrap();
        assert_eq!(t.changes.len(), 1);
        let settled = t.changes[0].settle_steps;
        assert!(
            settled.is_some_and(|k| k <= 1_000),
            "draw {draw}: settled after {settled:?} steps"
        );
        // The averages' total came down to the new capacity too.
        assert!(
            t.changes[0]
                .overshoot_steps
                .iter()
                .all(|s| s.is_some_and(|k| k <= 1_000)),
            "{t:?}"
        );
        // The paper's full-history averages do not follow: half their history is of the old
        // capacity, so they end some 20% from x*(K) (the negative control of this test).
        c.averaging = Averaging::Full;
        let full = simulate(&s, &c).unwrap();
        assert_eq!(full.tracking.unwrap().changes[0].settle_steps, None, "draw {draw}");
    }
}

/// Shards (each its own engine, as MPI ranks run them) give the records of the whole run,
/// x*(k) solved distributed at every change of the capacities, bit for bit; and the same
/// tracking.
#[test]
fn shards_follow_moving_capacities_as_one_process_does() {
    let s = Arc::new(Scenario::paper_scaled(9_000, 4).unwrap());
    let n = s.n_agents();
    for (algorithm, control) in [
        (Algorithm::Deterministic, ControlPolicy::Fixed),
        (Algorithm::Stochastic, ControlPolicy::integral(0.05)),
    ] {
        let mut c = config(algorithm, 60);
        c.record_every = 5;
        c.seed = 3;
        c.control = control;
        c.capacity = schedule(
            &s,
            "change = [{ step = 20, scale = 0.6 }]\nramp = [{ from = 30, to = 45, scale = [1, 1.2, 0.9] }]\n\
             periodic = { period = 11, amplitude = [0.1, 0, 0.2] }",
            60,
        );
        let whole = simulate(&s, &c).unwrap();
        let parts: Vec<RunResult> = common::in_shards(n, 3, |_, shard| {
            aimd_core::Simulation::new_shard(s.clone(), c.clone(), shard)
                .unwrap()
                .run(&mut ())
                .unwrap()
        });
        for p in &parts {
            assert_eq!(
                format!("{:?}", p.records),
                format!("{:?}", whole.records),
                "{algorithm}"
            );
            assert_eq!(p.tracking, whole.tracking);
            assert_eq!(p.events, whole.events);
        }
        assert!(
            whole
                .records
                .iter()
                .all(|r| r.distance.is_some() && r.capacity.len() == 3)
        );
    }
}
