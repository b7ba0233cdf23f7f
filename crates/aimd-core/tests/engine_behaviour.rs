//! What the engine must show beyond the step formulas: the closed-form classic-AIMD shares,
//! running averages, reproducibility across thread counts, the paper's claims for D-AIMD
//! against S-AIMD, and errors for bad input and numerical blow-ups.

use aimd_core::{
    Agents, AimdError, Algorithm, CoupledQuadratic, Resource, RunConfig, RunResult, Scenario, SeparablePolynomial,
    Term, simulate,
};
use std::sync::Arc;

mod common;

fn run(scenario: &Arc<Scenario>, algorithm: Algorithm, steps: u64, seed: u64, threads: Option<usize>) -> RunResult {
    let mut c = RunConfig::new(algorithm, steps);
    c.seed = seed;
    c.threads = threads;
    c.optimum = None;
    simulate(scenario, &c).unwrap()
}

fn quadratic_agents(n: usize, m: usize) -> SeparablePolynomial {
    let terms: Vec<Term> = (0..n)
        .flat_map(|i| {
            (0..m).map(move |j| Term {
                agent: i,
                resource: j,
                coef: 1.0 + (i * 7 + j * 3) as f64 % 5.0,
                power: 2.0,
            })
        })
        .collect();
    SeparablePolynomial::from_terms(n, m, &terms).unwrap()
}

#[test]
fn first_step_is_one_additive_increase() {
    let s = Arc::new(Scenario::paper(1).unwrap());
    let r = run(&s, Algorithm::Deterministic, 1, 0, None);
    for (j, res) in s.resources().iter().enumerate() {
        for i in 0..60 {
            assert_eq!(r.demand[j * 60 + i], res.alpha);
            assert_eq!(r.average[j * 60 + i], res.alpha / 2.0);
        }
    }
    assert_eq!(r.events, vec![0, 0, 0]);
}

#[test]
fn classic_aimd_shares_are_proportional_to_alpha() {
    // Common beta, per-agent alpha: every agent's demand is alpha_i times one common
    // sequence, so the shares of the averages are exactly alpha_i / sum(alpha) (docs/model.md section 4).
    let (n, m) = (7, 2);
    let alpha: Vec<f64> = (0..n * m)
        .map(|k| 0.01 * (1 + k % 5) as f64 + 0.003 * (k / m) as f64)
        .collect();
    let agents = Agents::separable(quadratic_agents(n, m))
        .with_alpha(alpha.clone())
        .unwrap();
    let resources = vec![
        Resource::new("a", 10.0, 1.0, 0.6, 1.0).unwrap(),
        Resource::new("b", 3.0, 1.0, 0.8, 1.0).unwrap(),
    ];
    let s = Arc::new(Scenario::new(resources, agents).unwrap());
    let r = run(&s, Algorithm::Classic, 20_000, 0, None);
    for j in 0..m {
        let sum_avg: f64 = r.average[j * n..(j + 1) * n].iter().sum();
        let sum_alpha: f64 = (0..n).map(|i| alpha[i * m + j]).sum();
        for i in 0..n {
            let share = r.average[j * n + i] / sum_avg;
            let want = alpha[i * m + j] / sum_alpha;
            assert!(
                (share - want).abs() <= 1e-12 * want,
                "resource {j}, agent {i}: {share} vs {want}"
            );
        }
        assert!(
            r.events[j] > 1000,
            "classic AIMD must keep hitting capacity: {:?}",
            r.events
        );
    }
}

#[test]
fn classic_aimd_with_per_agent_beta_is_near_the_closed_form() {
    // With per-agent beta the shares are only close to alpha (1 + beta) / (1 - beta).
    let n = 10;
    let beta: Vec<f64> = (0..n).map(|i| 0.5 + 0.04 * i as f64).collect();
    let agents = Agents::separable(quadratic_agents(n, 1))
        .with_beta(beta.clone())
        .unwrap();
    let s = Arc::new(Scenario::new(vec![Resource::new("r", 50.0, 0.01, 0.5, 1.0).unwrap()], agents).unwrap());
    let r = run(&s, Algorithm::Classic, 200_000, 0, None);
    let weights: Vec<f64> = beta.iter().map(|b| (1.0 + b) / (1.0 - b)).collect();
    let wsum: f64 = weights.iter().sum();
    let asum: f64 = r.average.iter().sum();
    for (i, w) in weights.iter().enumerate() {
        let (share, want) = (r.average[i] / asum, w / wsum);
        assert!(
            (share / want - 1.0).abs() < 0.15,
            "agent {i}: share {share}, closed form {want}"
        );
    }
}

