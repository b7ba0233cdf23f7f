//! The dual method for custom costs (docs/model.md section 6): the price search of the
//! coupled quadratics (`dual::price_search`) with every agent's own problem
//! `min_{x >= 0} f_i(x) - mu^T x` solved by a projected Newton method on the user's
//! cost and gradient.
//!
//! A Newton iteration works on all agents at once. It has the gradient `g` at the current
//! points and the Hessian `H` by forward differences of the gradient (`m` more gradient
//! calls, the point moved along one resource by `2^-26` times `fd_scale`, never below
//! zero), symmetrised and given a ridge of `1e-12` of each resource's own curvature scale.
//! Each agent's quadratic model `min_{y >= 0} (g - mu)^T (y - x) + 0.5 (y - x)^T H (y - x)`
//! is solved exactly by the active-set method of the coupled quadratics and the step
//! `y - x` is cut to `TRUST` times the point. Where a resource's gradient is far from its
//! price the agent also has a power point (`power_points`: the gradient taken as a power
//! of the demand, which moves a demand by orders of magnitude in one step); the first
//! trial takes it unless it is worse than the Newton point, then a backtracking (Armijo)
//! line search on `f_i(x) - mu^T x` along the Newton step (one cost call per trial) gives
//! the agent's next point, which stays `>= 0`. An agent is done when its Newton step is
//! below `STEP_TOL` relative to its demand, when a full step changed its objective by
//! rounding only while its gradient was at the prices, or when its line search finds no
//! decrease in 40 halvings. The prices' Newton system takes its Jacobian from the same
//! Hessians on the agents' free sets, as for quadratics, and steps in log space
//! (`Direction` in `dual.rs`).
//!
//! Every call of the cost goes to the whole population (a line search trial to the range
//! of agents still searching) in one block, one call at a time: a Python cost is called per
//! block, never per agent. The per-agent work runs on rayon in fixed chunks summed in chunk
//! order, so the answer does not depend on the number of threads.

use super::Candidate;
use super::dual::{ARMIJO, CHUNK, Limits, Pass, Scratch, add_inverse, agent_qp, failure, price_search};
use crate::columns::{Columns, ColumnsMut};
use crate::cost::CustomCost;
use crate::error::{AimdError, Result};
use rayon::prelude::*;
use std::ops::Range;

/// The forward-difference step relative to `max(x_ij, C_j / n)`: `2^-26`, about the square
/// root of the machine epsilon.
const FD_STEP: f64 = 1.0 / 67_108_864.0;
/// The scale of the finite-difference step at `x` (the step is `FD_STEP` times it): `x`
/// itself, so that a small positive demand (a steep cost like `x^1.5` near 0, whose demand
/// can be `1e-100` of its share) gets an accurate Hessian, but at least `1e-200 C_j / n` and
/// `1e-280` (a step that stays a normal float), and `C_j / n` at `x = 0`.
fn fd_scale(x: f64, share: f64) -> f64 {
    if x > 0.0 {
        x.max(1e-200 * share).max(1e-280)
    } else {
        share
    }
}

/// Newton iterations of one agent problem before the pass is taken as it is.
const MAX_NEWTON: u32 = 60;
/// Halvings of one agent's Newton step before it counts as converged to rounding.
const MAX_HALVINGS: u32 = 40;
/// An agent is done when every `|step_j| <= STEP_TOL * x_ij` (`STEP_TOL * C_j / n` where
/// `x_ij = 0`): relative to the demand itself, since the certificate asks a small demand of a
/// steep cost to be right relative to itself.
const STEP_TOL: f64 = 1e-13;
/// A Newton step moves an agent by at most `TRUST * max(x_ij, C_j / n)` along each resource.
const TRUST: f64 = 8.0;
/// A demand above `BLOWUP * C_j` means that the agent's problem is unbounded at these prices.
const BLOWUP: f64 = 1e3;
/// Ridges (relative to the Hessian's scale) tried in turn until the model is positive
/// definite.
const RIDGES: [f64; 4] = [1e-12, 1e-8, 1e-4, 1.0];
/// The price search's limits: the agents' problems are solved to `STEP_TOL`, not exactly.
const LIMITS: Limits = Limits {
    demand_tol: 1e-13,
    rounding_residual: 1e-11,
    max_outer: 100,
    max_halvings: 30,
    log_prices: true,
};

