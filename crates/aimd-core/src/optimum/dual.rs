//! The dual decomposition ("price") method for costs that couple an agent's resources
//! (docs/model.md section 6).
//!
//! The capacity rows `sum_i x_ij = C_j` are the only coupling between agents, so their
//! Lagrangian dual separates over agents: for prices `mu` every agent solves its own
//! `m`-variable problem `x_i(mu) = argmin_{x >= 0} f_i(x) - mu^T x`, and the dual function
//! `D(mu) = sum_i (f_i(x_i(mu)) - mu^T x_i(mu)) + mu^T C` is concave with gradient
//! `C - sum_i x_i(mu)`. The prices are found by Newton's method on `D`: where every agent's
//! set of positive entries `P_i` stays put, `x_i` is affine in `mu` with Jacobian
//! `E_P Q_PP^{-1} E_P^T`, so the Newton system is `(sum_i E_P Q_PP^{-1} E_P^T) dmu = C -
//! sum_i x_i(mu)`; for quadratics one Newton step is exact once the sets are right. A
//! backtracking line search on `D` (Armijo) makes it converge from any start; the start is
//! the price of the costs' diagonal, which ignores the coupling.
//!
//! Each agent's problem `min 0.5 x^T Q x + (q - mu)^T x`, `x >= 0` is solved by the
//! Lawson-Hanson active-set method (finite, exact up to rounding), warm-started from the
//! agent's previous answer. Every pass over the agents is `O(n m^3)` and runs on rayon in
//! fixed chunks whose partial sums are added in chunk order, so the answer does not depend
//! on the number of threads. The price search (`price_search`) is shared with the custom
//! costs' dual method (`dual_custom.rs`), which solves each agent's problem by Newton steps
//! on its cost and gradient instead.

use super::Candidate;
use crate::cost::CoupledQuadratic;
use crate::error::{AimdError, Result};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

/// Agents per parallel work item (fixed, so reductions do not depend on the thread count).
pub(super) const CHUNK: usize = 1024;
/// The search stops when `|sum_i x_ij - C_j| <= DEMAND_TOL * C_j` for every `j`.
const DEMAND_TOL: f64 = 1e-14;
/// A capacity residual at which a stalled search is at rounding level (no note).
const ROUNDING_RESIDUAL: f64 = 1e-12;
/// Newton steps before the search stops and lets the certificate judge.
const MAX_OUTER: u32 = 100;
/// Halvings of one Newton step before the search gives up improving.
const MAX_HALVINGS: u32 = 60;
/// Armijo's sufficient-increase fraction.
pub(super) const ARMIJO: f64 = 1e-4;

pub(super) fn failure(detail: String) -> AimdError {
    AimdError::Solver {
        method: "dual",
        status: "NoConvergence".into(),
        detail,
    }
}

/// Scratch space of one agent's problem.
pub(super) struct Scratch {
    m: usize,
    free: Vec<bool>,
    idx: Vec<usize>,
    /// Cholesky factor of `Q_PP` (row-major `k x k`, lower triangle).
    l: Vec<f64>,
    z: Vec<f64>,
    y: Vec<f64>,
}

impl Scratch {
    pub(super) fn new(m: usize) -> Self {
        Self {
            m,
            free: vec![false; m],
            idx: Vec::with_capacity(m),
            l: vec![0.0; m * m],
            z: vec![0.0; m],
            y: vec![0.0; m],
        }
    }

    /// Factors `Q_PP` for the current free set into `l`; false if it is not positive
    /// definite (impossible for the SPD `Q` the family accepts, short of rounding).
    fn factor(&mut self, q: &[f64]) -> bool {
        let (m, k) = (self.m, self.idx.len());
        for a in 0..k {
            for b in 0..=a {
                let mut s = q[self.idx[a] * m + self.idx[b]];
                for t in 0..b {
                    s -= self.l[a * m + t] * self.l[b * m + t];
                }
                if a == b {
                    if s.is_nan() || s <= 0.0 {
                        return false;
                    }
                    self.l[a * m + a] = s.sqrt();
                } else {
                    self.l[a * m + b] = s / self.l[b * m + b];
                }
            }
        }
        true
    }