#[test]
fn averages_are_means_of_the_demand_history() {
    let s = Arc::new(Scenario::paper(2).unwrap());
    let mut c = RunConfig::new(Algorithm::Stochastic, 3_000);
    c.trace = vec![0, 42, 59];
    c.seed = 9;
    c.optimum = None;
    let r = simulate(&s, &c).unwrap();
    for t in &r.traces {
        assert_eq!(t.len(3), 3_001);
        for j in 0..3 {
            let mut sum = 0.0;
            for k in 0..=3_000usize {
                sum += t.demand[k * 3 + j];
                let mean = sum / (k + 1) as f64;
                let avg = t.average[k * 3 + j];
                assert!(
                    (avg - mean).abs() <= 1e-12 * mean.max(1e-300),
                    "agent {}, step {k}: {avg} vs {mean}",
                    t.agent
                );
            }
        }
        // The trace ends where the final state is.
        for j in 0..3 {
            assert_eq!(t.demand[3_000 * 3 + j], r.demand[j * 60 + t.agent]);
            assert_eq!(t.average[3_000 * 3 + j], r.average[j * 60 + t.agent]);
            assert_eq!(t.gradient[3_000 * 3 + j], r.gradient[j * 60 + t.agent]);
        }
    }
}

#[test]
fn bit_identical_on_one_and_two_threads() {
    // 20,000 agents: ten chunks, the parallel path for every column.
    let resources: Vec<Resource> = Resource::paper()
        .into_iter()
        .map(|mut r| {
            r.capacity *= 20_000.0 / 60.0;
            r
        })
        .collect();
    let s = Arc::new(Scenario::new(resources, Agents::tourist(20_000, 4).unwrap()).unwrap());
    for algorithm in [Algorithm::Deterministic, Algorithm::Stochastic] {
        let a = run(&s, algorithm, 300, 17, Some(1));
        let b = run(&s, algorithm, 300, 17, Some(2));
        let c = run(&s, algorithm, 300, 17, None);
        assert!(
            a.events.iter().all(|&e| e > 0),
            "{algorithm}: no events in 300 steps: {:?}",
            a.events
        );
        for other in [&b, &c] {
            assert_eq!(a.demand, other.demand, "{algorithm}");
            assert_eq!(a.average, other.average, "{algorithm}");
            assert_eq!(a.gradient, other.gradient, "{algorithm}");
            assert_eq!(a.events, other.events, "{algorithm}");
            assert_eq!(a.records, other.records, "{algorithm}");
        }
    }
}

#[test]
fn stochastic_runs_depend_on_the_seed_only() {
    let s = Arc::new(Scenario::paper(1).unwrap());
    let a = run(&s, Algorithm::Stochastic, 2_000, 5, None);
    let b = run(&s, Algorithm::Stochastic, 2_000, 5, None);
    let c = run(&s, Algorithm::Stochastic, 2_000, 6, None);
    assert_eq!(a.demand, b.demand);
    assert_ne!(a.demand, c.demand);
    // D-AIMD ignores the seed.
    let d = run(&s, Algorithm::Deterministic, 2_000, 5, None);
    let e = run(&s, Algorithm::Deterministic, 2_000, 6, None);
    assert_eq!(d.demand, e.demand);
}

