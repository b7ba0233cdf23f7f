//! The event-rate law (`predict_events`, `docs/events.md`) against the engine's counts, its
//! caveats and its errors. The random-scenario check (several cost families, n from 10 to
//! 10^4, a hold-out seed set) runs from Python on the release-built module
//! (`crates/aimd-py/tests/test_events.py`): in this debug-built suite it would take minutes.

use aimd_core::{
    Agents, Algorithm, Channel, ControlPolicy, EventLaw, Loss, OptimumMethod, Resource, RunConfig, RunResult, Scenario,
    SeparablePolynomial, Term, caveat_counts, optimum, predict_events, predict_events_counted, simulate,
};
use std::sync::Arc;

fn config(algorithm: Algorithm, steps: u64, record_every: u64) -> RunConfig {
    let mut c = RunConfig::new(algorithm, steps);
    c.optimum = None;
    c.record_every = record_every;
    c
}

/// Events per step on `[burn, K)` from the record at `burn`.
fn counted_rate(r: &RunResult, burn: u64) -> Vec<f64> {
    let at = r
        .records
        .iter()
        .find(|rec| rec.step == burn)
        .expect("burn-in step recorded");
    r.events
        .iter()
        .zip(&at.events)
        .map(|(&e, &b)| (e - b) as f64 / (r.steps - burn) as f64)
        .collect()
}

/// The paper's scenario, all three algorithms: predicted and counted rates after a burn-in
/// of 2,000 of 10,000 steps agree within 5% (measured on tourist draws 1 and 3: balance law
/// 1-2% high, sawtooth within 0.1%); asserted here on draw 4, which played no part.
#[test]
fn predicted_rates_match_the_counts_on_the_paper_scenario() {
    let s = Arc::new(Scenario::paper(4).unwrap());
    let o = optimum::solve(&s, OptimumMethod::Auto).unwrap();
    for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic, Algorithm::Classic] {
        let c = config(algorithm, 10_000, 2_000);
        let p = predict_events(&s, &c, Some(&o)).unwrap();
        assert!(p.caveats.is_empty(), "{algorithm}: {:?}", p.caveats);
        let counted = counted_rate(&simulate(&s, &c).unwrap(), 2_000);
        for (j, (&want, &got)) in p.rate.iter().zip(&counted).enumerate() {
            assert!(
                (want / got - 1.0).abs() < 0.05,
                "{algorithm}, resource {j}: predicted {want}, counted {got}"
            );
        }
    }
}

/// Classic AIMD's total demand is a scalar recursion whatever the costs: the prediction
/// replays it with the run's control unit and delay, and counts (nearly) the engine's
/// events, including with an integral controller and delays 0 and 3. (Only rounding can
/// differ: the engine adds up the agents' demands, the recursion multiplies once.)
#[test]
fn classic_sawtooth_counts_the_engines_events() {
    let s = Arc::new(Scenario::paper(2).unwrap());
    for (delay, control) in [
        (1, ControlPolicy::Fixed),
        (0, ControlPolicy::Fixed),
        (3, ControlPolicy::Fixed),
        (1, ControlPolicy::integral(0.01)),
    ] {
        let mut c = config(Algorithm::Classic, 4_000, 4_000);
        c.delay = delay;
        c.control = control.clone();
        let p = predict_events(&s, &c, None).unwrap();
        assert_eq!(p.law, EventLaw::Sawtooth);
        let r = simulate(&s, &c).unwrap();
        for (&want, &got) in p.events.iter().zip(&r.events) {
            assert!(
                (want - got as f64).abs() <= 0.002 * got as f64 + 2.0,
                "delay {delay}, {control:?}: predicted {:?}, counted {:?}",
                p.events,
                r.events
            );
        }
        // The naive balance at capacity, r = alpha n / (alpha n + (1 - beta) C), undercounts
        // with the paper's delay (the decrease acts on the peaks): the sawtooth does not.
        if delay == 1 && control == ControlPolicy::Fixed {
            let naive = 0.025 * 60.0 / (0.025 * 60.0 + 0.3 * 32.0);
            assert!(p.rate[0] > 1.05 * naive, "RAM: {} against naive {naive}", p.rate[0]);
        }
    }
}

