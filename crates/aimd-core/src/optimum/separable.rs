//! The exact separable price search (docs/model.md section 6).
//!
//! For separable costs the KKT conditions decouple by resource: resource `j` has a price
//! `mu_j` at which every agent demands `x_ij(mu_j)`, the root of `f_ij'(x) = mu_j` (or `0`
//! where `f_ij'(0) >= mu_j`), and these demands sum to `C_j`. The total demand
//! `D_j(mu) = sum_i x_ij(mu)` is continuous and increasing, with derivative
//! `sum_{i active} 1 / f_ij''(x_ij(mu))`, so the price is found by a safeguarded Newton
//! iteration on `D_j(mu) = C_j` inside a bracket, and every `x_ij(mu)` by a safeguarded
//! Newton iteration on `f_ij'(x) = mu` warm-started from the previous price's answer.
//!
//! Both iterations take a "power step" while they are far from the answer: a sum of powers
//! `c x^p` behaves locally like one power, so `x <- x * (target / value)^(1 / elasticity)`
//! (with `elasticity = x g'(x) / g(x)`) solves a single power exactly and gets close in one
//! step for sums, where plain Newton would crawl down from an overshoot. Near the answer
//! plain Newton (quadratic convergence) takes over; a bracket guards both.
//!
//! Each price costs one parallel pass over the agents, so the number of passes is what
//! counts at a million agents. Three things keep it at about four per resource:
//! - for large populations the first price comes from solving a stride sample of the
//!   agents (with the capacity scaled to the sample), typically within 1 % of the answer;
//! - each agent's warm start is its previous demand moved to first order in the price
//!   change, `x + dmu / f''`, and its Newton tolerance follows the demand residual (a loose
//!   answer is enough while the price is still off);
//! - once the demand residual is below `1e-8`, the last price step moves every demand to
//!   first order instead of solving again (the error left is of order `(dmu / mu)^2`).
//!
//! The passes run on rayon in fixed chunks whose partial sums are added exactly
//! ([`ExactSum`]), so the answer does not depend on the number of threads; nor on the
//! number of shards: a sharded search ([`Span`] with a group) runs every pass over its own
//! agents and combines the exact partials, the extrema and the flags of every pass with the
//! other shards', so all shards take the same steps and find the same prices, bit for bit
//! those of one process, while each holds only its own agents' demands.

use crate::cost::powers::powi;
use crate::cost::{Coefficients, SeparablePolynomial, Term};
use crate::error::{AimdError, Result};
use crate::exact::{CHUNK_AGENTS, Combine, ExactSum, combine_exact};
use rayon::prelude::*;
use std::ops::Range;

/// Agents per parallel work item (fixed, so reductions do not depend on the thread count;
/// shards start on multiples of it, so a shard's chunks are the chunks of one process).
const CHUNK: usize = CHUNK_AGENTS;

/// The agents a price search runs over in this process: all of them, or one shard (on a
/// chunk boundary) whose sums are combined with the other shards' through `group`; and who
/// of them participates (an optimum re-solved as agents come and go): an absent agent has
/// `x* = 0` and takes no part in any sum, extreme or sample, while the chunks stay those of
/// the global numbering (which every shard is aligned to).
#[derive(Clone)]
pub(crate) struct Span<'a> {
    /// The global agents of this process.
    pub agents: Range<usize>,
    /// Combines with the other shards (`None`: these are all the agents).
    pub group: Option<&'a dyn Combine>,
    /// Whether each of `agents` participates (`None`: all do).
    pub active: Option<&'a [bool]>,
    /// The participants over every shard.
    pub participants: usize,
    /// The participants before `agents.start` (the numbering the sample is drawn in).
    pub before: usize,
}

impl<'a> Span<'a> {
    /// All `n` agents, in this process.
    pub fn all(n: usize) -> Self {
        Self {
            agents: 0..n,
            group: None,
            active: None,
            participants: n,
            before: 0,
        }
    }

    /// The shard `agents` of `n_all` agents, every one of them participating.
    pub fn shard(n_all: usize, agents: Range<usize>, group: &'a dyn Combine) -> Self {
        Self {
            before: agents.start,
            agents,
            group: Some(group),
            active: None,
            participants: n_all,
        }
    }