/// Every agent's point and what its cost says there.
#[derive(Debug, Clone)]
struct State {
    /// The points, column-major `n x m`.
    x: Vec<f64>,
    /// `f_i(x_i)`.
    f: Vec<f64>,
    /// The gradients, column-major `n x m`.
    g: Vec<f64>,
    /// The symmetrised finite-difference Hessians, agent-major `n x m x m`.
    h: Vec<f64>,
}

/// The custom cost, called in blocks, with the number of calls made.
struct Oracle<'a> {
    cost: &'a dyn CustomCost,
    n: usize,
    m: usize,
    /// `C_j / n`, the scale of a demand.
    share: Vec<f64>,
    calls: u64,
}

fn non_finite(what: &str, agent: usize, x: &[f64], value: f64) -> AimdError {
    AimdError::Solver {
        method: "dual",
        status: "NonFinite".into(),
        detail: format!(
            "the custom {what} of agent {agent} at x = {x:?} is {value}: the dual method needs a finite \
             cost and gradient at every point x >= 0"
        ),
    }
}

impl Oracle<'_> {
    fn point(&self, x: &[f64], i: usize) -> Vec<f64> {
        (0..self.m).map(|j| x[j * self.n + i]).collect()
    }

    /// `f_i(x_i)` for the agents in `agents` into `out[agents]` (`out` has `n` entries).
    fn costs(&mut self, x: &[f64], agents: Range<usize>, out: &mut [f64]) -> Result<()> {
        self.calls += 1;
        let block = Columns::new(x, self.n).block(agents.clone());
        self.cost.cost_block(agents.clone(), block, &mut out[agents.clone()])?;
        if let Some(r) = out[agents.clone()].iter().position(|v| !v.is_finite()) {
            let i = agents.start + r;
            return Err(non_finite("cost", i, &self.point(x, i), out[i]));
        }
        Ok(())
    }

    /// Every agent's gradient at `x` into `out` (column-major).
    fn gradients(&mut self, x: &[f64], out: &mut [f64]) -> Result<()> {
        self.calls += 1;
        let n = self.n;
        self.cost
            .gradient_block(0..n, Columns::new(x, n), ColumnsMut::new(out, n))?;
        if let Some(k) = out.iter().position(|v| !v.is_finite()) {
            let what = format!("gradient along resource {}", k / n);
            return Err(non_finite(&what, k % n, &self.point(x, k % n), out[k]));
        }
        Ok(())
    }

    /// The gradients and the Hessians (forward differences of the gradient, symmetrised)
    /// at `st.x`.
    fn evaluate(&mut self, st: &mut State) -> Result<()> {
        let (n, m) = (self.n, self.m);
        self.gradients(&st.x, &mut st.g)?;
        let mut moved = st.x.clone();
        let mut gk = vec![0.0; n * m];
        for k in 0..m {
            let col = k * n..(k + 1) * n;
            for i in 0..n {
                let x = st.x[k * n + i];
                moved[k * n + i] = x + FD_STEP * fd_scale(x, self.share[k]);
            }
            self.gradients(&moved, &mut gk)?;
            for i in 0..n {
                // The step actually taken, exactly representable.
                let step = moved[k * n + i] - st.x[k * n + i];
                for j in 0..m {
                    st.h[(i * m + j) * m + k] = (gk[j * n + i] - st.g[j * n + i]) / step;
                }
            }
            moved[col.clone()].copy_from_slice(&st.x[col]);
        }
        for h in st.h.chunks_mut(m * m) {
            for a in 0..m {
                for b in 0..a {
                    let v = 0.5 * (h[a * m + b] + h[b * m + a]);
                    h[a * m + b] = v;
                    h[b * m + a] = v;
                }
            }
        }
        Ok(())
    }
}

/// One agent's quadratic model: the regularised Hessian `q` (row-major `m x m`), the linear
/// term `c` of `min_{y >= 0} 0.5 y^T q y + c^T y` and its answer `y`.
struct Model {
    q: Vec<f64>,
    c: Vec<f64>,
    y: Vec<f64>,
}