    /// Solves `Q_PP v = rhs` (first `k` entries of `rhs`) in place with the factor.
    fn solve_in_place(&self, rhs: &mut [f64]) {
        let (m, k) = (self.m, self.idx.len());
        for a in 0..k {
            let row = &self.l[a * m..a * m + a];
            let s = rhs[a] - row.iter().zip(&rhs[..a]).map(|(l, r)| l * r).sum::<f64>();
            rhs[a] = s / self.l[a * m + a];
        }
        for a in (0..k).rev() {
            let s = rhs[a] - (a + 1..k).map(|t| self.l[t * m + a] * rhs[t]).sum::<f64>();
            rhs[a] = s / self.l[a * m + a];
        }
    }

    fn collect_free(&mut self) {
        self.idx.clear();
        for j in 0..self.m {
            if self.free[j] {
                self.idx.push(j);
            }
        }
    }
}

/// One agent's `argmin_{x >= 0} 0.5 x^T Q x + c^T x` by Lawson-Hanson, warm-started from
/// `x` (feasible on entry, the answer on exit). Leaves the factor of the final `Q_PP` in
/// `s`. Errors only on a bug, a `Q_PP` that is not positive definite, or non-finite
/// arithmetic.
pub(super) fn agent_qp(q: &[f64], c: &[f64], x: &mut [f64], s: &mut Scratch) -> std::result::Result<(), ()> {
    let m = s.m;
    for (free, xj) in s.free.iter_mut().zip(x.iter_mut()) {
        *free = *xj > 0.0;
        if !*free {
            *xj = 0.0;
        }
    }
    let mut budget = 8 * m + 16;
    let mut just_added: Option<usize> = None;
    loop {
        if optimise_free_set(q, c, x, s, &mut budget, &mut just_added)? {
            return Ok(());
        }
        match entering(q, c, x, s)? {
            None => return Ok(()),
            Some(j) => {
                s.free[j] = true;
                just_added = Some(j);
            }
        }
    }
}

/// The inner loop of Lawson-Hanson: the optimum on the free set, moving toward it as far
/// as feasibility allows and binding the entries that hit zero. `Ok(true)` when the entry
/// just freed came straight back (the search is over), `Ok(false)` when the free set's
/// optimum is feasible.
fn optimise_free_set(
    q: &[f64],
    c: &[f64],
    x: &mut [f64],
    s: &mut Scratch,
    budget: &mut usize,
    just_added: &mut Option<usize>,
) -> std::result::Result<bool, ()> {
    loop {
        *budget = budget.checked_sub(1).ok_or(())?;
        s.collect_free();
        let k = s.idx.len();
        if k == 0 {
            return Ok(false);
        }
        if !s.factor(q) {
            return Err(());
        }
        for a in 0..k {
            s.z[a] = -c[s.idx[a]];
        }
        let mut z = std::mem::take(&mut s.z);
        s.solve_in_place(&mut z[..k]);
        s.z = z;
        if s.z[..k].iter().all(|&v| v > 0.0) {
            for a in 0..k {
                x[s.idx[a]] = s.z[a];
            }
            return Ok(false);
        }
        // The entry just freed came back non-positive: its reduced gradient was
        // rounding. Bind it again and stop.
        if let Some(j) = just_added.take()
            && let Some(a) = s.idx.iter().position(|&v| v == j)
            && s.z[a] <= 0.0
            && x[j] == 0.0
        {
            s.free[j] = false;
            s.collect_free();
            if !s.idx.is_empty() && !s.factor(q) {
                return Err(());
            }
            return Ok(true);
        }
        step_to_boundary(x, s);
    }
}

/// Moves the free entries of `x` toward the free set's optimum `s.z` as far as `x >= 0`
/// allows, binding the entries that reach zero.
fn step_to_boundary(x: &mut [f64], s: &mut Scratch) {
    let k = s.idx.len();
    let mut alpha = f64::INFINITY;
    for a in 0..k {
        let (xv, zv) = (x[s.idx[a]], s.z[a]);
        if zv <= 0.0 {
            alpha = alpha.min(xv / (xv - zv));
        }
    }
    for a in 0..k {
        let j = s.idx[a];
        let (xv, zv) = (x[j], s.z[a]);
        let nx = xv + alpha * (zv - xv);
        if zv <= 0.0 && xv / (xv - zv) <= alpha || nx <= 0.0 {
            x[j] = 0.0;
            s.free[j] = false;
        } else {
            x[j] = nx;
        }
    }
}