    /// The agents `agents` of `n_all` (all of them when `group` is `None`, else a shard on a
    /// chunk boundary) of whom those with `active[i - agents.start]` participate, and a
    /// fingerprint of who participates (over all shards, the same on each). Every shard of
    /// `group` calls it together.
    pub fn masked(
        n_all: usize,
        agents: Range<usize>,
        group: Option<&'a dyn Combine>,
        active: &'a [bool],
    ) -> Result<(Self, u64)> {
        if active.len() != agents.len() {
            return Err(AimdError::parameter(
                "active",
                format!("a mask of {} agents", active.len()),
                format!(
                    "one entry per agent of {}..{} ({})",
                    agents.start,
                    agents.end,
                    agents.len()
                ),
            ));
        }
        let whole = agents.start == 0 && agents.end == n_all;
        if !agents.start.is_multiple_of(CHUNK) || agents.end > n_all || (group.is_none() && !whole) {
            return Err(AimdError::parameter(
                "shard.agents",
                format!("{}..{}", agents.start, agents.end),
                format!("agents of 0..{n_all} starting on a multiple of {CHUNK} (all of them without a group)"),
            ));
        }
        // Per chunk of the global numbering: its participants and a hash of who they are,
        // given by the chunk's owner (integer sums, so exact and independent of the shards).
        let first = agents.start / CHUNK;
        let mut per_chunk = vec![0i64; 2 * n_all.div_ceil(CHUNK)];
        for (c, a) in active.chunks(CHUNK).enumerate() {
            let mut hash = 0xcbf2_9ce4_8422_2325u64;
            for (k, _) in a.iter().enumerate().filter(|(_, on)| **on) {
                hash = (hash ^ k as u64).wrapping_mul(0x0000_0100_0000_01b3);
            }
            per_chunk[2 * (first + c)] = a.iter().filter(|&&on| on).count() as i64;
            per_chunk[2 * (first + c) + 1] = (hash >> 2) as i64;
        }
        if let Some(g) = group {
            g.sum_i64(&mut per_chunk);
        }
        let count = |c: &[i64]| c.iter().step_by(2).map(|&v| v as usize).sum::<usize>();
        let participants = count(&per_chunk);
        let before = count(&per_chunk[..2 * first]);
        let mut print = 0x9e37_79b9_7f4a_7c15u64 ^ participants as u64;
        for &w in &per_chunk {
            print = (print ^ w as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
        let span = Self {
            agents,
            group,
            active: Some(active),
            participants,
            before,
        };
        Ok((span, print))
    }

    /// The largest of every shard's `v`, in place (a minimum as the largest `-v`).
    pub fn max_of(&self, v: &mut [f64]) {
        if let Some(g) = self.group {
            g.max_f64(v);
        }
    }

    /// The mask of the span's agents `lo..lo + len` (`None`: all participate).
    #[inline]
    pub fn mask(&self, lo: usize, len: usize) -> Option<&'a [bool]> {
        self.active.map(|a| &a[lo..lo + len])
    }
}

/// The price search stops when `|D(mu) - C| <= DEMAND_TOL * C`.
const DEMAND_TOL: f64 = 1e-13;
/// Per-agent Newton stops once the step is below a fraction `tau` of `x`: the quadratic
/// convergence then leaves a relative error of order `tau^2`. While the price is still off
/// (relative demand residual `rho` at the previous price) `tau = STEP_TOL_FACTOR * rho` is
/// enough (its error is far below the residual of the next price); never below `STEP_TOL`.
const STEP_TOL: f64 = 1e-9;
const STEP_TOL_FACTOR: f64 = 1e-3;
/// Once the relative demand residual is below this, the last price step moves every
/// demand to first order, `x + dmu / f''`, instead of solving again: the error left is of
/// order `(dmu / mu)^2`, far below the rounding of the sum.
const LINEAR_BELOW: f64 = 1e-8;
/// Above this many agents the first price guess comes from solving a stride sample of
/// `SAMPLE` agents (with the capacity scaled to the sample), which saves full passes.
const SAMPLE: usize = 8192;
/// Iteration limits (never reached on valid input; they turn a bug into an error).
const MAX_INNER: u32 = 200;
const MAX_OUTER: u32 = 200;
/// Switch from power steps to Newton steps once `|g - mu| <= FAR * |mu - g(0)|`.
const FAR: f64 = 0.2;

/// The exponent `p - 2` of a term's second derivative, classified once.
#[derive(Debug, Clone, Copy)]
enum Curv {
    /// `p - 2` is a small non-negative integer.
    Int(u32),
    /// Any other real `p - 2 > -1`.
    Real(f64),
}

/// One power `p > 1` of a resource: `coef[i] * x^p` for every agent `i`.
#[derive(Debug, Clone, Copy)]
struct Slot<'a> {
    coef: Coefficients<'a>,
    /// `p`
    p: f64,
    /// `p * (p - 1)`
    pp1: f64,
    curv: Curv,
}