impl Model {
    fn new(m: usize) -> Self {
        Self {
            q: vec![0.0; m * m],
            c: vec![0.0; m],
            y: vec![0.0; m],
        }
    }

    /// Agent `i`'s model at prices `mu`, solved into `y` (the factor of its free set left
    /// in `s`); `Err` when no ridge makes it positive definite.
    fn solve(
        &mut self,
        st: &State,
        mu: &[f64],
        share: &[f64],
        i: usize,
        s: &mut Scratch,
    ) -> std::result::Result<(), ()> {
        let (m, n) = (mu.len(), st.f.len());
        let h = &st.h[i * m * m..(i + 1) * m * m];
        let top = (0..m).map(|j| h[j * m + j].abs()).fold(0.0, f64::max);
        // The curvature scale of each resource: first its own diagonal (the largest of the
        // agent's would drown the curvature of a resource next to a steep cost at a tiny
        // demand), then the largest (a finite-difference Hessian at a tiny demand can be
        // noisy off the diagonal); at least the gradient's size over one share.
        for (own, ridge) in [true, false].into_iter().flat_map(|own| RIDGES.map(|r| (own, r))) {
            self.q.copy_from_slice(h);
            for j in 0..m {
                let diag = if own { h[j * m + j].abs() } else { top };
                let scale = diag.max((st.g[j * n + i].abs() + mu[j].abs()) / share[j]);
                self.q[j * m + j] += ridge * scale;
            }
            for (j, (c, y)) in self.c.iter_mut().zip(self.y.iter_mut()).enumerate() {
                let hx: f64 = (0..m).map(|k| self.q[j * m + k] * st.x[k * n + i]).sum();
                *c = st.g[j * n + i] - mu[j] - hx;
                *y = st.x[j * n + i];
            }
            if agent_qp(&self.q, &self.c, &mut self.y, s).is_ok() && self.y.iter().all(|v| v.is_finite()) {
                return Ok(());
            }
        }
        Err(())
    }
}

/// What the agents' quadratic models say at prices `mu`: the Newton steps (agent-major
/// `n x m`), which agents are done (their step is below `STEP_TOL`, or they are `settled`),
/// and the pass at the current points.
struct Steps {
    d: Vec<f64>,
    done: Vec<bool>,
    pass: Pass,
}

fn newton_steps(st: &State, mu: &[f64], share: &[f64], settled: &[bool]) -> Result<Steps> {
    let (n, m) = (st.f.len(), mu.len());
    let mut d = vec![0.0; n * m];
    let mut done = vec![false; n];
    let parts: Vec<std::result::Result<Pass, usize>> = d
        .par_chunks_mut(CHUNK * m)
        .zip(done.par_chunks_mut(CHUNK))
        .enumerate()
        .map(|(b, (ds, dn))| {
            let mut s = Scratch::new(m);
            let mut model = Model::new(m);
            let mut part = Pass::zero(m);
            for (r, (di, fin)) in ds.chunks_mut(m).zip(dn.iter_mut()).enumerate() {
                let i = b * CHUNK + r;
                model.solve(st, mu, share, i, &mut s).map_err(|()| i)?;
                let (mut small, mut reach) = (true, 1.0f64);
                let mut phi = st.f[i];
                for j in 0..m {
                    let xj = st.x[j * n + i];
                    di[j] = model.y[j] - xj;
                    small &= di[j].abs() <= STEP_TOL * if xj > 0.0 { xj } else { share[j] };
                    reach = reach.max(di[j].abs() / (TRUST * xj.max(share[j])));
                    part.total[j] += xj;
                    phi -= mu[j] * xj;
                }
                // A model that is nearly flat along some resource (a Hessian near 0 at
                // x = 0) proposes a huge step: at most TRUST times the point per iteration.
                di.iter_mut().for_each(|v| *v /= reach);
                part.inner += phi;
                *fin = small || settled[i];
                add_inverse(&mut s, &mut part.jac);
            }
            Ok(part)
        })
        .collect();
    let pass = Pass::sum_in_order(parts, m).map_err(|i| {
        let x: Vec<f64> = (0..m).map(|j| st.x[j * n + i]).collect();
        failure(format!(
            "agent {i}'s Hessian (by finite differences of its gradient at x = {x:?}) is not positive \
             definite even with a ridge: the dual method needs convex costs"
        ))
    })?;
    Ok(Steps { d, done, pass })
}