/// docs/model.md section 5: derivatives reach consensus, D-AIMD much faster than S-AIMD, and the
/// sums of averages end near capacity. Checked on five populations, not one lucky seed (draws
/// 1-5, whose measurements in docs/paper set the bounds), and on the hold-out draws
/// `hold_out_seeds(1704, 5)` of docs/paper's last section, which set nothing.
#[test]
fn paper_claims_hold_on_several_seeds() {
    for seed in (1..=5u64).chain(common::hold_out_seeds(1704, 5)) {
        let s = Arc::new(Scenario::paper(seed).unwrap());
        let mut c = RunConfig::new(Algorithm::Deterministic, 10_000);
        c.record_every = 500;
        c.optimum = None;
        let d = simulate(&s, &c).unwrap();
        c.algorithm = Algorithm::Stochastic;
        c.seed = seed;
        let st = simulate(&s, &c).unwrap();
        let at = |r: &RunResult, k: u64| r.records.iter().find(|rec| rec.step == k).unwrap().clone();
        for (j, res) in s.resources().iter().enumerate() {
            let (d05, d5, d10) = (at(&d, 500), at(&d, 5_000), at(&d, 10_000));
            let s5 = at(&st, 5_000);
            let spread = |r: &aimd_core::Record| r.gradient[j].spread;
            assert!(
                spread(&d10) < 0.5 * spread(&d05),
                "seed {seed} {}: D-AIMD spread did not shrink",
                res.name
            );
            assert!(
                spread(&d10) < 0.1,
                "seed {seed} {}: D-AIMD spread {} at 10k",
                res.name,
                spread(&d10)
            );
            assert!(
                spread(&d5) < 0.5 * spread(&s5),
                "seed {seed} {}: D-AIMD {} vs S-AIMD {} at 5k",
                res.name,
                spread(&d5),
                spread(&s5)
            );
            for r in [&d, &st] {
                let sum = r.last_record().unwrap().sum_average[j];
                assert!(
                    (sum / res.capacity - 1.0).abs() < 0.04,
                    "seed {seed} {}: sum of averages {sum}",
                    res.name
                );
            }
        }
        assert!(
            d.lambda_clamped.iter().all(|&c| c == 0),
            "Gamma = 1/90 keeps lambda in [0, 1]"
        );
    }
}

#[test]
fn lambda_clamps_are_counted() {
    let mut resources = Resource::paper();
    resources[1].gamma_norm = 1.0; // lambda far above 1 for most agents
    let s = Arc::new(Scenario::new(resources, Agents::tourist(60, 1).unwrap()).unwrap());
    let r = run(&s, Algorithm::Deterministic, 2_000, 0, None);
    assert_eq!(r.lambda_clamped[0], 0);
    assert!(r.lambda_clamped[1] > 0);
    assert_eq!(r.last_record().unwrap().lambda_clamped, r.lambda_clamped);
    // Every clamped agent backs off fully to beta (lambda = 1): still finite, still positive.
    assert!(r.demand.iter().all(|x| x.is_finite() && *x >= 0.0));
}

#[test]
fn coupled_quadratic_costs_reach_consensus() {
    let (n, m) = (40, 2);
    let mut q = Vec::new();
    let mut lin = Vec::new();
    for i in 0..n {
        let a = 1.0 + (i % 7) as f64;
        let b = 2.0 + (i % 3) as f64;
        let c = 0.1 * (i % 4) as f64; // weak coupling: every agent has an interior optimum
        q.extend_from_slice(&[a, c, c, b]);
        lin.extend_from_slice(&[0.1 * (i % 5) as f64, 0.0]);
    }
    let agents = Agents::quadratic(CoupledQuadratic::new(n, m, q, lin).unwrap());
    let resources = vec![
        Resource::new("a", 20.0, 0.01, 0.7, 0.01).unwrap(),
        Resource::new("b", 10.0, 0.01, 0.7, 0.01).unwrap(),
    ];
    let s = Arc::new(Scenario::new(resources, agents).unwrap());
    let mut c = RunConfig::new(Algorithm::Deterministic, 20_000);
    c.record_every = 1_000;
    c.optimum = None;
    let r = simulate(&s, &c).unwrap();
    let first = &r.records[0];
    let last = r.last_record().unwrap();
    for j in 0..m {
        let (early, late) = (first.gradient[j].spread, last.gradient[j].spread);
        assert!(
            late < 0.5 * early && late < 0.15,
            "resource {j}: spread {early} at step 1000, {late} at the end"
        );
        assert!((last.sum_average[j] / s.resources()[j].capacity - 1.0).abs() < 0.05);
    }
}