/// The pieces `f_ij` of one resource `j` for the agents of a [`Span`] (indexed from 0).
#[derive(Debug, Clone)]
struct Piece<'a> {
    /// Coefficients of the linear terms (`f_ij'(0)`), if any agent has one.
    lin: Option<Coefficients<'a>>,
    slots: Vec<Slot<'a>>,
}

/// Why a per-agent solve failed (only on bugs or non-finite arithmetic); `agent` counts
/// from the span's first agent.
#[derive(Debug, Clone, Copy)]
struct AgentFailure {
    agent: usize,
    x: f64,
    mu: f64,
}

impl<'a> Piece<'a> {
    fn new(costs: &'a SeparablePolynomial, j: usize, agents: Range<usize>) -> Self {
        let mut lin = None;
        let mut slots = Vec::new();
        for p in costs.powers(j) {
            let coef = costs
                .coefficients_of(j, p, agents.clone())
                .expect("every listed power has coefficients");
            if p == 1.0 {
                lin = Some(coef);
                continue;
            }
            let e = p - 2.0;
            let curv = if e >= 0.0 && e == e.trunc() && e <= 32.0 {
                Curv::Int(e as u32)
            } else {
                Curv::Real(e)
            };
            slots.push(Slot {
                coef,
                p,
                pp1: p * (p - 1.0),
                curv,
            });
        }
        Self { lin, slots }
    }

    /// `f_ij'(0)`.
    #[inline]
    fn g0(&self, i: usize) -> f64 {
        self.lin.map_or(0.0, |l| l.at(i))
    }

    /// `(f_ij'(x) - f_ij'(0), f_ij''(x))` for `x > 0`.
    #[inline]
    fn eval(&self, i: usize, x: f64) -> (f64, f64) {
        let (mut g, mut h) = (0.0, 0.0);
        for s in &self.slots {
            let c = s.coef.at(i);
            // Integer powers are cheaper to compute than a mispredicted branch on `c == 0`
            // (agents of different types use different slots).
            let xe = match s.curv {
                Curv::Int(k) => powi(x, k),
                Curv::Real(_) if c == 0.0 => continue,
                Curv::Real(e) => x.powf(e),
            };
            // c p x^(p-1) and c p (p-1) x^(p-2)
            g += c * s.p * xe * x;
            h += c * s.pp1 * xe;
        }
        (g, h)
    }

    /// The demand `x_ij(mu)` of agent `i` and `1 / f_ij''` there (`0` when inactive), from
    /// the starting point `x0 > 0`.
    #[inline]
    fn demand(&self, i: usize, mu: f64, x0: f64, step_tol: f64) -> Result<(f64, f64), AgentFailure> {
        let target = mu - self.g0(i);
        if target <= 0.0 {
            return Ok((0.0, 0.0));
        }
        let (mut lo, mut hi) = (0.0f64, f64::INFINITY);
        let mut x = x0;
        for _ in 0..MAX_INNER {
            let (g, h) = self.eval(i, x);
            let r = g - target;
            if r > 0.0 {
                hi = x;
            } else if r < 0.0 {
                lo = x;
            } else {
                return Ok((x, 1.0 / h));
            }
            let newton = r.abs() <= FAR * target;
            let mut xn = if newton {
                let step = r / h;
                if step.abs() <= step_tol * x {
                    // Converged: the error left is of order step^2.
                    return Ok(((x - step).max(lo), 1.0 / h));
                }
                x - step
            } else {
                // g behaves like a power with elasticity x h / g near x.
                x * (target / g).powf(g / (x * h))
            };
            if !(xn > lo && xn < hi) {
                xn = if hi.is_finite() { 0.5 * (lo + hi) } else { 2.0 * x };
            }
            if !xn.is_finite() || xn <= 0.0 {
                return Err(AgentFailure { agent: i, x: xn, mu });
            }
            x = xn;
            if hi.is_finite() && hi - lo <= 4.0 * f64::EPSILON * hi {
                return Ok((x, 1.0 / h));
            }
        }
        Err(AgentFailure { agent: i, x, mu })
    }