/// Switch a resource's step from the power step to Newton's once `|g_ij - mu_j| <= FAR
/// |mu_j|`, as the separable price search does.
const FAR: f64 = 0.2;

/// The smallest elasticity `x g' / g` at which the gradient counts as a power of `x` (a
/// cost `x^p` has `p - 1`): below it the gradient is mostly a constant (a linear term, a
/// coupling through other resources), the power model does not fit, and the Newton point
/// (which can reach `0` exactly) is taken.
const MIN_ELASTICITY: f64 = 0.1;

/// Every agent's power point (column-major `n x m`, as `x`) and whether it differs from
/// the Newton point `x + d`: along each resource where the gradient is far from the price
/// (`|g - mu| > FAR |mu|`) and `x`, `g`, `mu` and the Hessian's diagonal `h` are positive,
/// the gradient behaves locally like a power of `x` with elasticity `e = x h / g`, and
/// `x (mu / g)^(1 / e)` solves that power exactly; elsewhere the Newton point. A demand that
/// must move by orders of magnitude (a cost `x^7` whose demand falls from its share to
/// `1e-8` of it, where Newton gains a factor `6/5` per step; a cost `x^1.5` whose demand is
/// `1e-100` of its share, where Newton overshoots to `0`) gets there in a few steps.
fn power_points(st: &State, mu: &[f64], share: &[f64], steps: &Steps) -> (Vec<f64>, Vec<bool>) {
    let (n, m) = (st.f.len(), mu.len());
    let mut pw = vec![0.0; n * m];
    let mut differs = vec![false; n];
    for (i, differs_i) in differs.iter_mut().enumerate() {
        for j in 0..m {
            let k = j * n + i;
            let (x, g, h) = (st.x[k], st.g[k], st.h[(i * m + j) * m + j]);
            let newton = (x + steps.d[i * m + j]).max(0.0);
            let far = (g - mu[j]).abs() > FAR * mu[j].abs();
            let e = x * h / g;
            let p = if far && x > 0.0 && g > 0.0 && mu[j] > 0.0 && e >= MIN_ELASTICITY {
                // Up by at most the Newton step's trust region.
                (x * (mu[j] / g).powf(1.0 / e)).min(x + TRUST * x.max(share[j]))
            } else {
                f64::NAN
            };
            if p.is_finite() && p != newton && !steps.done[i] {
                pw[k] = p;
                *differs_i = true;
            } else {
                pw[k] = newton;
            }
        }
    }
    (pw, differs)
}

/// Whether agent `i`'s trial point `xt` (cost `ft`, step `t` along its Newton step) passes
/// Armijo's test on `f_i(x) - mu^T x`, with a slack of a few rounding errors of its terms:
/// `None` if not, `Some(settled)` if so, `settled` when it was a full step whose change was
/// within that slack (the agent was already at rounding level in its objective, so this
/// Newton step leaves it at rounding level in `x`).
fn accepts(st: &State, mu: &[f64], steps: &Steps, trial: (&[f64], &[f64]), i: usize, t: f64) -> Option<bool> {
    let (xt, ft) = trial;
    let (n, m) = (st.f.len(), mu.len());
    let (mut phi0, mut phit, mut slope) = (st.f[i], ft[i], 0.0);
    // The rounding scale of the objective at the current point (not at the trial, whose
    // cost may be huge).
    let mut size = st.f[i].abs();
    for j in 0..m {
        let (x, y) = (st.x[j * n + i], xt[j * n + i]);
        phi0 -= mu[j] * x;
        phit -= mu[j] * y;
        slope += (st.g[j * n + i] - mu[j]) * steps.d[i * m + j];
        size += mu[j].abs() * x.abs();
    }
    let slack = 4.0 * f64::EPSILON * size;
    (phit <= phi0 + ARMIJO * t * slope + slack).then_some(t == 1.0 && (phi0 - phit).abs() <= slack)
}

