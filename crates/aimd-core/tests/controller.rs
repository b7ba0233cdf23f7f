//! The control unit that holds capacity: the integral controller of
//! `ControlPolicy::Integral` against fixed thresholds on the paper's scenario, its
//! reproducibility, its bounds, its validation, and the fixed policy left bit-identical.

use aimd_core::{
    AimdError, Algorithm, ControlPolicy, ControlUnit, Engine, Resource, RunConfig, RunResult, Scenario, simulate,
};
use std::sync::Arc;

mod common;

const GAIN: f64 = 0.01;

fn config(algorithm: Algorithm, steps: u64, seed: u64, control: ControlPolicy) -> RunConfig {
    let mut c = RunConfig::new(algorithm, steps);
    c.seed = seed;
    c.control = control;
    c
}

/// The paper's scenario with every threshold set to `gamma`.
fn paper_with_threshold(seed: u64, gamma: f64) -> Arc<Scenario> {
    let base = Scenario::paper(seed).unwrap();
    let resources: Vec<Resource> = Resource::paper()
        .into_iter()
        .map(|r| r.with_threshold(gamma).unwrap())
        .collect();
    Arc::new(Scenario::new(resources, base.agents().clone()).unwrap())
}

/// Largest `|sum_i xbar_ij / C_j - 1|` over the resources at the last record.
fn worst_excess(s: &Scenario, r: &RunResult) -> f64 {
    let rec = r.last_record().unwrap();
    rec.sum_average
        .iter()
        .zip(s.resources())
        .map(|(a, res)| (a / res.capacity - 1.0).abs())
        .fold(0.0, f64::max)
}

fn worst_distance(r: &RunResult) -> f64 {
    let d = r.last_record().unwrap().distance.as_ref().unwrap();
    d.mean_rel.iter().copied().fold(0.0, f64::max)
}

fn cost_gap(r: &RunResult) -> f64 {
    (r.last_record().unwrap().distance.as_ref().unwrap().cost_ratio - 1.0).abs()
}

/// The claim of `docs/beyond/controller.md`, on shorter runs and several agent draws:
/// with `gamma = 1` the sums of averages overshoot capacity by 0.5-3.5%, with the integral
/// controller they end within 0.3% of it, and the cost ratio (and, for D-AIMD, the
/// distance to the optimum) improves with them. Draws 1-8 (the bounds were set on them) and
/// two hold-out draws per algorithm from the page's hold-out set `hold_out_seeds(1701, 24)`.
#[test]
fn integral_controller_holds_capacity_on_the_paper_scenario() {
    let hold = common::hold_out_seeds(1701, 4);
    for (algorithm, seeds) in [
        (Algorithm::Deterministic, [1u64, 2, 3, 4, hold[0], hold[1]]),
        (Algorithm::Stochastic, [5, 6, 7, 8, hold[2], hold[3]]),
    ] {
        for seed in seeds {
            let s = Arc::new(Scenario::paper(seed).unwrap());
            let control = ControlPolicy::integral(GAIN);
            let fixed = simulate(&s, &config(algorithm, 10_000, seed, ControlPolicy::Fixed)).unwrap();
            let held = simulate(&s, &config(algorithm, 10_000, seed, control)).unwrap();
            let (ef, eh) = (worst_excess(&s, &fixed), worst_excess(&s, &held));
            let what = format!("{algorithm}, seed {seed}");
            assert!(ef > 0.005, "{what}: gamma = 1 should overshoot, worst |excess| = {ef}");
            assert!(
                eh < 0.003,
                "{what}: controller leaves worst |excess| = {eh} (fixed: {ef})"
            );
            if algorithm == Algorithm::Deterministic {
                // S-AIMD's distance after 10,000 steps is dominated by its random draws, not
                // by the overshoot (it improves only on longer runs, see the docs).
                let (df, dh) = (worst_distance(&fixed), worst_distance(&held));
                assert!(dh < 0.8 * df, "{what}: distance {dh} against {df} with gamma = 1");
            }
            let (cf, ch) = (cost_gap(&fixed), cost_gap(&held));
            assert!(
                ch < 0.25 * cf,
                "{what}: |cost ratio - 1| = {ch} against {cf} with gamma = 1"
            );
            // The bits are still one per resource per step, and still sent.
            assert!(
                held.events.iter().all(|&e| e > 0 && e <= 10_000),
                "{what}: {:?}",
                held.events
            );
        }
    }
}