    /// `(D(mu), D'(mu))` over every shard of `group`, updating the demands `x` and their
    /// `1 / f''` in `ih` in place. The warm start of an agent is its demand at the previous
    /// price `mu - dmu` moved to first order, `x + dmu / f''`; `start` replaces a previous
    /// `0`. Absent agents (`span.active`) are skipped (their `x` stays `0`). The error is
    /// this shard's first failure, `None` when another shard failed.
    #[allow(clippy::too_many_arguments)]
    fn total_demand(
        &self,
        mu: f64,
        dmu: f64,
        x: &mut [f64],
        ih: &mut [f64],
        start: f64,
        step_tol: f64,
        span: &Span<'_>,
    ) -> Result<(f64, f64), Option<AgentFailure>> {
        let parts: Vec<Result<(f64, f64), AgentFailure>> = x
            .par_chunks_mut(CHUNK)
            .zip(ih.par_chunks_mut(CHUNK))
            .enumerate()
            .map(|(c, (xs, ihs))| {
                let base = c * CHUNK;
                let on = span.mask(base, xs.len());
                let (mut d, mut dd) = (0.0, 0.0);
                for (k, (xi, hi)) in xs.iter_mut().zip(ihs.iter_mut()).enumerate() {
                    if on.is_some_and(|a| !a[k]) {
                        continue;
                    }
                    let x0 = if *xi > 0.0 {
                        let p = *xi + dmu * *hi;
                        if p > 0.0 { p } else { 0.5 * *xi }
                    } else {
                        start
                    };
                    let (v, h) = self.demand(base + k, mu, x0, step_tol)?;
                    *xi = v;
                    *hi = h;
                    d += v;
                    dd += h;
                }
                Ok((d, dd))
            })
            .collect();
        let mut sums = [ExactSum::new(), ExactSum::new()];
        let mut failed = None;
        for p in parts {
            match p {
                Ok((a, b)) => {
                    sums[0].add(a);
                    sums[1].add(b);
                }
                Err(e) => {
                    failed.get_or_insert(e);
                }
            }
        }
        let mut flags = [i64::from(failed.is_some())];
        let v = combine_exact(&mut sums, &mut flags, span.group);
        match failed {
            Some(e) => Err(Some(e)),
            None if flags[0] > 0 => Err(None),
            None => Ok((v[0], v[1])),
        }
    }

    /// Moves every active demand to first order in the price change, `x += dmu / f''`, and
    /// returns the new total over every shard of `group`, or `None` if an agent of any shard
    /// would enter or leave the active set (then a full pass is needed; `x` is still a good
    /// warm start). Absent agents (`span.active`) are skipped.
    fn linear_update(&self, mu: f64, dmu: f64, x: &mut [f64], ih: &[f64], span: &Span<'_>) -> Option<f64> {
        let parts: Vec<Option<f64>> = x
            .par_chunks_mut(CHUNK)
            .zip(ih.par_chunks(CHUNK))
            .enumerate()
            .map(|(c, (xs, ihs))| {
                let base = c * CHUNK;
                let on = span.mask(base, xs.len());
                let mut d = 0.0;
                let mut ok = true;
                for (k, (xi, &h)) in xs.iter_mut().zip(ihs).enumerate() {
                    if on.is_some_and(|a| !a[k]) {
                        continue;
                    }
                    if *xi > 0.0 {
                        let v = *xi + dmu * h;
                        ok &= v > 0.0;
                        *xi = v.max(0.0);
                        d += *xi;
                    } else {
                        ok &= self.g0(base + k) >= mu;
                    }
                }
                ok.then_some(d)
            })
            .collect();
        let mut sum = [ExactSum::new()];
        let mut off = [0i64];
        for p in parts {
            match p {
                Some(d) => sum[0].add(d),
                None => off[0] = 1,
            }
        }
        let v = combine_exact(&mut sum, &mut off, span.group);
        (off[0] == 0).then_some(v[0])
    }