/// The bound entry whose reduced gradient most wants to grow, if any.
fn entering(q: &[f64], c: &[f64], x: &[f64], s: &Scratch) -> std::result::Result<Option<usize>, ()> {
    let m = s.m;
    let mut best: Option<(usize, f64)> = None;
    for j in 0..m {
        if s.free[j] {
            continue;
        }
        let mut g = c[j];
        let mut scale = c[j].abs();
        for k in 0..m {
            let t = q[j * m + k] * x[k];
            g += t;
            scale += t.abs();
        }
        if !g.is_finite() {
            return Err(());
        }
        if -g > 1e-14 * scale && best.is_none_or(|(_, b)| -g > b) {
            best = Some((j, -g));
        }
    }
    Ok(best.map(|(j, _)| j))
}

/// What one pass over the agents at prices `mu` gives.
#[derive(Debug, Clone)]
pub(super) struct Pass {
    /// `sum_i x_ij(mu)`.
    pub total: Vec<f64>,
    /// `sum_i E_P Q_PP^{-1} E_P^T`, row-major `m x m`.
    pub jac: Vec<f64>,
    /// `sum_i f_i(x_i) - mu^T x_i`.
    pub inner: f64,
    /// Per resource, the demand response if every agent were active on it alone
    /// (`sum_i 1 / Q_i,jj`): the step used for a resource nobody is active on yet, where
    /// the Jacobian is singular.
    pub fill: Vec<f64>,
}

impl Pass {
    pub(super) fn zero(m: usize) -> Self {
        Self {
            total: vec![0.0; m],
            jac: vec![0.0; m * m],
            inner: 0.0,
            fill: vec![0.0; m],
        }
    }
    /// The chunks' partials added in chunk order (which makes the sums the same on any
    /// number of threads), or the first agent, in that order, whose own problem failed.
    pub(super) fn sum_in_order(
        parts: Vec<std::result::Result<Self, usize>>,
        m: usize,
    ) -> std::result::Result<Self, usize> {
        parts.into_iter().try_fold(Self::zero(m), |total, p| Ok(total.add(&p?)))
    }
    pub(super) fn add(mut self, o: &Self) -> Self {
        self.total.iter_mut().zip(&o.total).for_each(|(a, b)| *a += b);
        self.jac.iter_mut().zip(&o.jac).for_each(|(a, b)| *a += b);
        self.fill.iter_mut().zip(&o.fill).for_each(|(a, b)| *a += b);
        self.inner += o.inner;
        self
    }
    /// `D(mu)`.
    fn dual(&self, mu: &[f64], caps: &[f64]) -> f64 {
        self.inner + mu.iter().zip(caps).map(|(a, b)| a * b).sum::<f64>()
    }
    /// `max_j |sum_i x_ij - C_j| / C_j`.
    pub(super) fn residual(&self, caps: &[f64]) -> f64 {
        self.total
            .iter()
            .zip(caps)
            .map(|(t, c)| (t - c).abs() / c)
            .fold(0.0, f64::max)
    }
}

/// Adds `E_P Q_PP^{-1} E_P^T` (the inverse of the factor in `s`, column by column) to the
/// row-major `m x m` Jacobian `jac`.
pub(super) fn add_inverse(s: &mut Scratch, jac: &mut [f64]) {
    let (m, k) = (s.m, s.idx.len());
    for a in 0..k {
        s.y[..k].fill(0.0);
        s.y[a] = 1.0;
        let mut y = std::mem::take(&mut s.y);
        s.solve_in_place(&mut y[..k]);
        for (&row, &v) in s.idx.iter().zip(&y[..k]) {
            jac[row * m + s.idx[a]] += v;
        }
        s.y = y;
    }
}

/// Every agent's answer at `mu` into `xr` (agent-major `n x m`, also the warm start).
fn pass(costs: &CoupledQuadratic, mu: &[f64], xr: &mut [f64]) -> Result<Pass> {
    let m = costs.n_resources();
    let parts: Vec<std::result::Result<Pass, usize>> = xr
        .par_chunks_mut(CHUNK * m)
        .enumerate()
        .map(|(b, xs)| {
            let mut s = Scratch::new(m);
            let mut c = vec![0.0; m];
            let mut part = Pass::zero(m);
            for (r, x) in xs.chunks_mut(m).enumerate() {
                let i = b * CHUNK + r;
                let q = costs.q_matrix(i);
                for j in 0..m {
                    c[j] = costs.q_linear(i, j) - mu[j];
                }
                agent_qp(q, &c, x, &mut s).map_err(|()| i)?;
                let mut h = 0.0;
                for j in 0..m {
                    part.total[j] += x[j];
                    let qx: f64 = (0..m).map(|k| q[j * m + k] * x[k]).sum();
                    h += x[j] * (0.5 * qx + c[j]);
                }
                part.inner += h;
                add_inverse(&mut s, &mut part.jac);
            }
            Ok(part)
        })
        .collect();
    let total = Pass::sum_in_order(parts, m).map_err(|i| {
        failure(format!(
            "agent {i}'s own problem at prices {mu:?} did not solve (its active-set method met \
             non-finite values or ran out of its iteration budget)"
        ))
    })?;
    if !(total.inner.is_finite() && total.total.iter().all(|v| v.is_finite())) {
        return Err(failure(format!("the agents' demands at prices {mu:?} are not finite")));
    }
    Ok(total)
}