/// What the default bounds `[0.5, 2]` are for, on the draw where an upper bound of 1 does
/// worst (tourist draw 78, D-AIMD, 20,000 steps): with an upper bound of 1 the RAM average stays
/// 1% below capacity (the clamp throws away the credit the integral needs); with the default
/// every sum ends within 0.1% of capacity. The check on 24 hold-out draws at 20,000 and 30,000
/// steps, for D-AIMD and S-AIMD, runs from Python on the release-built module
/// (`crates/aimd-py/tests/test_control.py::test_default_controller_holds_capacity_on_hold_out_draws`):
/// in this debug-built suite it would take minutes.
#[test]
fn default_bounds_repay_the_deficit_a_bound_of_one_keeps() {
    let s = Arc::new(Scenario::paper(78).unwrap());
    let run = |control| {
        let mut c = config(Algorithm::Deterministic, 20_000, 0, control);
        c.optimum = None;
        c.record_every = 20_000;
        simulate(&s, &c).unwrap()
    };
    let excess = |r: &RunResult| -> Vec<f64> {
        let rec = r.last_record().unwrap();
        rec.sum_average
            .iter()
            .zip(s.resources())
            .map(|(a, res)| a / res.capacity - 1.0)
            .collect()
    };
    let capped = ControlPolicy::Integral {
        gain: GAIN,
        min_threshold: 0.5,
        max_threshold: 1.0,
    };
    let (old, new) = (excess(&run(capped)), excess(&run(ControlPolicy::integral(GAIN))));
    assert!(old[0] < -0.005, "bound 1: RAM {old:?}");
    assert!(new.iter().all(|e| e.abs() < 1e-3), "default bounds: {new:?}");
}

/// No single fixed threshold does what the controller does on every resource: the best
/// common `gamma` of a small sweep still leaves a larger worst excess.
#[test]
fn controller_beats_the_best_common_fixed_threshold() {
    // Draws 1-3 and one hold-out draw of docs/beyond/controller.md.
    for seed in [1u64, 2, 3, common::hold_out_seeds(1701, 5)[4]] {
        let c = config(Algorithm::Deterministic, 10_000, seed, ControlPolicy::Fixed);
        let best_fixed = [0.96, 0.97, 0.98, 0.99, 1.0]
            .iter()
            .map(|&g| {
                let s = paper_with_threshold(seed, g);
                worst_excess(&s, &simulate(&s, &c).unwrap())
            })
            .fold(f64::INFINITY, f64::min);
        let s = Arc::new(Scenario::paper(seed).unwrap());
        let held = simulate(
            &s,
            &config(Algorithm::Deterministic, 10_000, seed, ControlPolicy::integral(GAIN)),
        )
        .unwrap();
        let eh = worst_excess(&s, &held);
        assert!(
            eh < 0.5 * best_fixed,
            "seed {seed}: controller {eh}, best fixed {best_fixed}"
        );
    }
}

/// The controller's only input is the total demand: replaying its rule on the totals the
/// engine exposes reproduces its thresholds exactly, and they stay within the bounds.
#[test]
fn thresholds_follow_the_rule_from_total_demand_only() {
    let (lo, hi, gain) = (0.97, 1.0, 0.05);
    let s = Arc::new(Scenario::paper(3).unwrap());
    let policy = ControlPolicy::Integral {
        gain,
        min_threshold: lo,
        max_threshold: hi,
    };
    let mut c = config(Algorithm::Deterministic, 3_000, 0, policy);
    c.optimum = None;
    let mut engine = Engine::new(s.clone(), &c).unwrap();
    let caps: Vec<f64> = s.resources().iter().map(|r| r.capacity).collect();
    let mut gamma = [1.0; 3];
    let (mut at_lo, mut at_hi) = (0, 0);
    for _ in 0..3_000 {
        let totals = engine.total_demand().to_vec();
        engine.step().unwrap();
        for j in 0..3 {
            gamma[j] = (gamma[j] - gain * ((totals[j] - caps[j]) / caps[j])).clamp(lo, hi);
            assert_eq!(engine.thresholds()[j], gamma[j]);
            at_lo += usize::from(gamma[j] == lo);
            at_hi += usize::from(gamma[j] == hi);
        }
    }
    // With this large gain both bounds are reached: the clamp is exercised.
    assert!(at_lo > 0 && at_hi > 0, "lower bound hit {at_lo} times, upper {at_hi}");
}