    /// `min_i f_ij'(0)` over the participants of every shard (`0` without linear terms): a
    /// price at which nobody demands anything.
    fn least_g0(&self, span: &Span<'_>) -> f64 {
        let Some(l) = self.lin else {
            return 0.0;
        };
        let least = match span.active {
            None => l.iter().fold(f64::INFINITY, f64::min),
            Some(a) => (0..a.len())
                .filter(|&i| a[i])
                .map(|i| l.at(i))
                .fold(f64::INFINITY, f64::min),
        };
        let mut v = [-least];
        span.max_of(&mut v);
        -v[0]
    }

    /// `(min_i f_ij'(0), max_i f_ij'(s), mean_i f_ij'(s))` over the span's `n` agents and
    /// every shard's, participants only (`span.participants` in all): a price at which
    /// nobody demands anything, one at which everybody demands at least `s`, and a first
    /// guess.
    fn price_bracket(&self, n: usize, s: f64, span: &Span<'_>) -> (f64, f64, f64) {
        let parts: Vec<(f64, f64, f64)> = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let (mut lo, mut hi, mut sum) = (f64::INFINITY, 0.0f64, 0.0);
                for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                    if span.active.is_some_and(|a| !a[i]) {
                        continue;
                    }
                    let g0 = self.g0(i);
                    let gs = g0 + self.eval(i, s).0;
                    lo = lo.min(g0);
                    hi = hi.max(gs);
                    sum += gs;
                }
                (lo, hi, sum)
            })
            .collect();
        let (mut lo, mut hi, mut sum) = (f64::INFINITY, 0.0f64, [ExactSum::new()]);
        for (c, d, t) in parts {
            lo = lo.min(c);
            hi = hi.max(d);
            sum[0].add(t);
        }
        let mut ends = [-lo, hi];
        span.max_of(&mut ends);
        let total = combine_exact(&mut sum, &mut [], span.group)[0];
        (-ends[0], ends[1], total / span.participants as f64)
    }
}

/// What the price search found for one resource.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ResourceSolution {
    pub price: f64,
    pub iterations: u32,
}

fn failure(j: usize, what: String) -> AimdError {
    AimdError::Solver {
        method: "separable",
        status: "NoConvergence".into(),
        detail: format!(
            "resource {j}: {what}; the price search did not converge, so no reference optimum is \
             available (the costs may be badly scaled: check coefficients and capacities)"
        ),
    }
}