/// The price of resource `j` for the diagonal of the costs (the coupling ignored): the
/// `mu` with `sum_i max(0, (mu - q_ij) / Q_i,jj) = C_j`, by Newton from above (the sum is
/// convex, increasing and piecewise linear, so the iteration is monotone and finite).
fn diagonal_price(costs: &CoupledQuadratic, j: usize, capacity: f64) -> f64 {
    let (n, m) = (costs.n_agents(), costs.n_resources());
    let diag = |i: usize| costs.q_matrix(i)[j * m + j];
    let inv: f64 = (0..n).map(|i| 1.0 / diag(i)).sum();
    let qmax = (0..n).map(|i| costs.q_linear(i, j)).fold(f64::NEG_INFINITY, f64::max);
    let mut mu = qmax + capacity / inv;
    for _ in 0..100 {
        let (mut f, mut df) = (0.0, 0.0);
        for i in 0..n {
            let d = mu - costs.q_linear(i, j);
            if d > 0.0 {
                f += d / diag(i);
                df += 1.0 / diag(i);
            }
        }
        if df <= 0.0 || f - capacity <= 1e-15 * capacity {
            break;
        }
        let next = mu - (f - capacity) / df;
        if next.is_nan() || next >= mu {
            break;
        }
        mu = next;
    }
    mu
}

/// When the price search stops.
pub(super) struct Limits {
    /// Stop when `|sum_i x_ij - C_j| <= demand_tol * C_j` for every `j`.
    pub demand_tol: f64,
    /// A capacity residual at which a stalled search is at rounding level (no note).
    pub rounding_residual: f64,
    /// Newton steps before the search stops and lets the certificate judge.
    pub max_outer: u32,
    /// Halvings of one Newton step before the search gives up improving.
    pub max_halvings: u32,
    /// Whether to step in log space where every price and total demand is positive
    /// ([`Direction::at`]).
    pub log_prices: bool,
}

/// The limits for coupled quadratics, whose agents' problems are solved exactly.
const QUADRATIC_LIMITS: Limits = Limits {
    demand_tol: DEMAND_TOL,
    rounding_residual: ROUNDING_RESIDUAL,
    max_outer: MAX_OUTER,
    max_halvings: MAX_HALVINGS,
    log_prices: false,
};

/// The Newton direction on the prices at `cur` for the right-hand side `rhs` (the residual
/// `C - sum_i x_i`, or its log-space form): the solution `dmu` of `J dmu = rhs` (a resource
/// nobody is active on gets `fill` on the Jacobian's diagonal; a Jacobian that is not
/// positive definite falls back to its diagonal).
fn newton_direction(cur: &Pass, rhs: &[f64]) -> Vec<f64> {
    let m = rhs.len();
    let fill = &cur.fill;
    let mut jac = DMatrix::from_row_slice(m, m, &cur.jac);
    for j in 0..m {
        if jac[(j, j)] <= 1e-12 * fill[j] {
            jac[(j, j)] += fill[j];
        }
    }
    match jac.clone().cholesky() {
        Some(ch) => ch.solve(&DVector::from_column_slice(rhs)).iter().copied().collect(),
        None => (0..m).map(|j| rhs[j] / jac[(j, j)].max(fill[j])).collect(),
    }
}

/// A step of the price search: `mu + t dmu`, or in log space `mu exp(t dmu / mu)`.
struct Direction {
    dmu: Vec<f64>,
    log: bool,
}