/// The backtracking line search of every agent not done; accepted points go into `st.x`
/// and `st.f`. The first trial is the full Newton step or the power point (`power_points`,
/// taken where it is not worse, `power_wins`). Agents that find no decrease, or whose full
/// step changed their objective by rounding only while their gradient was at the prices
/// (`at_price`), are marked `settled`.
fn line_search(o: &mut Oracle<'_>, st: &mut State, mu: &[f64], steps: &Steps, settled: &mut [bool]) -> Result<()> {
    let (n, m) = (o.n, o.m);
    let mut t = vec![1.0; n];
    let mut searching: Vec<bool> = steps.done.iter().map(|d| !d).collect();
    let mut xt = st.x.clone();
    let mut ft = vec![0.0; n];
    let (pw, differs) = power_points(st, mu, &o.share, steps);
    let mut fp = vec![0.0; n];
    if let Some(lo) = differs.iter().position(|&s| s) {
        let hi = differs.iter().rposition(|&s| s).map_or(lo, |h| h + 1);
        o.costs(&pw, lo..hi, &mut fp)?;
    }
    for trial in 0..=MAX_HALVINGS {
        let Some(lo) = searching.iter().position(|&s| s) else {
            return Ok(());
        };
        let hi = searching.iter().rposition(|&s| s).map_or(lo, |h| h + 1);
        for i in (lo..hi).filter(|&i| searching[i]) {
            for j in 0..m {
                xt[j * n + i] = (st.x[j * n + i] + t[i] * steps.d[i * m + j]).max(0.0);
            }
        }
        o.costs(&xt, lo..hi, &mut ft)?;
        for i in lo..hi {
            if !searching[i] {
                continue;
            }
            let newton = accepts(st, mu, steps, (&xt, &ft), i, t[i]);
            if trial == 0 && differs[i] && power_wins(st, mu, (&pw, &fp), (&xt, &ft), i, newton.is_some()) {
                for j in 0..m {
                    st.x[j * n + i] = pw[j * n + i];
                }
                st.f[i] = fp[i];
                searching[i] = false;
                continue;
            }
            match newton {
                Some(at_rounding) => {
                    settled[i] |= at_rounding && at_price(st, mu, i);
                    for j in 0..m {
                        st.x[j * n + i] = xt[j * n + i];
                    }
                    st.f[i] = ft[i];
                    searching[i] = false;
                }
                None => t[i] *= 0.5,
            }
        }
    }
    for (i, s) in searching.iter().enumerate() {
        if *s {
            settled[i] = true;
        }
    }
    Ok(())
}

/// Whether agent `i`'s gradient is at the prices at its current point: `|g_ij - mu_j| <=
/// SETTLE_GAP |mu_j|` where `x_ij > 0`, `g_ij >= mu_j` where `x_ij = 0`. A step whose change
/// of `f_i(x) - mu^T x` drowns in rounding settles the agent only then: the rounding of
/// the cost of one resource hides a demand of another that is far below its share (an
/// `x^1.5` cost at `1e-14` of its share changes the total by `1e-24` of it).
fn at_price(st: &State, mu: &[f64], i: usize) -> bool {
    let n = st.f.len();
    (0..mu.len()).all(|j| {
        let (x, g) = (st.x[j * n + i], st.g[j * n + i]);
        let gap = g - mu[j];
        if x > 0.0 {
            gap.abs() <= SETTLE_GAP * mu[j].abs()
        } else {
            gap >= -SETTLE_GAP * mu[j].abs()
        }
    })
}

/// How close to the price an agent's gradient must be for a step at rounding level in
/// its objective to settle it.
const SETTLE_GAP: f64 = 1e-10;