/// Solves resource `j` in place: `x` is its column of `x*` for the span's agents (any
/// content on entry). Every shard of a sharded span must call it together.
pub(crate) fn solve_resource(
    costs: &SeparablePolynomial,
    j: usize,
    capacity: f64,
    x: &mut [f64],
    span: &Span<'_>,
) -> Result<ResourceSolution> {
    let n = span.participants;
    let local = span.agents.len();
    debug_assert_eq!(x.len(), local);
    let piece = Piece::new(costs, j, span.agents.clone());
    let share = capacity / n as f64;
    // The bracket D(mu_lo) = 0 < C <= D(mu_hi), mu_lo = min_i f_ij'(0), mu_hi = max_i
    // f_ij'(C / n); the upper end costs a pass over the agents, so with a sample price to
    // start from it is only computed if a bisection step needs it.
    let mut mu_lo = piece.least_g0(span);
    let base = mu_lo;
    let sample = sample_price(costs, j, capacity, span).filter(|&p| p > mu_lo && p.is_finite());
    let upper = |mu_lo: f64| -> Result<(f64, f64)> {
        let (_, hi, mean) = piece.price_bracket(local, share, span);
        if !(hi.is_finite() && hi > mu_lo) {
            return Err(failure(
                j,
                format!("no valid price bracket ([{mu_lo:e}, {hi:e}]) at the capacity share {share:e}"),
            ));
        }
        Ok((hi, mean))
    };
    let (mut mu_hi, mut mu) = match sample {
        Some(p) => (f64::INFINITY, p),
        None => {
            // Start at the average agent's derivative at its share of the capacity.
            let (hi, mean) = upper(mu_lo)?;
            (hi, if mean > mu_lo && mean <= hi { mean } else { hi })
        }
    };
    start_at(x, share, span);
    let mut ih = vec![0.0; local];
    let (mut rho, mut prev_mu) = (1.0f64, mu);
    for it in 1..=MAX_OUTER {
        let done = |price: f64| Ok(ResourceSolution { price, iterations: it });
        let step_tol = (STEP_TOL_FACTOR * rho).clamp(STEP_TOL, STEP_TOL_FACTOR);
        let (d, dd) = piece
            .total_demand(mu, mu - prev_mu, x, &mut ih, share, step_tol, span)
            .map_err(|e| match e {
                Some(e) => agent_failure(j, &e, span.agents.start),
                None => failure(j, "an agent of another shard has no finite demand at a price".into()),
            })?;
        prev_mu = mu;
        let r = d - capacity;
        rho = r.abs() / capacity;
        if r.abs() <= DEMAND_TOL * capacity {
            return done(mu);
        }
        if r > 0.0 {
            mu_hi = mu;
        } else {
            mu_lo = mu;
        }
        if mu_hi.is_finite() && mu_hi - mu_lo <= 4.0 * f64::EPSILON * mu_hi {
            // The price is determined to rounding; the residual is summation error.
            return done(mu);
        }
        let mut mn = next_price(mu, base, d, dd, capacity);
        if !(mn > mu_lo && mn < mu_hi) {
            if !mu_hi.is_finite() {
                mu_hi = upper(mu_lo)?.0.max(mu);
            }
            mn = 0.5 * (mu_lo + mu_hi);
        } else if rho <= LINEAR_BELOW {
            // The end game: one first-order move instead of a full pass.
            let d = piece.linear_update(mn, mn - mu, x, &ih, span);
            prev_mu = mn;
            if d.is_some_and(|d| (d - capacity).abs() <= DEMAND_TOL * capacity) {
                return done(mn);
            }
        }
        mu = mn;
    }
    Err(failure(
        j,
        format!("{MAX_OUTER} price iterations, bracket [{mu_lo:e}, {mu_hi:e}]"),
    ))
}

/// Every participant's demand set to `share`, every absent agent's to `0`.
fn start_at(x: &mut [f64], share: f64, span: &Span<'_>) {
    x.fill(share);
    if let Some(a) = span.active {
        for (xi, _) in x.iter_mut().zip(a).filter(|(_, on)| !**on) {
            *xi = 0.0;
        }
    }
}

/// The next price after `mu`, where the total demand is `d` with derivative `dd`: far from
/// the capacity D behaves like a power of `mu - base`, near it a Newton step; NaN when the
/// derivative gives no step (the caller bisects).
fn next_price(mu: f64, base: f64, d: f64, dd: f64, capacity: f64) -> f64 {
    let r = d - capacity;
    let above = mu - base;
    if d > 0.0 && dd > 0.0 && r.abs() > FAR * capacity {
        let elasticity = above * dd / d;
        base + above * (capacity / d).powf(1.0 / elasticity)
    } else if dd > 0.0 {
        mu - r / dd
    } else {
        f64::NAN
    }
}

/// The error of resource `j` when an agent (`first + e.agent`) has no finite demand at a
/// price.
fn agent_failure(j: usize, e: &AgentFailure, first: usize) -> AimdError {
    failure(
        j,
        format!(
            "agent {} has no finite demand at price {:e} (last iterate {:e})",
            first + e.agent,
            e.mu,
            e.x
        ),
    )
}

