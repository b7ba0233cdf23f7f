//! The reference optimum (docs/model.md section 6): the conic solve and the separable price search
//! must agree with each other and with the KKT conditions.

mod common;

use aimd_core::optimum::{self, KktReport, Optimum, SolveOptions, kkt_report};
use aimd_core::{
    Agents, AimdError, Algorithm, Columns, ColumnsMut, Cost, CoupledQuadratic, CustomCost, Gradient, OptimumMethod,
    Resource, RunConfig, Scenario, SeparablePolynomial, SolvedBy, Term, simulate,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::ops::Range;
use std::sync::Arc;

fn resource(j: usize, capacity: f64) -> Resource {
    Resource::new(format!("R{j}"), capacity, 0.01, 0.5, 0.1).unwrap()
}

/// Random separable polynomial costs: every (agent, resource) pair gets one strictly convex
/// term with a power from `strict`, maybe a second term with a power from `extra` (which
/// includes the linear `p = 1`), and maybe a linear term. Capacities give every agent a
/// share of order 1.
fn random_separable(n: usize, m: usize, seed: u64) -> Scenario {
    let strict = [1.5, 2.0, 2.5, 3.0, 7.0];
    let extra = [1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 7.0];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut terms = Vec::new();
    for i in 0..n {
        for j in 0..m {
            let mut t = |coef: f64, power: f64| {
                terms.push(Term {
                    agent: i,
                    resource: j,
                    coef,
                    power,
                })
            };
            t(rng.random_range(0.5..3.0), strict[rng.random_range(0..strict.len())]);
            if rng.random_bool(0.5) {
                t(rng.random_range(0.0..2.0), extra[rng.random_range(0..extra.len())]);
            }
            if rng.random_bool(0.3) {
                t(rng.random_range(0.0..2.0), 1.0);
            }
        }
    }
    let f = SeparablePolynomial::from_terms(n, m, &terms).unwrap();
    let resources = (0..m)
        .map(|j| resource(j, n as f64 * rng.random_range(0.3..1.2)))
        .collect();
    Scenario::new(resources, Agents::separable(f)).unwrap()
}

/// `max_ij |a - b| / max_ij |b|`.
fn rel_inf(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    a.iter().zip(b).fold(0.0f64, |s, (x, y)| s.max((x - y).abs())) / scale
}

fn both(s: &Scenario) -> (Optimum, Optimum) {
    let fast = optimum::solve(s, OptimumMethod::Separable).unwrap();
    let conic = optimum::solve(s, OptimumMethod::Clarabel).unwrap();
    assert_eq!(fast.method, SolvedBy::Separable);
    assert_eq!(conic.method, SolvedBy::Clarabel);
    (fast, conic)
}

fn assert_agree(what: &str, fast: &Optimum, conic: &Optimum) {
    let dx = rel_inf(&conic.x, &fast.x);
    let worst = (0..fast.x.len())
        .max_by(|&a, &b| {
            (conic.x[a] - fast.x[a])
                .abs()
                .total_cmp(&(conic.x[b] - fast.x[b]).abs())
        })
        .unwrap();
    assert!(
        dx <= 1e-6,
        "{what}: x* differ by {dx:e} (relative to max x*), most at entry {worst}: {} vs {}",
        fast.x[worst],
        conic.x[worst]
    );
    let dobj = (conic.objective - fast.objective).abs() / fast.objective.abs();
    assert!(
        dobj <= 1e-8,
        "{what}: objectives {} vs {} differ by {dobj:e} relative",
        fast.objective,
        conic.objective
    );
    let dmu = rel_inf(&conic.prices, &fast.prices);
    assert!(dmu <= 1e-6, "{what}: prices {:?} vs {:?}", fast.prices, conic.prices);
}

fn assert_kkt(what: &str, s: &Scenario, o: &Optimum, tol: f64) -> KktReport {
    let k = kkt_report(s, o).unwrap();
    assert!(
        k.holds(tol),
        "{what} ({}): KKT residuals above {tol:e}: {k:?}",
        o.method.name()
    );
    k
}

#[test]
fn random_separable_instances_agree_and_satisfy_kkt() {
    for seed in common::seeds("optimum_random_separable", 12) {
        let shape = (seed % 12) as usize;
        let (n, m) = (5 + 7 * shape, 1 + shape % 3);
        let s = random_separable(n, m, seed);
        let (fast, conic) = both(&s);
        let what = format!("seed {seed} (n = {n}, m = {m})");
        // The price search is exact to rounding; the interior point to its tolerance.
        assert_kkt(&what, &s, &fast, 1e-10);
        assert_kkt(&what, &s, &conic, 1e-6);
        assert_agree(&what, &fast, &conic);
        assert!(fast.warning.is_none(), "{what}: {fast:?}");
        // At the default tolerance 1e-12 clarabel sometimes stops at AlmostSolved (with
        // residuals of order 1e-12); the KKT and agreement checks above judge the answer.
        if let Some(w) = &conic.warning {
            assert!(w.contains("AlmostSolved") && w.contains("residual"), "{what}: {w}");
        }
        assert!(fast.x.iter().all(|&v| v >= 0.0) && fast.x.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn random_instances_include_the_required_powers() {
    // The instances above really mix linear, non-integer and high powers.
    let mut seen = std::collections::BTreeSet::new();
    for seed in 0..12 {
        let s = random_separable(5 + 7 * seed as usize, 1 + seed as usize % 3, seed);
        let f = s.agents().cost().as_separable().unwrap();
        for j in 0..s.n_resources() {
            for p in f.powers(j) {
                seen.insert((p * 10.0) as u32);
            }
        }
    }
    for p in [10, 15, 20, 25, 30, 70] {
        assert!(seen.contains(&p), "power {} missing", p as f64 / 10.0);
    }
}

#[test]
fn an_agent_with_a_large_marginal_cost_at_zero_gets_nothing() {
    // Agent 0 pays 1000 per unit from the first unit on; the others' marginal costs at
    // their share are about 2 * 1 * x ~ 2. Agent 2 pays 3 per unit: at the margin.
    let n = 6;
    let mut terms = Vec::new();
    for i in 0..n {
        terms.push(Term {
            agent: i,
            resource: 0,
            coef: 1.0 + i as f64 * 0.1,
            power: if i % 2 == 0 { 2.0 } else { 2.5 },
        });
    }
    let lin = |agent, coef| Term {
        agent,
        resource: 0,
        coef,
        power: 1.0,
    };
    terms.push(lin(0, 1000.0));
    terms.push(lin(2, 3.0));
    let f = SeparablePolynomial::from_terms(n, 1, &terms).unwrap();
    let s = Scenario::new(vec![resource(0, 5.0)], Agents::separable(f)).unwrap();
    let (fast, conic) = both(&s);
    assert_eq!(fast.x[0], 0.0, "the price search must give exactly 0: {:?}", fast.x);
    assert!(conic.x[0] <= 1e-7, "clarabel gives agent 0 {:e}", conic.x[0]);
    assert!(fast.prices[0] < 1000.0 && fast.prices[0] > 1.0, "{:?}", fast.prices);
    assert!(fast.x[1..].iter().all(|&v| v > 0.0));
    let k = assert_kkt("large f'(0)", &s, &fast, 1e-10);
    assert_eq!(k.active[0], n - 1 - usize::from(fast.x[2] == 0.0));
    assert_kkt("large f'(0)", &s, &conic, 1e-6);
    assert_agree("large f'(0)", &fast, &conic);
}

#[test]
fn only_linear_terms_above_the_price_leave_zeros_in_several_resources() {
    // Half the agents in every resource start above the price.
    let (n, m) = (40, 2);
    let mut terms = Vec::new();
    for i in 0..n {
        for j in 0..m {
            terms.push(Term {
                agent: i,
                resource: j,
                coef: 1.0,
                power: 3.0,
            });
            if (i + j) % 2 == 0 {
                terms.push(Term {
                    agent: i,
                    resource: j,
                    coef: 50.0 + i as f64,
                    power: 1.0,
                });
            }
        }
    }
    let f = SeparablePolynomial::from_terms(n, m, &terms).unwrap();
    let s = Scenario::new(vec![resource(0, 20.0), resource(1, 30.0)], Agents::separable(f)).unwrap();
    let (fast, conic) = both(&s);
    for j in 0..m {
        let zeros = fast.x[j * n..(j + 1) * n].iter().filter(|&&v| v == 0.0).count();
        assert_eq!(zeros, n / 2, "resource {j}");
    }
    assert_agree("linear above the price", &fast, &conic);
    assert_kkt("linear above the price", &s, &fast, 1e-10);
    assert_kkt("linear above the price", &s, &conic, 1e-6);
}

#[test]
fn paper_scenarios_agree() {
    for seed in [1, 2, 3] {
        let s = Scenario::paper(seed).unwrap();
        let (fast, conic) = both(&s);
        let what = format!("paper seed {seed}");
        assert_agree(&what, &fast, &conic);
        assert_kkt(&what, &s, &fast, 1e-10);
        assert_kkt(&what, &s, &conic, 1e-6);
        let auto = optimum::solve(&s, OptimumMethod::Auto).unwrap();
        assert_eq!(auto.method, SolvedBy::Separable);
        assert_eq!(auto.x, fast.x);
        assert!(fast.prices.iter().all(|&p| p > 0.0));
    }
}

/// Random coupled quadratics `Q_i = L L^T + d I` (off-diagonals of both signs) with
/// linear terms, a few of them large enough to price agents out.
fn random_quadratic(n: usize, m: usize, seed: u64) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut q_mat = Vec::with_capacity(n * m * m);
    let mut q_lin = Vec::with_capacity(n * m);
    for _ in 0..n {
        let l: Vec<f64> = (0..m * m).map(|_| rng.random_range(-0.6..0.6)).collect();
        let d = rng.random_range(0.5..2.0);
        for r in 0..m {
            for c in 0..m {
                let mut v: f64 = (0..m).map(|k| l[r * m + k] * l[c * m + k]).sum();
                if r == c {
                    v += d;
                }
                q_mat.push(v);
            }
        }
        for _ in 0..m {
            q_lin.push(if rng.random_bool(0.1) {
                rng.random_range(5.0..20.0)
            } else {
                rng.random_range(0.0..1.0)
            });
        }
    }
    // Symmetrise exactly (the products above are symmetric up to rounding order).
    for i in 0..n {
        for r in 0..m {
            for c in 0..r {
                q_mat[i * m * m + r * m + c] = q_mat[i * m * m + c * m + r];
            }
        }
    }
    let f = CoupledQuadratic::new(n, m, q_mat, q_lin).unwrap();
    let resources = (0..m)
        .map(|j| resource(j, n as f64 * rng.random_range(0.5..2.0)))
        .collect();
    Scenario::new(resources, Agents::quadratic(f)).unwrap()
}

#[test]
fn coupled_quadratics_satisfy_kkt() {
    for seed in common::seeds("optimum_coupled_quadratics", 8) {
        let shape = (seed % 8) as usize;
        let (n, m) = (10 + 11 * shape, 1 + shape % 4);
        let s = random_quadratic(n, m, seed);
        let o = optimum::solve(&s, OptimumMethod::Auto).unwrap();
        assert_eq!(o.method, SolvedBy::Clarabel);
        assert!(o.iterations > 0 && o.seconds >= 0.0);
        let k = assert_kkt(&format!("quadratic seed {seed} (n = {n}, m = {m})"), &s, &o, 1e-6);
        assert!(k.active.iter().all(|&a| a > 0));
        // The objective is the social cost at x*.
        let f = s.agents().cost();
        let mut c = vec![0.0; n];
        f.cost_block(0..n, Columns::new(&o.x, n), &mut c).unwrap();
        let direct: f64 = c.iter().sum();
        assert!((direct - o.objective).abs() <= 1e-12 * direct.abs());
    }
}

#[test]
fn diagonal_quadratics_match_the_separable_price_search() {
    // f_i = 0.5 sum_j Q_jj x_j^2 + q_j x_j as a coupled quadratic (clarabel) and as a
    // separable polynomial (price search): the same problem, so the same answer.
    let (n, m) = (30, 2);
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut q_mat = vec![0.0; n * m * m];
    let mut q_lin = vec![0.0; n * m];
    let mut terms = Vec::new();
    for i in 0..n {
        for j in 0..m {
            let d = rng.random_range(0.5..3.0);
            let l = if rng.random_bool(0.2) {
                8.0
            } else {
                rng.random_range(0.0..1.0)
            };
            q_mat[i * m * m + j * m + j] = d;
            q_lin[i * m + j] = l;
            terms.push(Term {
                agent: i,
                resource: j,
                coef: d / 2.0,
                power: 2.0,
            });
            terms.push(Term {
                agent: i,
                resource: j,
                coef: l,
                power: 1.0,
            });
        }
    }
    let res = vec![resource(0, 25.0), resource(1, 40.0)];
    let quad = Scenario::new(
        res.clone(),
        Agents::quadratic(CoupledQuadratic::new(n, m, q_mat, q_lin).unwrap()),
    )
    .unwrap();
    let sep = Scenario::new(
        res,
        Agents::separable(SeparablePolynomial::from_terms(n, m, &terms).unwrap()),
    )
    .unwrap();
    let conic = optimum::solve(&quad, OptimumMethod::Clarabel).unwrap();
    let fast = optimum::solve(&sep, OptimumMethod::Separable).unwrap();
    assert!(fast.x.contains(&0.0), "some agent should be priced out");
    assert_agree("diagonal quadratic", &fast, &conic);
}

#[test]
fn the_kkt_check_detects_violations() {
    let s = random_separable(20, 2, 5);
    let o = optimum::solve(&s, OptimumMethod::Separable).unwrap();
    assert_kkt("unperturbed", &s, &o, 1e-10);
    // Moving demand between two agents keeps the capacities but breaks stationarity.
    let mut bad = o.clone();
    bad.x[0] += 1e-3;
    bad.x[1] -= 1e-3;
    let k = kkt_report(&s, &bad).unwrap();
    assert!(k.capacity < 1e-12 && k.stationarity > 1e-5, "{k:?}");
    // A wrong price breaks stationarity everywhere.
    let mut bad = o.clone();
    bad.prices[1] *= 1.001;
    assert!(!kkt_report(&s, &bad).unwrap().holds(1e-5));
    // Scaling the demands breaks the capacities.
    let mut bad = o.clone();
    bad.x.iter_mut().for_each(|v| *v *= 1.001);
    assert!(kkt_report(&s, &bad).unwrap().capacity > 5e-4);
    // A negative demand is reported.
    let mut bad = o;
    bad.x[3] = -0.1;
    assert!(kkt_report(&s, &bad).unwrap().negativity > 0.0);
}

#[test]
fn the_price_search_is_independent_of_the_thread_count() {
    let s = Scenario::new(
        Resource::paper()
            .into_iter()
            .map(|mut r| {
                r.capacity *= 20_000.0 / 60.0;
                r
            })
            .collect(),
        Agents::tourist(20_000, 4).unwrap(),
    )
    .unwrap();
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| optimum::solve(&s, OptimumMethod::Separable).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.x, b.x);
    assert_eq!(a.prices, b.prices);
    assert_eq!(a.objective, b.objective);
    assert_kkt("20 000 tourists", &s, &a, 1e-10);
}

#[test]
fn a_large_mixed_population_satisfies_kkt_exactly() {
    // Large enough for the sampled first price and the first-order end game; linear terms
    // leave some agents with nothing, non-integer powers take the powf path.
    let s = random_separable(70_000, 2, 77);
    let o = optimum::solve(&s, OptimumMethod::Auto).unwrap();
    assert_eq!(o.method, SolvedBy::Separable);
    let k = assert_kkt("70 000 mixed agents", &s, &o, 1e-10);
    assert!(k.active.iter().all(|&a| a > 60_000), "{k:?}");
    let zeros = o.x.iter().filter(|&&v| v == 0.0).count();
    assert!(zeros > 0, "some agents should be priced out");
    // The same answer on one thread.
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| optimum::solve(&s, OptimumMethod::Separable).unwrap());
    assert_eq!(one.x, o.x);
}

#[test]
fn a_single_agent_gets_the_whole_capacity() {
    let f = SeparablePolynomial::from_terms(
        1,
        2,
        &[
            Term {
                agent: 0,
                resource: 0,
                coef: 2.0,
                power: 3.0,
            },
            Term {
                agent: 0,
                resource: 1,
                coef: 1.0,
                power: 1.5,
            },
            Term {
                agent: 0,
                resource: 1,
                coef: 4.0,
                power: 1.0,
            },
        ],
    )
    .unwrap();
    let s = Scenario::new(vec![resource(0, 2.0), resource(1, 9.0)], Agents::separable(f)).unwrap();
    let (fast, conic) = both(&s);
    assert!(
        (fast.x[0] - 2.0).abs() <= 1e-13 && (fast.x[1] - 9.0).abs() <= 1e-13,
        "{:?}",
        fast.x
    );
    // mu = f'(C): 6 * 2^2 = 24 and 4 + 1.5 * 9^0.5 = 8.5.
    assert!(
        (fast.prices[0] - 24.0).abs() <= 1e-11 && (fast.prices[1] - 8.5).abs() <= 1e-11,
        "{:?}",
        fast.prices
    );
    assert_agree("one agent", &fast, &conic);
    assert!((fast.objective - (16.0 + 27.0 + 36.0)).abs() <= 1e-12);
}

/// f_i(x) = sum_j x_j^2, written as user code.
struct Squares {
    n: usize,
}

impl Cost for Squares {
    fn cost_block(&self, _agents: Range<usize>, x: Columns<'_>, out: &mut [f64]) -> aimd_core::Result<()> {
        for (o, v) in out.iter_mut().zip(x.column(0)) {
            *o = v * v;
        }
        Ok(())
    }
}

impl Gradient for Squares {
    fn gradient_block(&self, agents: Range<usize>, x: Columns<'_>, mut out: ColumnsMut<'_>) -> aimd_core::Result<()> {
        for r in 0..agents.len() {
            out.set(r, 0, 2.0 * x.get(r, 0));
        }
        Ok(())
    }
    fn gradient_ratio_at_zero(&self, _agent: usize, _resource: usize, _x: Columns<'_>) -> Option<f64> {
        Some(2.0)
    }
}

impl CustomCost for Squares {
    fn n_agents(&self) -> usize {
        self.n
    }
    fn n_resources(&self) -> usize {
        1
    }
}

#[test]
fn error_paths() {
    let custom = Scenario::new(
        vec![resource(0, 2.0)],
        Agents::custom(Arc::new(Squares { n: 3 })).unwrap(),
    )
    .unwrap();
    for method in [OptimumMethod::Auto, OptimumMethod::Clarabel, OptimumMethod::Separable] {
        let e = optimum::solve(&custom, method).unwrap_err();
        assert!(e.is_input_error(), "{e}");
        assert!(e.to_string().contains("no conic form"), "{e}");
    }
    let quad = random_quadratic(5, 2, 1);
    let e = optimum::solve(&quad, OptimumMethod::Separable).unwrap_err();
    assert!(matches!(e, AimdError::InvalidParameter { .. }), "{e}");
    assert!(e.to_string().contains("quadratic costs"), "{e}");
    let paper = Scenario::paper(1).unwrap();
    for (opts, field) in [
        (
            SolveOptions {
                tolerance: 0.0,
                ..SolveOptions::default()
            },
            "tolerance = 0",
        ),
        (
            SolveOptions {
                max_iter: 0,
                ..SolveOptions::default()
            },
            "max_iter = 0",
        ),
    ] {
        let e = optimum::solve_with(&paper, OptimumMethod::Clarabel, &opts).unwrap_err();
        assert!(e.to_string().contains(field), "{e}");
    }
    // Too few iterations: a solver error naming the status, not a wrong answer.
    let opts = SolveOptions {
        max_iter: 2,
        ..SolveOptions::default()
    };
    let e = optimum::solve_with(&paper, OptimumMethod::Clarabel, &opts).unwrap_err();
    match &e {
        AimdError::Solver { method, status, detail } => {
            assert_eq!(*method, "clarabel");
            assert_eq!(status, "MaxIterations");
            assert!(detail.contains("iteration limit"), "{detail}");
        }
        other => panic!("expected a solver error, got {other}"),
    }
}

#[test]
fn runs_report_the_distance_to_the_optimum() {
    let s = Arc::new(Scenario::paper(1).unwrap());
    let mut config = RunConfig::new(Algorithm::Deterministic, 10_000);
    config.record_every = 1_000;
    let r = simulate(&s, &config).unwrap();
    let opt = r.optimum.as_ref().expect("the optimum is on by default");
    assert_eq!(opt.method, SolvedBy::Separable);
    assert!((r.optimum_cost.unwrap() / opt.objective - 1.0).abs() < 1e-12);
    // The last record's distance, recomputed from the final averages and x*.
    let (n, m) = (s.n_agents(), s.n_resources());
    let last = r.last_record().unwrap();
    let d = last.distance.as_ref().unwrap();
    for j in 0..m {
        let (avg, xs) = (&r.average[j * n..(j + 1) * n], &opt.x[j * n..(j + 1) * n]);
        let abs: f64 = avg.iter().zip(xs).map(|(a, b)| (a - b).abs()).sum();
        let max = avg.iter().zip(xs).fold(0.0f64, |acc, (a, b)| acc.max((a - b).abs()));
        let total: f64 = xs.iter().sum();
        assert!((d.mean_rel[j] - abs / total).abs() <= 1e-12, "resource {j}: {d:?}");
        assert!((d.max_abs[j] - max).abs() <= 1e-15, "resource {j}: {d:?}");
        // D-AIMD's averages are close to x* after 10 000 steps (measured: 1-3 %).
        assert!(d.mean_rel[j] < 0.1, "resource {j}: {d:?}");
    }
    assert!((d.cost_ratio - last.cost_average / opt.objective).abs() <= 1e-12);
    // Near 1 (measured: 1.04; the averages overshoot the capacities slightly).
    assert!(
        (d.cost_ratio - 1.0).abs() < 0.1,
        "D-AIMD's cost ratio at 10 000 steps: {}",
        d.cost_ratio
    );
    // Far from x* at the start: the first record is much further away than the last.
    let first = r.records[0].distance.as_ref().unwrap();
    assert_eq!(r.records[0].step, 1_000);
    assert!(first.mean_rel.iter().sum::<f64>() > 0.0);
}