/// Whether agent `i`'s power point (`pw`, cost `fp`) is taken rather than its Newton trial
/// (`xt`, cost `ft`, which passed Armijo's test if `newton_ok`): unless its `f_i(x) - mu^T x`
/// is above the current point's or the Newton trial's (if that passed) by more than
/// rounding. Where the objective cannot tell them apart (a demand far below its share), the
/// power step is the better model of a gradient far from the price.
fn power_wins(
    st: &State,
    mu: &[f64],
    power: (&[f64], &[f64]),
    newton: (&[f64], &[f64]),
    i: usize,
    newton_ok: bool,
) -> bool {
    let n = st.f.len();
    let phi = |x: &[f64], f: f64| f - (0..mu.len()).map(|j| mu[j] * x[j * n + i]).sum::<f64>();
    let (phi0, phip, phin) = (
        phi(&st.x, st.f[i]),
        phi(power.0, power.1[i]),
        phi(newton.0, newton.1[i]),
    );
    let size = st.f[i].abs() + (0..mu.len()).map(|j| (mu[j] * st.x[j * n + i]).abs()).sum::<f64>();
    let slack = 4.0 * f64::EPSILON * size;
    phip <= phi0 + slack && (!newton_ok || phip <= phin + slack)
}

/// Every agent's answer at prices `mu`, by projected Newton from `st`; `None` when some
/// agent's demand grows without bound.
fn agents_at(o: &mut Oracle<'_>, mu: &[f64], st: &mut State, caps: &[f64]) -> Result<Option<Pass>> {
    let mut settled = vec![false; o.n];
    for _ in 0..MAX_NEWTON {
        let steps = newton_steps(st, mu, &o.share, &settled)?;
        if steps.done.iter().all(|&d| d) {
            return Ok(Some(steps.pass));
        }
        line_search(o, st, mu, &steps, &mut settled)?;
        let n = o.n;
        if (0..o.m).any(|j| st.x[j * n..(j + 1) * n].iter().any(|&v| v > BLOWUP * caps[j])) {
            return Ok(None);
        }
        o.evaluate(st)?;
    }
    Ok(Some(newton_steps(st, mu, &o.share, &settled)?.pass))
}

/// Per resource, the demand response `sum_i 1 / H_i,jj` at the equal shares of `st` (the
/// step of a resource nobody is active on: a Hessian at `x = 0` can be 0 or huge, the one
/// at a share is of the size that matters), each diagonal with the ridge of the models.
fn fill_at(st: &State, share: &[f64]) -> Vec<f64> {
    let (n, m) = (st.f.len(), share.len());
    (0..m)
        .map(|j| {
            (0..n)
                .map(|i| {
                    let h = st.h[(i * m + j) * m + j];
                    let scale = h.abs().max(st.g[j * n + i].abs() / share[j]);
                    1.0 / (h.max(0.0) + RIDGES[0] * scale)
                })
                .filter(|v| v.is_finite())
                .sum()
        })
        .collect()
}

/// The optimum of a custom cost by the dual method, from equal shares `C_j / n` and, as
/// the starting prices, the smallest marginal cost there (for separable costs every agent
/// then wants at most its share, so no demand is unbounded at the start). `iterations`
/// counts the calls of the cost and the gradient.
pub(crate) fn solve(cost: &dyn CustomCost, caps: &[f64]) -> Result<Candidate> {
    let (n, m) = (cost.n_agents(), cost.n_resources());
    let share: Vec<f64> = caps.iter().map(|c| c / n as f64).collect();
    let mut st = State {
        x: share.iter().flat_map(|&s| std::iter::repeat_n(s, n)).collect(),
        f: vec![0.0; n],
        g: vec![0.0; n * m],
        h: vec![0.0; n * m * m],
    };
    let mut o = Oracle {
        cost,
        n,
        m,
        share,
        calls: 0,
    };
    o.costs(&st.x, 0..n, &mut st.f)?;
    o.evaluate(&mut st)?;
    let fill = fill_at(&st, &o.share);
    let mu: Vec<f64> = (0..m)
        .map(|j| st.g[j * n..(j + 1) * n].iter().copied().fold(f64::INFINITY, f64::min))
        .collect();
    let searched = price_search(caps, mu, &LIMITS, &mut st, |mu, st| {
        let pass = agents_at(&mut o, mu, st, caps)?;
        Ok(pass.map(|mut p| {
            p.fill.clone_from(&fill);
            p
        }))
    })?;
    Ok(Candidate {
        x: st.x,
        prices: searched.mu,
        iterations: o.calls,
        note: searched.note,
    })
}