impl Direction {
    /// The step at `mu` (capacities `caps`, residual `r = C - sum_i x_i`): in log space where
    /// the limits ask for it and every price and every total demand is positive, else plain.
    /// The log-space step solves `J (dmu) = D ln(C / D)` (per resource, `D = sum_i x_ij`):
    /// where the total demand behaves like a power of the price, `D = a mu^e`, its step
    /// `mu exp(dmu / mu) = mu (C / D)^(1 / e)` is exact, where a Newton step from below on a
    /// demand as flat as `mu^(1/6)` (a cost `x^7`) closes only about a sixth of the gap
    /// `ln(C / D)` per step; near the answer `D ln(C / D)` is `C - D` to second order, so it is Newton's
    /// step there. The dual's slope along `mu exp(t dmu / mu)` at `t = 0` is `r . dmu`, as
    /// along a straight step; a log-space step without ascent falls back to the plain one.
    fn at(cur: &Pass, mu: &[f64], caps: &[f64], r: &[f64], limits: &Limits) -> Self {
        let log = limits.log_prices && mu.iter().all(|&v| v > 0.0) && cur.total.iter().all(|&d| d > 0.0);
        if log {
            let rhs: Vec<f64> = cur.total.iter().zip(caps).map(|(d, c)| d * (c / d).ln()).collect();
            let dmu = newton_direction(cur, &rhs);
            if r.iter().zip(&dmu).map(|(a, b)| a * b).sum::<f64>() > 0.0 {
                return Self { dmu, log };
            }
        }
        Self {
            dmu: newton_direction(cur, r),
            log: false,
        }
    }

    /// Whether a log-space step leaves a resource that had demand without any: its price
    /// fell below every agent's marginal cost at zero, never the answer, and from there
    /// only the slow `fill` step would bring it back; the step is shortened instead.
    fn empties(&self, cur: &Pass, trial: &Pass) -> bool {
        self.log && cur.total.iter().zip(&trial.total).any(|(&a, &b)| a > 0.0 && b <= 0.0)
    }

    /// The prices at step length `t` from `mu`.
    fn trial(&self, mu: &[f64], t: f64) -> Vec<f64> {
        mu.iter()
            .zip(&self.dmu)
            .map(|(a, b)| {
                if self.log {
                    // At most a factor e^600 in one step (the line search shortens it).
                    a * (t * b / a).min(600.0).exp()
                } else {
                    a + t * b
                }
            })
            .collect()
    }
}

/// Where the price search ended: the prices and a note when it stopped before the
/// capacities were met to the limits' `demand_tol`.
pub(super) struct Searched {
    pub mu: Vec<f64>,
    pub note: Option<String>,
}

/// The safeguarded Newton search on the concave dual from `mu`: `pass(mu, state)` gives
/// every agent's answer at `mu`, warm-started from (and left in) `state`, or `None` when
/// some agent's demand is unbounded at `mu` (a trial the line search rejects). The state
/// returned is that of the prices returned.
pub(super) fn price_search<S: Clone>(
    caps: &[f64],
    mut mu: Vec<f64>,
    limits: &Limits,
    state: &mut S,
    mut pass: impl FnMut(&[f64], &mut S) -> Result<Option<Pass>>,
) -> Result<Searched> {
    let Some(mut cur) = pass(&mu, state)? else {
        return Err(failure(format!(
            "some agent's demand is unbounded at the starting prices {mu:?}"
        )));
    };
    let mut trial_state = state.clone();
    let mut outer = 0;
    let mut note = None;
    while cur.residual(caps) > limits.demand_tol {
        outer += 1;
        if outer > limits.max_outer {
            note = Some(format!(
                "dual: stopped after {} Newton steps at capacity residual {:.1e}",
                limits.max_outer,
                cur.residual(caps)
            ));
            break;
        }
        let r: Vec<f64> = caps.iter().zip(&cur.total).map(|(c, d)| c - d).collect();
        let dir = Direction::at(&cur, &mu, caps, &r, limits);
        let slope: f64 = r.iter().zip(&dir.dmu).map(|(a, b)| a * b).sum();
        let d0 = cur.dual(&mu, caps);
        let res0 = cur.residual(caps);
        let mut t = 1.0;
        let mut accepted = None;
        for _ in 0..=limits.max_halvings {
            let trial = dir.trial(&mu, t);
            trial_state.clone_from(state);
            // Armijo on the concave dual, or (where its increase drowns in rounding) a
            // clear fall of the capacity residual.
            if let Some(p) = pass(&trial, &mut trial_state)?
                && !dir.empties(&cur, &p)
                && (p.dual(&trial, caps) >= d0 + ARMIJO * t * slope || p.residual(caps) < 0.5 * res0)
            {
                accepted = Some((trial, p));
                break;
            }
            t *= 0.5;
        }
        let Some((trial, p)) = accepted else {
            // No step improves: the prices are as good as rounding allows; the
            // certificate judges the answer.
            note = Some(format!(
                "dual: no Newton step improved the dual after {outer} steps, at capacity residual {:.1e}",
                cur.residual(caps)
            ));
            break;
        };
        mu = trial;
        std::mem::swap(state, &mut trial_state);
        cur = p;
    }
    // At rounding level the stop is no news.
    if cur.residual(caps) <= limits.rounding_residual {
        note = None;
    }
    Ok(Searched { mu, note })
}