/// The price of resource `j` for a stride sample of `SAMPLE` participants sharing the same
/// fraction of the capacity (`None` for small populations or if the sample fails). The
/// sample is drawn in the numbering of the participants in global order (every agent's when
/// all participate), so it does not depend on the shards. A sharded span first gathers the
/// sample's coefficients on every shard (each from its owner), so every shard solves the
/// same sample.
fn sample_price(costs: &SeparablePolynomial, j: usize, capacity: f64, span: &Span<'_>) -> Option<f64> {
    let n = span.participants;
    if n < 8 * SAMPLE {
        return None;
    }
    let stride = n / SAMPLE;
    let at = |k: usize| k * stride + stride / 2;
    // `(k, i)`: the span's agent `i` (from its first) is sample `k`.
    let own = owned_samples(span, SAMPLE, &at);
    let mut terms = Vec::with_capacity(3 * SAMPLE);
    match span.group {
        None => {
            for &(k, i) in &own {
                terms.extend(costs.piece_terms(span.agents.start + i, j).map(|(coef, power)| Term {
                    agent: k,
                    resource: 0,
                    coef,
                    power,
                }));
            }
        }
        Some(g) => {
            // The sampled agents' coefficients, slot by slot, as an integer sum of bit
            // patterns in which only the owner of an agent gives it.
            let powers = costs.powers(j);
            let slots: Vec<Coefficients<'_>> = powers
                .iter()
                .map(|&p| {
                    costs
                        .coefficients_of(j, p, span.agents.clone())
                        .expect("every listed power has coefficients")
                })
                .collect();
            let mut buf = vec![0i64; SAMPLE * slots.len()];
            for &(k, i) in &own {
                for (s, coef) in slots.iter().enumerate() {
                    buf[k * slots.len() + s] = coef.at(i).to_bits() as i64;
                }
            }
            g.sum_i64(&mut buf);
            for (k, row) in buf.chunks(slots.len().max(1)).enumerate().take(SAMPLE) {
                // The terms in the order `piece_terms` gives them: by power, zeros left out.
                for (&b, &power) in row.iter().zip(&powers) {
                    let coef = f64::from_bits(b as u64);
                    if coef != 0.0 {
                        terms.push(Term {
                            agent: k,
                            resource: 0,
                            coef,
                            power,
                        });
                    }
                }
            }
        }
    }
    let sub = SeparablePolynomial::from_terms(SAMPLE, 1, &terms).ok()?;
    let mut xs = vec![0.0; SAMPLE];
    let cap = capacity * SAMPLE as f64 / n as f64;
    solve_resource(&sub, 0, cap, &mut xs, &Span::all(SAMPLE))
        .ok()
        .map(|r| r.price)
}

/// The samples `k < count` whose participant `at(k)` (in the numbering of the participants
/// in global order; `at` increasing) is one of the span's agents, with that agent's index
/// from the span's first.
fn owned_samples(span: &Span<'_>, count: usize, at: &dyn Fn(usize) -> usize) -> Vec<(usize, usize)> {
    let local = span.agents.len();
    match span.active {
        // Everyone participates: participant `p` is agent `p`.
        None => (0..count)
            .filter_map(|k| {
                let p = at(k);
                (span.agents.contains(&p)).then(|| (k, p - span.agents.start))
            })
            .collect(),
        Some(a) => {
            let mut out = Vec::new();
            let mut k = (0..count).find(|&k| at(k) >= span.before).unwrap_or(count);
            for (p, i) in (span.before..).zip((0..local).filter(|&i| a[i])) {
                if k == count {
                    break;
                }
                if p == at(k) {
                    out.push((k, i));
                    k += 1;
                }
            }
            out
        }
    }
}

/// Solves every resource for the span's agents: their `x*` column-major (`span.agents.len()`
/// rows), the prices and the total iterations (the same on every shard).
pub(crate) fn solve(
    costs: &SeparablePolynomial,
    capacities: &[f64],
    span: &Span<'_>,
) -> Result<(Vec<f64>, Vec<f64>, u64)> {
    let n = span.agents.len();
    let mut x = vec![0.0; n * capacities.len()];
    let mut prices = Vec::with_capacity(capacities.len());
    let mut iterations = 0u64;
    for (j, &c) in capacities.iter().enumerate() {
        let col = &mut x[j * n..(j + 1) * n];
        let s = solve_resource(costs, j, c, col, span)?;
        prices.push(s.price);
        iterations += u64::from(s.iterations);
    }
    Ok((x, prices, iterations))
}