#[test]
fn starting_threshold_is_clamped_into_the_bounds() {
    let r = Resource::new("r", 10.0, 1.0, 0.5, 1.0).unwrap();
    let policy = ControlPolicy::Integral {
        gain: 0.5,
        min_threshold: 0.6,
        max_threshold: 0.8,
    };
    let mut cu = ControlUnit::with_policy(std::slice::from_ref(&r), &policy);
    assert_eq!(cu.thresholds(), &[0.8]);
    assert_eq!(cu.levels(), &[8.0]);
    assert_eq!(cu.observe(&[8.5]), &[true]); // 8.5 > 0.8 * 10 (gamma = 1 would say false)
    assert_eq!(cu.thresholds(), &[0.8]); // 0.8 + 0.5 * 0.15, clamped
    assert_eq!(cu.observe(&[20.0]), &[true]);
    assert_eq!(cu.thresholds(), &[0.6]); // 0.8 - 0.5, clamped
    assert_eq!(cu.bits_sent(), &[2]);
    let fixed = ControlUnit::with_policy(&[r], &ControlPolicy::Fixed);
    assert_eq!(fixed.thresholds(), &[1.0]);
}

fn assert_same(a: &RunResult, b: &RunResult, what: &str) {
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a.demand), bits(&b.demand), "{what}: demand");
    assert_eq!(bits(&a.average), bits(&b.average), "{what}: average");
    assert_eq!(a.events, b.events, "{what}: events");
    assert_eq!(a.records, b.records, "{what}: records");
}

#[test]
fn integral_runs_are_bit_reproducible_on_one_and_two_threads() {
    // 2,500 agents: enough for the engine to split a column over the worker threads.
    let s = Arc::new(Scenario::paper_scaled(2_500, 4).unwrap());
    for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic] {
        let run = |threads| {
            let mut c = config(algorithm, 1_500, 9, ControlPolicy::integral(0.02));
            c.threads = Some(threads);
            c.optimum = None;
            c.record_every = 100;
            simulate(&s, &c).unwrap()
        };
        let (one, two, again) = (run(1), run(2), run(1));
        assert_same(&one, &two, &format!("{algorithm}: 1 against 2 threads"));
        assert_same(&one, &again, &format!("{algorithm}: repeated"));
    }
}