/// The solution in the engine's layout: `x` column-major `n x m`, the prices, the number
/// of passes over the agents, and a note when the search stopped before the capacities
/// were met to `DEMAND_TOL` (the certificate then judges how far off it is).
pub(crate) fn solve_quadratic(costs: &CoupledQuadratic, caps: &[f64]) -> Result<Candidate> {
    let (n, m) = (costs.n_agents(), costs.n_resources());
    let fill: Vec<f64> = (0..m)
        .map(|j| (0..n).map(|i| 1.0 / costs.q_matrix(i)[j * m + j]).sum())
        .collect();
    let mu: Vec<f64> = (0..m).map(|j| diagonal_price(costs, j, caps[j])).collect();
    let mut xr = vec![0.0; n * m];
    let mut passes = 0u64;
    let searched = price_search(caps, mu, &QUADRATIC_LIMITS, &mut xr, |mu, xr| {
        passes += 1;
        let mut p = pass(costs, mu, xr)?;
        p.fill.clone_from(&fill);
        Ok(Some(p))
    })?;
    let mut x = vec![0.0; n * m];
    for i in 0..n {
        for j in 0..m {
            x[j * n + i] = xr[i * m + j];
        }
    }
    Ok(Candidate {
        x,
        prices: searched.mu,
        iterations: passes,
        note: searched.note,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_agent_problem_by_hand() {
        // Q = [[2, 1], [1, 2]], c = (-1, 1): unconstrained x = Q^-1 (1, -1) = (1, -1), so
        // x_1 binds; then 2 x_0 = 1, x_0 = 0.5, reduced gradient of x_1: 1 + 0.5 > 0.
        let q = [2.0, 1.0, 1.0, 2.0];
        for warm in [[0.0, 0.0], [3.0, 3.0], [0.0, 1.0]] {
            let mut x = warm;
            let mut s = Scratch::new(2);
            agent_qp(&q, &[-1.0, 1.0], &mut x, &mut s).unwrap();
            // The bound entry is exactly 0; the free one goes through the Cholesky factor
            // sqrt(2), so it is 0.5 to an ulp.
            assert!(
                (x[0] - 0.5).abs() <= f64::EPSILON && x[1] == 0.0,
                "warm start {warm:?}: {x:?}"
            );
        }
        // Both positive: c = (-3, -3): x = Q^-1 (3, 3) = (1, 1).
        let mut x = [0.0, 0.0];
        agent_qp(&q, &[-3.0, -3.0], &mut x, &mut Scratch::new(2)).unwrap();
        assert!((x[0] - 1.0).abs() < 1e-15 && (x[1] - 1.0).abs() < 1e-15, "{x:?}");
        // Nothing wanted: c >= 0.
        let mut x = [1.0, 1.0];
        agent_qp(&q, &[0.5, 0.0], &mut x, &mut Scratch::new(2)).unwrap();
        assert_eq!(x, [0.0, 0.0]);
    }

    #[test]
    fn jacobian_is_the_inverse_on_the_free_set() {
        let f = CoupledQuadratic::new(1, 2, vec![2.0, 1.0, 1.0, 2.0], vec![0.0, 0.0]).unwrap();
        let mut xr = vec![0.0; 2];
        let p = pass(&f, &[3.0, 3.0], &mut xr).unwrap();
        // Q^-1 = [[2, -1], [-1, 2]] / 3.
        let want = [2.0 / 3.0, -1.0 / 3.0, -1.0 / 3.0, 2.0 / 3.0];
        assert!(
            p.jac.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-15),
            "{:?}",
            p.jac
        );
        assert!((p.total[0] - 1.0).abs() < 1e-15);
    }
}