#[test]
fn blow_up_stops_the_run_with_its_place() {
    let terms = vec![
        Term {
            agent: 0,
            resource: 0,
            coef: 1.0,
            power: 2.0,
        },
        Term {
            agent: 1,
            resource: 0,
            coef: 1e308,
            power: 2.0,
        },
    ];
    let agents = Agents::separable(SeparablePolynomial::from_terms(2, 1, &terms).unwrap());
    let s = Arc::new(Scenario::new(vec![Resource::new("r", 1.0, 0.3, 0.5, 0.01).unwrap()], agents).unwrap());
    let mut c = RunConfig::new(Algorithm::Deterministic, 100);
    c.optimum = None;
    c.record_every = 100; // the gradient of agent 1 overflows everywhere: let the step find it
    match simulate(&s, &c) {
        Err(AimdError::NonFinite {
            quantity,
            agent,
            resource,
            step,
            ..
        }) => {
            assert_eq!((quantity, agent, resource), ("gradient", 1, 0));
            // Totals 0.6 at x(1), 1.2 at x(2) > 1: the bit from x(2) acts at step 3 -> 4.
            assert_eq!(step, 4);
        }
        other => panic!("expected a NonFinite error, got {other:?}"),
    }
}

#[test]
fn bad_run_configuration_is_named() {
    let s = Arc::new(Scenario::paper(1).unwrap());
    let try_config = |f: &dyn Fn(&mut RunConfig)| {
        let mut c = RunConfig::new(Algorithm::Deterministic, 10);
        c.optimum = None;
        f(&mut c);
        simulate(&s, &c).unwrap_err().to_string()
    };
    assert_eq!(
        try_config(&|c| c.steps = 0),
        "steps = 0 is out of range: expected an integer >= 1"
    );
    assert!(try_config(&|c| c.record_every = 0).starts_with("record_every = 0"));
    assert_eq!(
        try_config(&|c| c.trace = vec![60]),
        "trace[0] = 60 is out of range: expected an agent index in 0..60"
    );
    assert!(try_config(&|c| c.trace = vec![1, 1]).starts_with("trace[1] = 1"));
    assert!(try_config(&|c| c.threads = Some(0)).starts_with("threads = 0"));
    assert!(try_config(&|c| c.delay = usize::MAX).starts_with("delay = "));
    let e = Resource::new("x", 1.0, 0.1, 1.0, 0.1).unwrap_err().to_string();
    assert_eq!(e, "resource.beta = 1 is out of range: expected a number in [0, 1)");
    let mut bad = Resource::paper();
    bad[1].threshold = 0.0;
    let e = Scenario::new(bad, Agents::tourist(60, 1).unwrap())
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "resources[1].threshold = 0 is out of range: expected a number in (0, 1]"
    );
    let e = Agents::tourist(3, 1)
        .unwrap()
        .with_alpha(vec![0.1; 8])
        .unwrap_err()
        .to_string();
    assert!(e.contains("expected n*m = 9"), "{e}");
    let mut a = vec![0.1; 9];
    a[4] = -1.0;
    let e = Agents::tourist(3, 1).unwrap().with_alpha(a).unwrap_err().to_string();
    assert_eq!(
        e,
        "agents[1].alpha[1] = -1 is out of range: expected a finite number > 0"
    );
}

/// `common::hold_out_seeds` draws what `scripts/holdout.py` draws (the Python tests and the
/// docs' scripts use that one): the first set of docs/paper, printed by
/// `python3 scripts/holdout.py 1704 5`.
#[test]
fn hold_out_seeds_match_the_python_sets() {
    assert_eq!(
        common::hold_out_seeds(1704, 5),
        [1_123_241_870, 393_103_288, 21_929_354, 1_498_115_836, 2_002_355_374]
    );
}