#[test]
fn balance_law_is_the_formula_and_counts_from_the_first_event() {
    let s = Scenario::paper(1).unwrap();
    let o = optimum::solve(&s, OptimumMethod::Auto).unwrap();
    let p = predict_events(&s, &config(Algorithm::Stochastic, 10_000, 10_000), Some(&o)).unwrap();
    assert_eq!(p.law, EventLaw::Balance);
    for (j, r) in s.resources().iter().enumerate() {
        let want = r.alpha / (r.alpha + (1.0 - r.beta) * r.gamma_norm * o.prices[j]);
        assert!((p.rate[j] - want).abs() < 1e-15);
        // 60 agents adding alpha each step first exceed C at k = floor(C / (60 alpha)) + 1.
        let k0 = (r.capacity / (60.0 * r.alpha)).floor() as u64 + 1;
        assert_eq!(p.first_event[j], k0);
        assert!((p.events[j] - want * (10_000 - k0) as f64).abs() < 1e-9);
    }
    assert!((p.bits_per_step - p.rate.iter().sum::<f64>()).abs() < 1e-15);
    // The paper's prices: 0.563, 0.728, 0.622.
    let rounded: Vec<f64> = p.rate.iter().map(|r| (r * 1000.0).round() / 1000.0).collect();
    assert_eq!(rounded, [0.563, 0.728, 0.622]);
}

#[test]
fn caveats_name_what_puts_a_run_outside_the_law() {
    let s = Scenario::paper(1).unwrap();
    let o = optimum::solve(&s, OptimumMethod::Auto).unwrap();
    let d = config(Algorithm::Deterministic, 1_000, 1_000);
    let has = |p: &aimd_core::EventPrediction, what: &str| p.caveats.iter().any(|c| c.contains(what));

    let mut lossy = d.clone();
    lossy.channel = Channel {
        loss: Loss::Independent { p: 0.1 },
        ..Channel::default()
    };
    assert!(has(
        &predict_events(&s, &lossy, Some(&o)).unwrap(),
        "lossy or late channel"
    ));

    let low: Vec<Resource> = Resource::paper()
        .into_iter()
        .map(|r| r.with_threshold(0.95).unwrap())
        .collect();
    let s_low = Scenario::new(low, s.agents().clone()).unwrap();
    let p = predict_events(&s_low, &d, Some(&o)).unwrap();
    assert!(has(&p, "RAM: threshold 0.95 < 1"), "{:?}", p.caveats);
    // The integral controller holds capacity whatever the starting threshold: no caveat.
    let mut held = d.clone();
    held.control = ControlPolicy::integral(0.01);
    assert!(predict_events(&s_low, &held, Some(&o)).unwrap().caveats.is_empty());
    // Classic AIMD's recursion handles thresholds exactly.
    assert!(
        predict_events(&s_low, &config(Algorithm::Classic, 1_000, 1_000), None)
            .unwrap()
            .caveats
            .is_empty()
    );

    let per_agent = Scenario::new(
        Resource::paper(),
        Agents::tourist(60, 1).unwrap().with_alpha(vec![0.02; 180]).unwrap(),
    )
    .unwrap();
    assert!(has(
        &predict_events(&per_agent, &d, Some(&o)).unwrap(),
        "per-agent alpha or beta"
    ));

    // A linear term 10 x on agent 0's resource: f'(0) = 10 above the price, so x*_0 = 0.
    let r = Resource::new("r", 5.0, 0.01, 0.5, 0.01).unwrap();
    let mut terms: Vec<Term> = (0..10)
        .map(|i| Term {
            agent: i,
            resource: 0,
            coef: 1.0 + i as f64,
            power: 2.0,
        })
        .collect();
    terms.push(Term {
        agent: 0,
        resource: 0,
        coef: 10.0,
        power: 1.0,
    });
    let zero = Scenario::new(
        vec![r],
        Agents::separable(SeparablePolynomial::from_terms(10, 1, &terms).unwrap()),
    )
    .unwrap();
    let oz = optimum::solve(&zero, OptimumMethod::Auto).unwrap();
    assert_eq!(oz.x[0], 0.0);
    let p = predict_events(&zero, &d, Some(&oz)).unwrap();
    assert!(has(&p, "r: 1 of 10 agents have x* = 0"), "{:?}", p.caveats);
    // A sharded run adds up the counts of its parts of x* (here agents 0..4 and 4..10):
    // the same prediction, caveats included.
    let parts = [&oz.x[..4], &oz.x[4..]].map(|x| caveat_counts(&zero, &oz.prices, x));
    assert_eq!(parts[0], vec![[1, 0]]);
    let total = vec![[parts[0][0][0] + parts[1][0][0], parts[0][0][1] + parts[1][0][1]]];
    assert_eq!(total, caveat_counts(&zero, &oz.prices, &oz.x));
    assert_eq!(
        predict_events_counted(&zero, &d, Some((&oz.prices, &total))).unwrap(),
        p
    );
}

