//! The reference optimum (docs/model.md section 6): the conic solve and the separable price search
//! must agree with each other and with the KKT conditions.

mod common;

use aimd_core::optimum::{self, KktReport, Optimum, SolveOptions, kkt_report};
use aimd_core::{
    Agents, AimdError, Algorithm, Columns, ColumnsMut, Cost, CostModel, CoupledQuadratic, CustomCost, Gradient,
    OptimumMethod, Resource, RunConfig, Scenario, SeparablePolynomial, SolvedBy, Term, simulate,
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
        for (method, by) in [
            (OptimumMethod::Auto, SolvedBy::Dual),
            (OptimumMethod::Clarabel, SolvedBy::Clarabel),
        ] {
            let o = optimum::solve(&s, method).unwrap();
            assert_eq!(o.method, by);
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
    let run = |threads| common::on_threads(threads, || optimum::solve(&s, OptimumMethod::Separable).unwrap());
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
    let one = common::on_threads(1, || optimum::solve(&s, OptimumMethod::Separable).unwrap());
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
    // Custom costs have no conic form and no structure the price search can see; the dual
    // method (their default) solves them: three equal squares share the capacity 2.
    let e = optimum::solve(&custom, OptimumMethod::Clarabel).unwrap_err();
    assert!(e.is_input_error() && e.to_string().contains("no conic form"), "{e}");
    let e = optimum::solve(&custom, OptimumMethod::Separable).unwrap_err();
    assert!(matches!(e, AimdError::InvalidParameter { .. }), "{e}");
    let o = optimum::solve(&custom, OptimumMethod::Auto).unwrap();
    assert_eq!(o.method, SolvedBy::Dual);
    assert!(
        rel_inf(&o.x, &[2.0 / 3.0; 3]) <= 1e-12 && (o.prices[0] - 4.0 / 3.0).abs() <= 1e-12,
        "{o:?}"
    );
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

/// A solved optimum with `x`, `prices` and `objective` replaced by a hand-made candidate.
fn candidate(base: &Optimum, x: Vec<f64>, prices: Vec<f64>, objective: f64) -> Optimum {
    Optimum {
        x,
        prices,
        objective,
        ..base.clone()
    }
}

#[test]
fn the_certificate_matches_hand_computed_residuals() {
    // Two agents, one resource of capacity 2: f_0 = x^2, f_1 = x^2 + 5 x. The optimum is
    // x = (2, 0), mu = 4 (agent 1's f'(0) = 5 >= 4 prices it out).
    let t = |agent, coef, power| Term {
        agent,
        resource: 0,
        coef,
        power,
    };
    let f = SeparablePolynomial::from_terms(2, 1, &[t(0, 1.0, 2.0), t(1, 1.0, 2.0), t(1, 5.0, 1.0)]).unwrap();
    let s = Scenario::new(vec![resource(0, 2.0)], Agents::separable(f)).unwrap();
    let o = optimum::solve(&s, OptimumMethod::Separable).unwrap();
    assert_eq!((o.x.clone(), o.prices.clone()), (vec![2.0, 0.0], vec![4.0]));
    assert_eq!(o.kkt, kkt_report(&s, &o).unwrap());
    assert!(o.success() && o.kkt.max_violation() == 0.0, "{:?}", o.kkt);

    // Feasible, both active: x = (1.5, 0.5), mu = 4. Share C/n = 1, g = (3, 6).
    let k = kkt_report(&s, &candidate(&o, vec![1.5, 0.5], vec![4.0], 5.0)).unwrap();
    assert_eq!(k.capacity, 0.0);
    assert_eq!(k.negativity, 0.0);
    assert_eq!(k.active, vec![2]);
    assert!((k.stationarity - 0.5).abs() < 1e-15, "{k:?}"); // |6 - 4| / 4
    assert_eq!(k.dual_feasibility, 0.0);
    // max(|min(1.5, -1/4)|, |min(0.5, 1/2)|)
    assert!((k.complementarity - 0.5).abs() < 1e-15, "{k:?}");
    // sum g x - C min g = 4.5 + 3 - 6 over max(|5|, mu C = 8)
    assert!((k.objective_gap - 1.5 / 8.0).abs() < 1e-15, "{k:?}");

    // Infeasible: x = (1.9, 0.05), mu = 4.2: g = (3.8, 5.1).
    let k = kkt_report(&s, &candidate(&o, vec![1.9, 0.05], vec![4.2], 3.9)).unwrap();
    assert!((k.capacity - 0.025).abs() < 1e-15, "{k:?}");
    assert!((k.stationarity - 0.9 / 4.2).abs() < 1e-14, "{k:?}");
    assert!((k.complementarity - 0.4 / 4.2).abs() < 1e-14, "{k:?}");
    assert_eq!(k.objective_gap, 0.0); // 7.475 - 7.6 < 0

    // Agent 1 at 0 with its f'(0) = 5 below the price 5.5: the complementary inequality
    // fails by (5.5 - 5) / 5.5; agent 0's g = 4 is off by 1.5 / 5.5.
    let k = kkt_report(&s, &candidate(&o, vec![2.0, 0.0], vec![5.5], 4.0)).unwrap();
    assert_eq!(k.active, vec![1]);
    assert!((k.dual_feasibility - 0.5 / 5.5).abs() < 1e-15, "{k:?}");
    assert!((k.stationarity - 1.5 / 5.5).abs() < 1e-15, "{k:?}");
    assert!((k.complementarity - 1.5 / 5.5).abs() < 1e-15, "{k:?}");
    assert_eq!(k.objective_gap, 0.0); // 8 - 2 * 4

    // A negative entry.
    let k = kkt_report(&s, &candidate(&o, vec![2.25, -0.25], vec![4.5], 5.0)).unwrap();
    assert!((k.negativity - 0.25).abs() < 1e-15, "{k:?}");
}

/// `c x^p` with `x` in units `a` times larger: `c a^(1-p) x^p` on capacities `a C`, whose
/// optimum is `a x*` at the same prices.
fn in_units(s: &Scenario, a: f64) -> Scenario {
    let f = s.agents().cost().as_separable().unwrap();
    let terms: Vec<Term> = f
        .terms()
        .into_iter()
        .map(|t| Term {
            coef: t.coef * a.powf(1.0 - t.power),
            ..t
        })
        .collect();
    let f = SeparablePolynomial::from_terms(s.n_agents(), s.n_resources(), &terms).unwrap();
    let res = s
        .resources()
        .iter()
        .enumerate()
        .map(|(j, r)| resource(j, r.capacity * a))
        .collect();
    Scenario::new(res, Agents::separable(f)).unwrap()
}

const UNITS: [f64; 7] = [1e-9, 1e-6, 1e-3, 1.0, 1e3, 1e6, 1e9];

/// `o` in the units of `base`: `x / a`.
fn back(o: &Optimum, a: f64) -> Optimum {
    Optimum {
        x: o.x.iter().map(|v| v / a).collect(),
        objective: o.objective / a,
        ..o.clone()
    }
}

#[test]
fn answers_agree_across_units() {
    let base = random_separable(40, 2, 3);
    let fast = optimum::solve(&base, OptimumMethod::Separable).unwrap();
    let mut conic_optimal = 0;
    for a in UNITS {
        let s = in_units(&base, a);
        let what = format!("units x{a:e}");
        let f = optimum::solve(&s, OptimumMethod::Separable).unwrap();
        assert!(f.success(), "{what}: {:?}", f.kkt);
        assert!(rel_inf(&back(&f, a).x, &fast.x) <= 1e-12, "{what}");
        assert!(rel_inf(&f.prices, &fast.prices) <= 1e-12, "{what}");
        // The certificate is unit-free.
        assert!(f.kkt.holds(1e-10), "{what}: {:?}", f.kkt);
        match optimum::solve(&s, OptimumMethod::Clarabel) {
            Ok(c) if c.success() => {
                conic_optimal += 1;
                assert_agree(&what, &fast, &back(&c, a));
            }
            Ok(c) => assert!(
                c.warning.as_ref().is_some_and(|w| w.contains("inaccurate")),
                "{what}: {c:?}"
            ),
            Err(e) => assert!(matches!(e, AimdError::Solver { .. }), "{what}: {e}"),
        }
    }
    // Scaling is what makes clarabel unit-free: before it, capacities below 1e-3 gave
    // wrong prices without a warning.
    assert!(
        conic_optimal >= UNITS.len() - 1,
        "only {conic_optimal} of {} unit systems solved",
        UNITS.len()
    );
}

/// The issue's diagonal quadratics: `Q_i = diag(U(0.5, 3))`, `q_i = U(0, 0.1) C / n`, as a
/// coupled quadratic (clarabel) and as separable terms (the exact price search).
fn diagonal_pair(n: usize, m: usize, capacity: f64, seed: u64) -> (Scenario, Scenario) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut q_mat = vec![0.0; n * m * m];
    let mut q_lin = vec![0.0; n * m];
    let mut terms = Vec::new();
    for i in 0..n {
        for j in 0..m {
            let d = rng.random_range(0.5..3.0);
            let l = rng.random_range(0.0..0.1) * capacity / n as f64;
            q_mat[i * m * m + j * m + j] = d;
            q_lin[i * m + j] = l;
            terms.push(Term {
                agent: i,
                resource: j,
                coef: d / 2.0,
                power: 2.0,
            });
            if l > 0.0 {
                terms.push(Term {
                    agent: i,
                    resource: j,
                    coef: l,
                    power: 1.0,
                });
            }
        }
    }
    let res: Vec<Resource> = (0..m).map(|j| resource(j, capacity)).collect();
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
    (quad, sep)
}

#[test]
fn diagonal_quadratics_agree_with_the_price_search_at_every_scale() {
    for (k, capacity) in UNITS.into_iter().enumerate() {
        let (quad, sep) = diagonal_pair(50, 2, capacity, 40 + k as u64);
        let fast = optimum::solve(&sep, OptimumMethod::Separable).unwrap();
        let conic = optimum::solve(&quad, OptimumMethod::Clarabel).unwrap();
        let what = format!("diagonal quadratic at capacity {capacity:e}");
        assert!(conic.success(), "{what}: {:?} {:?}", conic.kkt, conic.warning);
        assert_agree(&what, &fast, &conic);
        assert!(fast.prices.iter().all(|&p| p > 0.0), "{what}: {:?}", fast.prices);
    }
}

/// The issue's random instances: 1-3 terms per cell with powers from {1.5, 2, 2.5, 3, 4, 7}
/// and coefficients in [0.1, 5], in 15 % of cells a linear term in [5, 40], capacities
/// U(0.2, 0.6) n.
fn issue_instance(n: usize, m: usize, seed: u64) -> Scenario {
    let powers = [1.5, 2.0, 2.5, 3.0, 4.0, 7.0];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut terms = Vec::new();
    for i in 0..n {
        for j in 0..m {
            for _ in 0..rng.random_range(1..=3) {
                terms.push(Term {
                    agent: i,
                    resource: j,
                    coef: rng.random_range(0.1..5.0),
                    power: powers[rng.random_range(0..powers.len())],
                });
            }
            if rng.random_bool(0.15) {
                terms.push(Term {
                    agent: i,
                    resource: j,
                    coef: rng.random_range(5.0..40.0),
                    power: 1.0,
                });
            }
        }
    }
    let f = SeparablePolynomial::from_terms(n, m, &terms).unwrap();
    let res = (0..m)
        .map(|j| resource(j, n as f64 * rng.random_range(0.2..0.6)))
        .collect();
    Scenario::new(res, Agents::separable(f)).unwrap()
}

#[test]
fn hard_random_instances_are_right_or_flagged() {
    // Seeds 100.. (the retry settings were chosen on seeds 0..20). CI solves two instances
    // of 120 agents (a debug-build conic solve of the issue's 200 takes tens of seconds);
    // `AIMD_EXPLORE=1` solves 40 of the issue's size.
    let explore = std::env::var_os("AIMD_EXPLORE").is_some();
    let (count, n) = if explore { (40, 200) } else { (2, 120) };
    for seed in 100..100 + count {
        let s = issue_instance(n, 3, seed);
        let exact = optimum::solve(&s, OptimumMethod::Separable).unwrap();
        assert!(
            exact.success() && exact.kkt.holds(1e-10),
            "seed {seed}: {:?}",
            exact.kkt
        );
        assert!(
            exact.x.contains(&0.0),
            "seed {seed}: linear terms should price agents out"
        );
        match optimum::solve(&s, OptimumMethod::Clarabel) {
            Ok(c) => {
                let dx = rel_inf(&c.x, &exact.x);
                assert_eq!(c.kkt, kkt_report(&s, &c).unwrap());
                if c.success() {
                    assert!(dx <= 1e-6, "seed {seed}: optimal but x* off by {dx:e}: {:?}", c.kkt);
                } else {
                    let w = c.warning.as_deref().unwrap_or_default();
                    assert!(w.contains("inaccurate") && w.contains("clarabel"), "seed {seed}: {w}");
                }
            }
            Err(e) => assert!(
                matches!(&e, AimdError::Solver { method: "clarabel", .. }) && e.to_string().contains("residuals"),
                "seed {seed}: {e}"
            ),
        }
    }
}

#[test]
fn a_capacity_near_the_limits_of_f64_is_never_reported_optimal_when_wrong() {
    for capacity in [1e-300, 1e300] {
        let s = Scenario::new(
            Resource::paper()
                .into_iter()
                .map(|mut r| {
                    r.capacity = capacity;
                    r
                })
                .collect(),
            Agents::tourist(60, 1).unwrap(),
        )
        .unwrap();
        for method in [OptimumMethod::Separable, OptimumMethod::Clarabel] {
            match optimum::solve(&s, method) {
                Ok(o) => {
                    // Whatever comes back must pass its own certificate.
                    let k = kkt_report(&s, &o).unwrap();
                    assert_eq!(k, o.kkt);
                    assert!(
                        k.holds(SolveOptions::default().inaccurate_tolerance),
                        "{capacity:e} {method:?}: {k:?}"
                    );
                    for j in 0..3 {
                        let sum: f64 = o.x[j * 60..(j + 1) * 60].iter().sum();
                        assert!((sum / capacity - 1.0).abs() < 1e-3, "{capacity:e} {method:?}: {sum:e}");
                    }
                }
                Err(e) => assert!(
                    matches!(e, AimdError::Solver { .. } | AimdError::InvalidInput { .. }),
                    "{e}"
                ),
            }
        }
    }
}

#[test]
fn a_run_refuses_an_optimum_of_another_scenario() {
    let s1 = Arc::new(Scenario::paper(1).unwrap());
    let s2 = Scenario::paper(2).unwrap();
    let other = Arc::new(optimum::solve(&s2, OptimumMethod::Auto).unwrap());
    let own = Arc::new(optimum::solve(&s1, OptimumMethod::Auto).unwrap());
    assert!(own.belongs_to(&s1) && !other.belongs_to(&s1) && other.belongs_to(&s2));
    assert_ne!(own.fingerprint, other.fingerprint);
    let config = RunConfig::new(Algorithm::Deterministic, 50);
    let e = aimd_core::Simulation::new(s1.clone(), config.clone())
        .unwrap()
        .with_optimum(other)
        .run(&mut ())
        .unwrap_err();
    assert!(e.is_input_error(), "{e}");
    assert!(e.to_string().starts_with("optimum = "), "{e}");
    // The same costs with another capacity are another scenario too.
    let mut res = Resource::paper();
    res[1].capacity *= 1.5;
    let wider = Scenario::new(res, s1.agents().clone()).unwrap();
    assert!(!own.belongs_to(&wider));
    // Its own optimum is accepted, and the fingerprint does not depend on the method.
    let r = aimd_core::Simulation::new(s1.clone(), config)
        .unwrap()
        .with_optimum(own.clone())
        .run(&mut ())
        .unwrap();
    assert!(r.optimum.is_some());
    let conic = optimum::solve(&s1, OptimumMethod::Clarabel).unwrap();
    assert_eq!(conic.fingerprint, own.fingerprint);
}

/// Coupled quadratic costs in units `a` times larger (`x' = a x`): `Q / a` and `q` on
/// capacities `a C`, whose optimum is `a x*` at the same prices.
fn quadratic_in_units(s: &Scenario, a: f64) -> Scenario {
    let CostModel::Quadratic(f) = s.agents().cost() else {
        panic!("coupled quadratic costs expected")
    };
    let (n, m) = (f.n_agents(), f.n_resources());
    let q: Vec<f64> = (0..n).flat_map(|i| f.q_matrix(i).iter().map(|v| v / a)).collect();
    let lin: Vec<f64> = (0..n).flat_map(|i| (0..m).map(move |j| f.q_linear(i, j))).collect();
    let res = s
        .resources()
        .iter()
        .enumerate()
        .map(|(j, r)| resource(j, r.capacity * a))
        .collect();
    Scenario::new(res, Agents::quadratic(CoupledQuadratic::new(n, m, q, lin).unwrap())).unwrap()
}

#[test]
fn the_dual_method_agrees_with_clarabel_on_coupled_quadratics() {
    for seed in common::seeds("optimum_dual", 8) {
        let shape = (seed % 8) as usize;
        let (n, m) = (12 + 23 * shape, 1 + shape);
        let s = random_quadratic(n, m, seed);
        let what = format!("quadratic seed {seed} (n = {n}, m = {m})");
        let dual = optimum::solve(&s, OptimumMethod::Dual).unwrap();
        assert_eq!((dual.method, dual.warning.as_deref()), (SolvedBy::Dual, None), "{what}");
        // Exact up to rounding, and the answer carries the certificate kkt_report gives.
        assert_eq!(dual.kkt, kkt_report(&s, &dual).unwrap(), "{what}");
        assert!(dual.success() && dual.kkt.holds(1e-10), "{what}: {:?}", dual.kkt);
        let conic = optimum::solve(&s, OptimumMethod::Clarabel).unwrap();
        assert!(conic.success(), "{what}: {:?}", conic.kkt);
        assert_agree(&what, &dual, &conic);
        // The default for coupled quadratics is the dual method, with the same answer.
        let auto = optimum::solve(&s, OptimumMethod::Auto).unwrap();
        assert_eq!(
            (auto.method, &auto.x, &auto.prices),
            (SolvedBy::Dual, &dual.x, &dual.prices)
        );
    }
}

#[test]
fn the_dual_method_on_diagonal_quadratics_matches_the_price_search_at_every_scale() {
    for (k, capacity) in UNITS.into_iter().enumerate() {
        let (quad, sep) = diagonal_pair(50, 2, capacity, 140 + k as u64);
        let fast = optimum::solve(&sep, OptimumMethod::Separable).unwrap();
        let dual = optimum::solve(&quad, OptimumMethod::Dual).unwrap();
        let what = format!("diagonal quadratic at capacity {capacity:e}");
        assert!(dual.success() && dual.kkt.holds(1e-10), "{what}: {:?}", dual.kkt);
        // Both are exact: they agree to rounding, far below assert_agree's 1e-6.
        assert!(
            rel_inf(&dual.x, &fast.x) <= 1e-12,
            "{what}: {:?} vs {:?}",
            dual.x,
            fast.x
        );
        assert!(rel_inf(&dual.prices, &fast.prices) <= 1e-12, "{what}");
        assert!((dual.objective / fast.objective - 1.0).abs() <= 1e-12, "{what}");
    }
}

#[test]
fn the_dual_method_is_unit_free_on_coupled_quadratics() {
    let base = random_quadratic(60, 3, 7);
    let one = optimum::solve(&base, OptimumMethod::Dual).unwrap();
    for a in UNITS {
        let s = quadratic_in_units(&base, a);
        let what = format!("units x{a:e}");
        let o = optimum::solve(&s, OptimumMethod::Dual).unwrap();
        assert!(o.success() && o.kkt.holds(1e-10), "{what}: {:?}", o.kkt);
        assert!(rel_inf(&back(&o, a).x, &one.x) <= 1e-10, "{what}");
        assert!(
            rel_inf(&o.prices, &one.prices) <= 1e-10,
            "{what}: {:?} vs {:?}",
            o.prices,
            one.prices
        );
    }
}

#[test]
fn the_dual_method_is_independent_of_the_thread_count() {
    // More agents than one parallel chunk, so the partial sums are combined.
    let s = random_quadratic(5000, 3, 11);
    let run = |threads| common::on_threads(threads, || optimum::solve(&s, OptimumMethod::Dual).unwrap());
    let (a, b) = (run(1), run(2));
    assert_eq!(a.x, b.x);
    assert_eq!(a.prices, b.prices);
    assert_eq!(a.objective, b.objective);
    assert_kkt("5000 coupled quadratics", &s, &a, 1e-10);
}

#[test]
fn the_dual_method_prices_agents_out_and_refuses_other_costs() {
    // Two agents, two resources. Agent 1's linear cost 10 on resource 1 is above the
    // price, so it gets nothing there: x_0 = Q_0^-1 (mu - q_0), and agent 1's resource-1
    // entry is 0 with gradient Q_1[1][0] x_10 + 10 >= mu_1.
    let f = CoupledQuadratic::new(
        2,
        2,
        vec![2.0, 1.0, 1.0, 2.0, 1.0, 0.0, 0.0, 1.0],
        vec![0.0, 0.0, 0.0, 10.0],
    )
    .unwrap();
    let s = Scenario::new(vec![resource(0, 3.0), resource(1, 1.0)], Agents::quadratic(f)).unwrap();
    let o = optimum::solve(&s, OptimumMethod::Dual).unwrap();
    // By hand: agent 1 takes x_10 = mu_0 (Q_1 = I, q = 0 there), agent 0 takes all of
    // resource 1: x_01 = 1; agent 0's stationarity 2 x_00 + x_01 = mu_0, x_00 + 2 x_01 = mu_1
    // and x_00 + x_10 = 3: 2 x_00 + 1 = 3 - x_00, x_00 = 2/3, mu_0 = 7/3, mu_1 = 8/3.
    let want_x = [2.0 / 3.0, 7.0 / 3.0, 1.0, 0.0];
    assert!(rel_inf(&o.x, &want_x) <= 1e-15, "{:?}", o.x);
    assert!(rel_inf(&o.prices, &[7.0 / 3.0, 8.0 / 3.0]) <= 1e-15, "{:?}", o.prices);
    assert_eq!(o.x[3], 0.0);
    assert_eq!(o.kkt.active, vec![2, 1]);
    assert!(o.success() && o.kkt.holds(1e-14), "{:?}", o.kkt);
    let e = optimum::solve(&Scenario::paper(1).unwrap(), OptimumMethod::Dual).unwrap_err();
    assert!(matches!(e, AimdError::InvalidParameter { .. }), "{e}");
    assert!(e.to_string().contains("separable costs"), "{e}");
    assert_eq!(OptimumMethod::parse("dual").unwrap(), OptimumMethod::Dual);
}

#[test]
fn a_first_clarabel_attempt_cut_short_is_retried() {
    // The first attempt gets half the iterations clarabel needs, the retries twice as
    // many: the answer is certified optimal and says that it was retried.
    let s = random_quadratic(40, 3, 3);
    let full = optimum::solve(&s, OptimumMethod::Clarabel).unwrap();
    assert!(full.success() && full.warning.is_none(), "{:?}", full.warning);
    let half = u32::try_from(full.iterations / 2 + 1).unwrap();
    assert!(u64::from(half) < full.iterations && u64::from(2 * half) >= full.iterations);
    let options = SolveOptions {
        max_iter: half,
        ..SolveOptions::default()
    };
    let retried = optimum::solve_with(&s, OptimumMethod::Clarabel, &options).unwrap();
    assert!(retried.success(), "{:?}", retried.kkt);
    // The note names the first attempt's status (MaxIterations, or AlmostSolved where
    // clarabel's last iterate was close) and the retry that solved it.
    let w = retried.warning.as_deref().unwrap_or_default();
    let first = w.strip_prefix("clarabel: ").unwrap_or_default();
    assert!(
        (first.starts_with("MaxIterations with the given settings")
            || first.starts_with("AlmostSolved with the given settings"))
            && w.contains(&format!("settings after {half} iterations"))
            && w.contains("; then Solved"),
        "{w}"
    );
    assert_agree("retried", &full, &retried);
    // Without retries the same cut is a failure or an answer flagged inaccurate, never
    // optimal.
    let once = SolveOptions {
        retry: false,
        ..options
    };
    match optimum::solve_with(&s, OptimumMethod::Clarabel, &once) {
        Ok(o) => assert!(
            !o.success() && o.warning.as_deref().is_some_and(|w| w.contains("inaccurate")),
            "{o:?}"
        ),
        Err(e) => assert!(
            matches!(&e, AimdError::Solver { status, .. } if status == "MaxIterations" || status == "AlmostSolved")
                && e.to_string().contains("residuals"),
            "{e}"
        ),
    }
}