fn fingerprint(r: &RunResult) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for v in r.demand.iter().chain(&r.average) {
        h = (h ^ v.to_bits()).wrapping_mul(0x0000_0100_0000_01b3);
    }
    for &e in &r.events {
        h = (h ^ e).wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The fixed policy is the paper's control unit, bit for bit: these fingerprints of the
/// final demands, averages and event counts were taken before the controller existed
/// (commit 4191400), and taken again when the full average began to multiply by `1/(k+2)`
/// instead of dividing by `k+2`, when `lambda` of a polynomial cost began to be evaluated as
/// the polynomial `f'(x)/x` (D-AIMD and S-AIMD) and when S-AIMD's draws moved to SplitMix64
/// (S-AIMD): the engine's rounding and draws changed, not the control unit.
#[test]
fn fixed_policy_is_bit_identical_to_before() {
    let want = [
        (Algorithm::Deterministic, 1u64, FP_D),
        (Algorithm::Stochastic, 2, FP_S),
        (Algorithm::Classic, 3, FP_C),
    ];
    for (algorithm, seed, fp) in want {
        let s = Arc::new(Scenario::paper(seed).unwrap());
        let mut c = config(algorithm, 5_000, 7, ControlPolicy::Fixed);
        c.optimum = None;
        let r = simulate(&s, &c).unwrap();
        assert_eq!(fingerprint(&r), fp, "{algorithm}, paper seed {seed}: {:?}", r.events);
        let mut e = Engine::new(s, &c).unwrap();
        e.step().unwrap();
        assert_eq!(e.thresholds(), &[1.0, 1.0, 1.0]);
    }
}

const FP_D: u64 = 0xa36d_a34d_4503_55ec;
const FP_S: u64 = 0x495b_2551_286d_8cd7;
const FP_C: u64 = 0x44b6_da9a_3b65_058d;

#[test]
fn bad_controller_parameters_name_field_value_and_range() {
    let s = Arc::new(Scenario::paper(1).unwrap());
    let integral = |gain, min_threshold, max_threshold| ControlPolicy::Integral {
        gain,
        min_threshold,
        max_threshold,
    };
    let cases = [
        (
            integral(0.0, 0.5, 1.0),
            "control.gain = 0 is out of range: expected a finite number in (0, 1]",
        ),
        (integral(f64::NAN, 0.5, 1.0), "control.gain = NaN is out of range"),
        (integral(f64::INFINITY, 0.5, 1.0), "control.gain = inf is out of range"),
        (integral(1.5, 0.5, 1.0), "control.gain = 1.5 is out of range"),
        (
            integral(0.01, 0.0, 1.0),
            "control.min_threshold = 0 is out of range: expected a number in (0, 1]",
        ),
        (integral(0.01, 1.2, 1.5), "control.min_threshold = 1.2 is out of range"),
        (
            integral(0.01, f64::NAN, 1.0),
            "control.min_threshold = NaN is out of range",
        ),
        (
            integral(0.01, 0.9, 0.8),
            "control.max_threshold = 0.8 is out of range: expected a number in [min_threshold, 2] = [0.9, 2]",
        ),
        (integral(0.01, 0.9, 2.5), "control.max_threshold = 2.5 is out of range"),
        (
            integral(0.01, 0.9, f64::NAN),
            "control.max_threshold = NaN is out of range",
        ),
    ];
    for (policy, want) in cases {
        let e = Engine::new(s.clone(), &config(Algorithm::Deterministic, 10, 0, policy.clone())).unwrap_err();
        assert!(matches!(e, AimdError::InvalidParameter { .. }), "{policy:?}: {e:?}");
        assert!(e.to_string().starts_with(want), "{policy:?}: {e}");
    }
    for ok in [integral(1.0, 1.0, 1.0), integral(1e-9, 0.01, 2.0)] {
        assert!(ok.validate().is_ok(), "{ok:?}");
    }
}

/// Classic AIMD undershoots capacity (by 7-20% with `gamma = 1`): the default upper bound 2
/// leaves the controller room to hold it.
#[test]
fn the_default_bounds_hold_capacity_for_classic_aimd() {
    let s = Arc::new(Scenario::paper(1).unwrap());
    let policy = ControlPolicy::integral(GAIN);
    let mut c = config(Algorithm::Classic, 10_000, 0, ControlPolicy::Fixed);
    c.optimum = None;
    let fixed = simulate(&s, &c).unwrap();
    c.control = policy;
    let held = simulate(&s, &c).unwrap();
    let (ef, eh) = (worst_excess(&s, &fixed), worst_excess(&s, &held));
    assert!(
        ef > 0.05 && eh < 0.01,
        "classic: worst |excess| {ef} fixed, {eh} with the controller"
    );
}

#[test]
fn records_carry_the_thresholds_the_control_unit_used() {
    let s = Arc::new(Scenario::paper(2).unwrap());
    let mut c = config(Algorithm::Deterministic, 3_000, 0, ControlPolicy::integral(GAIN));
    c.record_every = 1_000;
    c.optimum = None;
    let r = simulate(&s, &c).unwrap();
    let mut e = Engine::new(s.clone(), &c).unwrap();
    for rec in &r.records {
        while e.current_step() < rec.step {
            e.step().unwrap();
        }
        assert_eq!(rec.threshold, e.thresholds(), "step {}", rec.step);
    }
    assert!(
        r.last_record().unwrap().threshold.iter().all(|&g| g < 1.0),
        "the controller lowered every gamma"
    );
    // With the fixed policy the column is the resources' threshold.
    c.control = ControlPolicy::Fixed;
    let fixed = simulate(&paper_with_threshold(2, 0.97), &c).unwrap();
    assert!(fixed.records.iter().all(|rec| rec.threshold == vec![0.97; 3]));
}