/// The counts of a clamped decrease (`Gamma mu > x* > 0`) split over parts of `x*` of
/// several resources, column-major: the paper's optimum with `gamma_norm` raised so that some
/// agents are clamped, counted whole and as two parts of 25 and 35 agents.
#[test]
fn caveat_counts_of_parts_add_up_to_the_whole() {
    let s = Scenario::paper(1).unwrap();
    let o = optimum::solve(&s, OptimumMethod::Auto).unwrap();
    let raised: Vec<Resource> = Resource::paper()
        .into_iter()
        .enumerate()
        .map(|(j, r)| {
            // Gamma mu at the median x* of the resource: about half the agents clamped.
            let mu = o.prices[j];
            let mut col = o.x[j * 60..(j + 1) * 60].to_vec();
            col.sort_by(f64::total_cmp);
            Resource::new(&r.name, r.capacity, r.alpha, r.beta, col[30] / mu).unwrap()
        })
        .collect();
    let s2 = Scenario::new(raised, s.agents().clone()).unwrap();
    let whole = caveat_counts(&s2, &o.prices, &o.x);
    assert!(whole.iter().all(|c| c[1] > 0 && c[1] < 60), "{whole:?}");
    let part = |range: std::ops::Range<usize>| -> Vec<f64> {
        (0..3)
            .flat_map(|j| o.x[j * 60 + range.start..j * 60 + range.end].to_vec())
            .collect()
    };
    let (a, b) = (
        caveat_counts(&s2, &o.prices, &part(0..25)),
        caveat_counts(&s2, &o.prices, &part(25..60)),
    );
    let sum: Vec<[u64; 2]> = a.iter().zip(&b).map(|(x, y)| [x[0] + y[0], x[1] + y[1]]).collect();
    assert_eq!(sum, whole);
    let d = config(Algorithm::Deterministic, 1_000, 1_000);
    let p = predict_events(&s2, &d, Some(&o)).unwrap();
    assert!(
        p.caveats.iter().any(|c| c.contains("their decrease is clamped")),
        "{:?}",
        p.caveats
    );
    assert_eq!(predict_events_counted(&s2, &d, Some((&o.prices, &sum))).unwrap(), p);
    let e = predict_events_counted(&s2, &d, Some((&o.prices, &sum[..2])))
        .unwrap_err()
        .to_string();
    assert!(e.contains("counts of 2 resources"), "{e}");
}

#[test]
fn predictions_need_prices_of_the_right_shape() {
    let s = Scenario::paper(1).unwrap();
    let d = config(Algorithm::Deterministic, 1_000, 1_000);
    let e = predict_events(&s, &d, None).unwrap_err().to_string();
    assert!(e.contains("needs the reference prices"), "{e}");
    let other = optimum::solve(&Scenario::paper_scaled(120, 1).unwrap(), OptimumMethod::Auto).unwrap();
    let e = predict_events(&s, &d, Some(&other)).unwrap_err().to_string();
    assert!(e.contains("but the scenario has m = 3, n = 60"), "{e}");
    let mut bad = d.clone();
    bad.steps = 0;
    let e = predict_events(&s, &bad, None).unwrap_err().to_string();
    assert!(e.starts_with("steps = 0 is out of range"), "{e}");
}
