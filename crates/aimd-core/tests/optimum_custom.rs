//! The dual method on custom costs (docs/model.md section 6): costs the engine sees only
//! through their cost and gradient blocks. Compared with the native methods on the same
//! problems written as custom code, and on a non-quadratic coupled cost with an
//! independent KKT check written in this file.

mod common;

use aimd_core::optimum::{self, Optimum, kkt_report};
use aimd_core::{
    Agents, AimdError, Columns, ColumnsMut, Cost, CostModel, CoupledQuadratic, CustomCost, Gradient, OptimumMethod,
    Resource, Scenario, SeparablePolynomial, SolvedBy, Term,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::ops::Range;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

fn resource(j: usize, capacity: f64) -> Resource {
    Resource::new(format!("R{j}"), capacity, 0.01, 0.5, 0.1).unwrap()
}

/// `max_ij |a - b| / max_ij |b|`.
fn rel_inf(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    a.iter().zip(b).fold(0.0f64, |s, (x, y)| s.max((x - y).abs())) / scale
}

/// A native cost hidden behind the custom trait: the engine sees only its blocks. Counts
/// the calls and the smallest gradient block.
struct Hidden {
    inner: CostModel,
    calls: AtomicUsize,
    smallest_gradient_block: AtomicUsize,
}

impl Hidden {
    fn new(inner: CostModel) -> Arc<Self> {
        Arc::new(Self {
            inner,
            calls: AtomicUsize::new(0),
            smallest_gradient_block: AtomicUsize::new(usize::MAX),
        })
    }
}

impl Cost for Hidden {
    fn cost_block(&self, agents: Range<usize>, x: Columns<'_>, out: &mut [f64]) -> aimd_core::Result<()> {
        self.calls.fetch_add(1, Ordering::Relaxed);
        self.inner.cost_block(agents, x, out)
    }
}

impl Gradient for Hidden {
    fn gradient_block(&self, agents: Range<usize>, x: Columns<'_>, out: ColumnsMut<'_>) -> aimd_core::Result<()> {
        self.calls.fetch_add(1, Ordering::Relaxed);
        self.smallest_gradient_block.fetch_min(agents.len(), Ordering::Relaxed);
        self.inner.gradient_block(agents, x, out)
    }
    fn gradient_ratio_at_zero(&self, _agent: usize, _resource: usize, _x: Columns<'_>) -> Option<f64> {
        None
    }
}

impl CustomCost for Hidden {
    fn n_agents(&self) -> usize {
        self.inner.n_agents()
    }
    fn n_resources(&self) -> usize {
        self.inner.n_resources()
    }
}

/// The scenario `s` with its costs hidden behind the custom trait.
fn hidden(s: &Scenario) -> (Scenario, Arc<Hidden>) {
    let h = Hidden::new(s.agents().cost().clone());
    let agents = Agents::custom(h.clone()).unwrap();
    (Scenario::new(s.resources().to_vec(), agents).unwrap(), h)
}

/// Random coupled quadratics `Q_i = L L^T + d I` with linear terms, some large enough to
/// price agents out, on capacities `scale` times an order-one share per agent.
fn random_quadratic(n: usize, m: usize, seed: u64, scale: f64) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut q_mat = vec![0.0; n * m * m];
    let mut q_lin = Vec::with_capacity(n * m);
    for i in 0..n {
        let l: Vec<f64> = (0..m * m).map(|_| rng.random_range(-0.6..0.6)).collect();
        let d = rng.random_range(0.5..2.0);
        for r in 0..m {
            for c in 0..=r {
                let mut v: f64 = (0..m).map(|k| l[r * m + k] * l[c * m + k]).sum();
                if r == c {
                    v += d;
                }
                // In units `scale` times larger: Q / scale.
                q_mat[i * m * m + r * m + c] = v / scale;
                q_mat[i * m * m + c * m + r] = v / scale;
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
    let f = CoupledQuadratic::new(n, m, q_mat, q_lin).unwrap();
    let resources = (0..m)
        .map(|j| resource(j, scale * n as f64 * rng.random_range(0.5..2.0)))
        .collect();
    Scenario::new(resources, Agents::quadratic(f)).unwrap()
}

fn assert_certified(what: &str, s: &Scenario, o: &Optimum, tol: f64) {
    assert_eq!(o.method, SolvedBy::Dual, "{what}");
    assert!(o.success(), "{what}: {:?} ({:?})", o.kkt, o.warning);
    assert!(o.kkt.holds(tol), "{what}: residuals above {tol:e}: {:?}", o.kkt);
    // The answer carries the certificate kkt_report gives.
    assert_eq!(o.kkt, kkt_report(s, o).unwrap(), "{what}");
    assert!(o.x.iter().all(|v| v.is_finite() && *v >= 0.0), "{what}");
}

/// `o` is `want`'s answer: `x*` and the prices to 1e-6 relative.
fn assert_agrees(what: &str, o: &Optimum, want: &Optimum) {
    assert!(
        rel_inf(&o.x, &want.x) <= 1e-6,
        "{what}: x* off by {:e}",
        rel_inf(&o.x, &want.x)
    );
    assert!(
        rel_inf(&o.prices, &want.prices) <= 1e-6,
        "{what}: {:?} vs {:?}",
        o.prices,
        want.prices
    );
}

#[test]
fn a_custom_coupled_quadratic_matches_the_quadratic_methods() {
    for seed in common::seeds("optimum_dual_custom", 6) {
        let shape = (seed % 6) as usize;
        let (n, m) = (10 + 17 * shape, 1 + shape % 4);
        let native = random_quadratic(n, m, seed, 1.0);
        let (custom, h) = hidden(&native);
        let what = format!("quadratic seed {seed} (n = {n}, m = {m})");
        let o = optimum::solve(&custom, OptimumMethod::Auto).unwrap();
        assert_certified(&what, &custom, &o, 1e-9);
        let want = optimum::solve(&native, OptimumMethod::Dual).unwrap();
        assert_agrees(&what, &o, &want);
        assert!((o.objective / want.objective - 1.0).abs() <= 1e-9, "{what}");
        let conic = optimum::solve(&native, OptimumMethod::Clarabel).unwrap();
        assert!(
            rel_inf(&o.x, &conic.x) <= 1e-6,
            "{what}: clarabel {:e}",
            rel_inf(&o.x, &conic.x)
        );
        // Every gradient call took the whole population in one block, and iterations
        // counts the calls of the solve (the certificate's come on top).
        assert_eq!(h.smallest_gradient_block.load(Ordering::Relaxed), n, "{what}");
        let calls = h.calls.load(Ordering::Relaxed) as u64;
        assert!(
            o.iterations > 0 && o.iterations < calls && calls < 1000,
            "{what}: {calls} calls"
        );
        // Explicitly asked for, the same method.
        let dual = optimum::solve(&custom, OptimumMethod::Dual).unwrap();
        assert_eq!((&dual.x, &dual.prices), (&o.x, &o.prices), "{what}");
    }
}

/// The hard family: per agent and resource 1-3 terms with powers from {1.5, 2,
/// 2.5, 3, 4, 7} and coefficients in [0.1, 5], and in 15% of the cells a linear term in
/// [5, 40], so that some agents get nothing.
fn hard_terms(rng: &mut ChaCha8Rng, n: usize, m: usize) -> Vec<Term> {
    let powers = [1.5, 2.0, 2.5, 3.0, 4.0, 7.0];
    let mut terms = Vec::new();
    for i in 0..n {
        for j in 0..m {
            for _ in 0..rng.random_range(1..=3) {
                let power = powers[rng.random_range(0..powers.len())];
                let coef = rng.random_range(0.1..5.0);
                terms.push(Term {
                    agent: i,
                    resource: j,
                    coef,
                    power,
                });
            }
            if rng.random_bool(0.15) {
                let coef = rng.random_range(5.0..40.0);
                terms.push(Term {
                    agent: i,
                    resource: j,
                    coef,
                    power: 1.0,
                });
            }
        }
    }
    terms
}

/// Draw `seed` of the hard family at the size (`n = 200`, `m = 3`), capacities
/// `U(0.2, 0.6) n` times a scale `10^k`, `k` uniform in `-9..=9`, in its native separable
/// form, and the scale.
fn hard_draw(seed: u64) -> (Scenario, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (n, m) = (200, 3);
    let terms = hard_terms(&mut rng, n, m);
    let f = SeparablePolynomial::from_terms(n, m, &terms).unwrap();
    let scale = 10f64.powi(rng.random_range(-9..10));
    let res = (0..m)
        .map(|j| resource(j, scale * n as f64 * rng.random_range(0.2..0.6)))
        .collect();
    (Scenario::new(res, Agents::separable(f)).unwrap(), scale)
}

/// Draw `seed` of the hard family hidden behind the custom trait, solved by the dual
/// method, against the exact separable price search: `Err` with the reason if the answer
/// is not certified to `1e-9` or not within `1e-6` of the exact one in `x*` and prices.
fn hard_draw_agrees(seed: u64) -> Result<(), String> {
    let (native, scale) = hard_draw(seed);
    let (custom, _) = hidden(&native);
    let want = optimum::solve(&native, OptimumMethod::Separable).map_err(|e| e.to_string())?;
    let o = optimum::solve(&custom, OptimumMethod::Auto).map_err(|e| format!("scale {scale:e}: {e}"))?;
    let (dx, dp) = (rel_inf(&o.x, &want.x), rel_inf(&o.prices, &want.prices));
    if o.method != SolvedBy::Dual || !o.kkt.holds(1e-9) || dx > 1e-6 || dp > 1e-6 {
        return Err(format!(
            "scale {scale:e}: x* off by {dx:e}, prices by {dp:e}, {:?}",
            o.kkt
        ));
    }
    Ok(())
}

#[test]
fn a_custom_separable_polynomial_matches_the_price_search() {
    // The hard family in small.
    for seed in 0..4u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(100 + seed);
        let (n, m) = (40 + 20 * seed as usize, 1 + seed as usize % 3);
        let terms = hard_terms(&mut rng, n, m);
        let f = SeparablePolynomial::from_terms(n, m, &terms).unwrap();
        let res = (0..m)
            .map(|j| resource(j, n as f64 * rng.random_range(0.2..0.6)))
            .collect();
        let native = Scenario::new(res, Agents::separable(f)).unwrap();
        let (custom, _) = hidden(&native);
        let what = format!("separable seed {seed} (n = {n}, m = {m})");
        let o = optimum::solve(&custom, OptimumMethod::Auto).unwrap();
        assert_certified(&what, &custom, &o, 1e-8);
        let want = optimum::solve(&native, OptimumMethod::Separable).unwrap();
        assert_agrees(&what, &o, &want);
        assert!((o.objective / want.objective - 1.0).abs() <= 1e-9, "{what}");
        // Some agents are priced out, exactly.
        let zeros = want.x.iter().filter(|&&v| v == 0.0).count();
        assert!(zeros > 0, "{what}: the instance should leave some agents without");
        assert_eq!(o.x.iter().filter(|&&v| v == 0.0).count(), zeros, "{what}");
    }
}

#[test]
fn a_custom_quadratic_is_solved_in_any_units() {
    for (k, scale) in [1e-6, 1e-3, 1.0, 1e3, 1e6].into_iter().enumerate() {
        let native = random_quadratic(60, 3, 40 + k as u64, scale);
        let (custom, _) = hidden(&native);
        let what = format!("capacity scale {scale:e}");
        let o = optimum::solve(&custom, OptimumMethod::Auto).unwrap();
        assert_certified(&what, &custom, &o, 1e-9);
        let want = optimum::solve(&native, OptimumMethod::Dual).unwrap();
        assert_agrees(&what, &o, &want);
    }
}

#[test]
fn the_hard_family_is_solved_at_extreme_capacity_scales() {
    // Draws of the hold-out set (seeds 31000..31060, which played no part in choosing the
    // method's settings) at capacity scales 1e-9, 1e-3, 1e7 and 1e9, each of which ended
    // in an uncertified answer before the power and log-space steps.
    for (seed, scale) in [(31005, 1e-9), (31013, 1e-3), (31020, 1e7), (31022, 1e9)] {
        assert_eq!(hard_draw(seed).1, scale, "draw {seed}: the family's generator changed");
        if let Err(e) = hard_draw_agrees(seed) {
            panic!("hard draw {seed}: {e}");
        }
    }
}

#[test]
fn explore_the_hard_family_and_coupled_quartics_at_every_scale() {
    // AIMD_EXPLORE=1 only: the two seeded sets of 60 draws of the hard family (9000.. chose
    // the settings, 31000.. is the hold-out) and two sets of 40 coupled quartics at
    // capacities 1e-3 .. 1e3 times their natural scale (7000.., 41000..). Every answer must
    // certify and, for the hard family, match the separable price search.
    if !common::explore() {
        return;
    }
    let mut failures = Vec::new();
    for base in [9000u64, 31000] {
        for seed in base..base + 60 {
            if let Err(e) = hard_draw_agrees(seed) {
                failures.push(format!("hard draw {seed}: {e}"));
            }
        }
    }
    for base in [7000u64, 41000] {
        for k in 0..40u64 {
            let (n, m) = (50 + 7 * k as usize, 1 + k as usize % 4);
            let caps: Vec<f64> = (0..m)
                .map(|j| n as f64 * (0.1 + 0.5 * j as f64) * 10f64.powi((k % 7) as i32 - 3))
                .collect();
            let s = quartic_scenario(Quartic::random(n, m, base + k), &caps);
            match optimum::solve(&s, OptimumMethod::Auto) {
                Ok(o) if o.kkt.holds(1e-9) => {}
                Ok(o) => failures.push(format!("quartic {}: {:?}", base + k, o.kkt)),
                Err(e) => failures.push(format!("quartic {}: {e}", base + k)),
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// `f_i(x) = (a_i . x)^2 + sum_j (b_ij x_j^4 + c_ij x_j)`: coupled, not quadratic, with a
/// zero Hessian at `x = 0` along every direction orthogonal to `a_i`.
struct Quartic {
    n: usize,
    m: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    /// Agent whose cost and gradient are NaN where `x_0 > nan_above`, if any.
    nan: Option<(usize, f64)>,
}

impl Quartic {
    fn random(n: usize, m: usize, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let a = (0..n * m).map(|_| rng.random_range(0.1..1.0)).collect();
        let b = (0..n * m).map(|_| rng.random_range(0.2..2.0)).collect();
        let c = (0..n * m)
            .map(|_| {
                if rng.random_bool(0.1) {
                    rng.random_range(5.0..15.0)
                } else {
                    rng.random_range(0.0..0.5)
                }
            })
            .collect();
        Self {
            n,
            m,
            a,
            b,
            c,
            nan: None,
        }
    }
    fn ax(&self, i: usize, x: &[f64]) -> f64 {
        (0..self.m).map(|j| self.a[i * self.m + j] * x[j]).sum()
    }
    /// The test's own gradient of agent `i` at `x`, written apart from the trait's.
    fn grad(&self, i: usize, x: &[f64]) -> Vec<f64> {
        let s = self.ax(i, x);
        (0..self.m)
            .map(|j| {
                let k = i * self.m + j;
                2.0 * self.a[k] * s + 4.0 * self.b[k] * x[j].powi(3) + self.c[k]
            })
            .collect()
    }
    fn cost(&self, i: usize, x: &[f64]) -> f64 {
        let s = self.ax(i, x);
        s * s
            + (0..self.m)
                .map(|j| self.b[i * self.m + j] * x[j].powi(4) + self.c[i * self.m + j] * x[j])
                .sum::<f64>()
    }
    fn poisoned(&self, i: usize, x: &[f64]) -> bool {
        self.nan.is_some_and(|(agent, above)| agent == i && x[0] > above)
    }
}

fn row(x: Columns<'_>, r: usize) -> Vec<f64> {
    (0..x.n_columns()).map(|j| x.get(r, j)).collect()
}

impl Cost for Quartic {
    fn cost_block(&self, agents: Range<usize>, x: Columns<'_>, out: &mut [f64]) -> aimd_core::Result<()> {
        for (r, i) in agents.enumerate() {
            let p = row(x, r);
            out[r] = if self.poisoned(i, &p) {
                f64::NAN
            } else {
                self.cost(i, &p)
            };
        }
        Ok(())
    }
}

impl Gradient for Quartic {
    fn gradient_block(&self, agents: Range<usize>, x: Columns<'_>, mut out: ColumnsMut<'_>) -> aimd_core::Result<()> {
        for (r, i) in agents.enumerate() {
            let p = row(x, r);
            let s = self.ax(i, &p);
            for j in 0..self.m {
                let k = i * self.m + j;
                let v = p[j] * p[j] * p[j] * self.b[k] * 4.0 + s * self.a[k] * 2.0 + self.c[k];
                out.set(r, j, if self.poisoned(i, &p) { f64::NAN } else { v });
            }
        }
        Ok(())
    }
    fn gradient_ratio_at_zero(&self, _agent: usize, _resource: usize, _x: Columns<'_>) -> Option<f64> {
        None
    }
}

impl CustomCost for Quartic {
    fn n_agents(&self) -> usize {
        self.n
    }
    fn n_resources(&self) -> usize {
        self.m
    }
}

fn quartic_scenario(f: Quartic, caps: &[f64]) -> Scenario {
    let res = caps.iter().enumerate().map(|(j, &c)| resource(j, c)).collect();
    Scenario::new(res, Agents::custom(Arc::new(f)).unwrap()).unwrap()
}

#[test]
fn a_coupled_quartic_satisfies_an_independent_kkt_check() {
    for seed in 0..4u64 {
        let (n, m) = (30 + 25 * seed as usize, 2 + seed as usize % 2);
        let f = Quartic::random(n, m, 200 + seed);
        let check = Quartic::random(n, m, 200 + seed);
        let caps: Vec<f64> = (0..m).map(|j| n as f64 * (0.4 + 0.3 * j as f64)).collect();
        let s = quartic_scenario(f, &caps);
        let what = format!("quartic seed {seed} (n = {n}, m = {m})");
        let o = optimum::solve(&s, OptimumMethod::Auto).unwrap();
        assert_certified(&what, &s, &o, 1e-9);
        // The KKT conditions by this file's own gradient: for a convex cost they prove
        // optimality. Active entries at the price, inactive ones at or above it.
        let mut zeros = 0;
        for i in 0..n {
            let x: Vec<f64> = (0..m).map(|j| o.x[j * n + i]).collect();
            let g = check.grad(i, &x);
            for j in 0..m {
                let dev = (g[j] - o.prices[j]) / o.prices[j].abs();
                if x[j] > 0.0 {
                    assert!(
                        dev.abs() <= 1e-9,
                        "{what}: agent {i} resource {j}: gradient {} price {}",
                        g[j],
                        o.prices[j]
                    );
                } else {
                    zeros += 1;
                    assert!(
                        dev >= -1e-9,
                        "{what}: agent {i} resource {j} gets nothing below the price"
                    );
                }
            }
        }
        assert!(zeros > 0, "{what}: the linear terms should price some agents out");
        for (j, cap) in caps.iter().enumerate() {
            let total: f64 = o.x[j * n..(j + 1) * n].iter().sum();
            assert!(
                (total / cap - 1.0).abs() <= 1e-12,
                "{what}: resource {j} sums to {total}"
            );
        }
        // And no feasible move of a little of a resource between two agents lowers the
        // objective computed by this file's own cost.
        let objective: f64 = (0..n)
            .map(|i| check.cost(i, &(0..m).map(|j| o.x[j * n + i]).collect::<Vec<_>>()))
            .sum();
        assert!((objective / o.objective - 1.0).abs() <= 1e-12, "{what}");
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for _ in 0..200 {
            let (i, k, j) = (rng.random_range(0..n), rng.random_range(0..n), rng.random_range(0..m));
            let eps = 1e-4 * caps[j] / n as f64;
            if i == k || o.x[j * n + i] < eps {
                continue;
            }
            let mut y = o.x.clone();
            y[j * n + i] -= eps;
            y[j * n + k] += eps;
            let moved: f64 = (0..n)
                .map(|a| check.cost(a, &(0..m).map(|r| y[r * n + a]).collect::<Vec<_>>()))
                .sum();
            assert!(
                moved >= objective * (1.0 - 1e-13),
                "{what}: moving {eps} of {j} from {i} to {k} helps"
            );
        }
    }
}

#[test]
fn a_coupled_quartic_is_solved_in_any_units() {
    // Capacities from 1e-3 to 1e3 times the quartic's natural scale: its terms weigh
    // differently at each (no rescaling), and every answer must still certify.
    for (k, scale) in [1e-3, 1.0, 1e3].into_iter().enumerate() {
        let (n, m) = (60, 3);
        let f = Quartic::random(n, m, 300 + k as u64);
        let caps: Vec<f64> = (0..m).map(|j| scale * n as f64 * (0.3 + 0.4 * j as f64)).collect();
        let s = quartic_scenario(f, &caps);
        let o = optimum::solve(&s, OptimumMethod::Auto).unwrap();
        assert_certified(&format!("quartic at scale {scale:e}"), &s, &o, 1e-9);
    }
}

#[test]
fn the_dual_method_on_custom_costs_is_independent_of_the_thread_count() {
    // More agents than one parallel chunk, so partial sums are combined.
    let native = random_quadratic(2500, 3, 5, 1.0);
    let (s, _) = hidden(&native);
    let run = |threads| common::on_threads(threads, || optimum::solve(&s, OptimumMethod::Dual).unwrap());
    let (a, b) = (run(1), run(2));
    assert_eq!((&a.x, &a.prices, a.objective), (&b.x, &b.prices, b.objective));
    assert_certified("2500 custom quadratics", &s, &a, 1e-9);
}

#[test]
fn a_non_finite_custom_cost_is_an_error_naming_the_agent() {
    let (n, m) = (20, 2);
    // Agent 7's cost is NaN wherever it gets more than a fifth of its equal share of
    // resource 0, which the optimum's search is sure to try.
    let mut f = Quartic::random(n, m, 9);
    f.nan = Some((7, 0.2));
    let s = quartic_scenario(f, &[n as f64, n as f64]);
    let e = optimum::solve(&s, OptimumMethod::Auto).unwrap_err();
    let text = e.to_string();
    assert!(matches!(e, AimdError::Solver { .. }), "{text}");
    assert!(text.contains("of agent 7 at x = ["), "{text}");
    assert!(text.contains("is NaN"), "{text}");
}

#[test]
fn custom_costs_refuse_the_conic_and_separable_methods() {
    let native = random_quadratic(5, 2, 1, 1.0);
    let (s, _) = hidden(&native);
    let e = optimum::solve(&s, OptimumMethod::Clarabel).unwrap_err();
    assert!(e.is_input_error(), "{e}");
    assert!(
        e.to_string().contains("no conic form") && e.to_string().contains("\"dual\""),
        "{e}"
    );
    let e = optimum::solve(&s, OptimumMethod::Separable).unwrap_err();
    assert!(matches!(e, AimdError::InvalidParameter { .. }), "{e}");
    assert!(e.to_string().contains("\"auto\" or \"dual\" for custom costs"), "{e}");
}
