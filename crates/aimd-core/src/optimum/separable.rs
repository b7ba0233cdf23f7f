//! The exact separable price search (SPEC.md section 6).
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
//! The passes over agents run on rayon in fixed chunks whose partial sums are added in
//! chunk order, so the answer does not depend on the number of threads.

use crate::cost::SeparablePolynomial;
use crate::error::{AimdError, Result};
use rayon::prelude::*;

/// Agents per parallel work item (fixed, so reductions do not depend on the thread count).
const CHUNK: usize = 2048;
/// The price search stops when `|D(mu) - C| <= DEMAND_TOL * C`.
const DEMAND_TOL: f64 = 1e-13;
/// Per-agent Newton stops once the step is below this fraction of `x`: the quadratic
/// convergence then leaves an error of order `STEP_TOL^2`.
const STEP_TOL: f64 = 1e-9;
/// Iteration limits (never reached on valid input; they turn a bug into an error).
const MAX_INNER: u32 = 200;
const MAX_OUTER: u32 = 200;
/// Switch from power steps to Newton steps once `|g - mu| <= FAR * |mu - g(0)|`.
const FAR: f64 = 0.2;

/// `x^k` for small integer `k` without `powf`.
#[inline(always)]
fn powi(x: f64, k: u32) -> f64 {
    match k {
        0 => 1.0,
        1 => x,
        2 => x * x,
        3 => x * x * x,
        4 => {
            let x2 = x * x;
            x2 * x2
        }
        5 => {
            let x2 = x * x;
            x2 * x2 * x
        }
        6 => {
            let x3 = x * x * x;
            x3 * x3
        }
        _ => x.powi(k as i32),
    }
}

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
    coef: &'a [f64],
    /// `p`
    p: f64,
    /// `p * (p - 1)`
    pp1: f64,
    curv: Curv,
}

/// The pieces `f_ij` of one resource `j` for all agents.
#[derive(Debug, Clone)]
struct Piece<'a> {
    /// Coefficients of the linear terms (`f_ij'(0)`), if any agent has one.
    lin: Option<&'a [f64]>,
    slots: Vec<Slot<'a>>,
}

/// Why a per-agent solve failed (only on bugs or non-finite arithmetic).
#[derive(Debug, Clone, Copy)]
struct AgentFailure {
    agent: usize,
    x: f64,
    mu: f64,
}

impl<'a> Piece<'a> {
    fn new(costs: &'a SeparablePolynomial, j: usize) -> Self {
        let mut lin = None;
        let mut slots = Vec::new();
        for p in costs.powers(j) {
            let coef = costs.coefficients(j, p).expect("every listed power has coefficients");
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
        self.lin.map_or(0.0, |l| l[i])
    }

    /// `(f_ij'(x) - f_ij'(0), f_ij''(x))` for `x > 0`.
    #[inline]
    fn eval(&self, i: usize, x: f64) -> (f64, f64) {
        let (mut g, mut h) = (0.0, 0.0);
        for s in &self.slots {
            let c = s.coef[i];
            if c == 0.0 {
                continue;
            }
            let xe = match s.curv {
                Curv::Int(k) => powi(x, k),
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
    fn demand(&self, i: usize, mu: f64, x0: f64) -> Result<(f64, f64), AgentFailure> {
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
                x - r / h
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
            let step = (xn - x).abs();
            x = xn;
            if (newton && step <= STEP_TOL * x) || (hi.is_finite() && hi - lo <= 4.0 * f64::EPSILON * hi) {
                return Ok((x, 1.0 / h));
            }
        }
        Err(AgentFailure { agent: i, x, mu })
    }

    /// `(D(mu), D'(mu))`, updating the demands in `x` in place (their previous values are
    /// the warm starts; `start` replaces a previous `0`).
    fn total_demand(&self, mu: f64, x: &mut [f64], start: f64) -> Result<(f64, f64), AgentFailure> {
        let parts: Vec<Result<(f64, f64), AgentFailure>> = x
            .par_chunks_mut(CHUNK)
            .enumerate()
            .map(|(c, xs)| {
                let base = c * CHUNK;
                let (mut d, mut dd) = (0.0, 0.0);
                for (k, xi) in xs.iter_mut().enumerate() {
                    let x0 = if *xi > 0.0 { *xi } else { start };
                    let (v, ih) = self.demand(base + k, mu, x0)?;
                    *xi = v;
                    d += v;
                    dd += ih;
                }
                Ok((d, dd))
            })
            .collect();
        let (mut d, mut dd) = (0.0, 0.0);
        for p in parts {
            let (a, b) = p?;
            d += a;
            dd += b;
        }
        Ok((d, dd))
    }

    /// `(min_i f_ij'(0), max_i f_ij'(s), mean_i f_ij'(s))`: a price at which nobody
    /// demands anything, one at which everybody demands at least `s`, and a first guess.
    fn price_bracket(&self, n: usize, s: f64) -> (f64, f64, f64) {
        let parts: Vec<(f64, f64, f64)> = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let (mut lo, mut hi, mut sum) = (f64::INFINITY, 0.0f64, 0.0);
                for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                    let g0 = self.g0(i);
                    let gs = g0 + self.eval(i, s).0;
                    lo = lo.min(g0);
                    hi = hi.max(gs);
                    sum += gs;
                }
                (lo, hi, sum)
            })
            .collect();
        let (lo, hi, sum) = parts
            .into_iter()
            .fold((f64::INFINITY, 0.0f64, 0.0), |(a, b, s), (c, d, t)| {
                (a.min(c), b.max(d), s + t)
            });
        (lo, hi, sum / n as f64)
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

/// Solves resource `j` in place: `x` is its column of `x*` (length `n`, any content on
/// entry).
pub(crate) fn solve_resource(
    costs: &SeparablePolynomial,
    j: usize,
    capacity: f64,
    x: &mut [f64],
) -> Result<ResourceSolution> {
    let n = costs.n_agents();
    let piece = Piece::new(costs, j);
    let share = capacity / n as f64;
    // D(mu_lo) = 0 < C <= D(mu_hi).
    let (mut mu_lo, mut mu_hi, guess) = piece.price_bracket(n, share);
    let base = mu_lo;
    if !(mu_hi.is_finite() && mu_hi > mu_lo) {
        return Err(failure(
            j,
            format!("no valid price bracket ([{mu_lo:e}, {mu_hi:e}]) at the capacity share {share:e}"),
        ));
    }
    x.fill(share);
    // Start at the average agent's derivative at its share of the capacity.
    let mut mu = if guess > mu_lo && guess <= mu_hi { guess } else { mu_hi };
    let agent_failure = |e: AgentFailure| {
        failure(
            j,
            format!(
                "agent {} has no finite demand at price {:e} (last iterate {:e})",
                e.agent, e.mu, e.x
            ),
        )
    };
    for it in 1..=MAX_OUTER {
        let (d, dd) = piece.total_demand(mu, x, share).map_err(agent_failure)?;
        let r = d - capacity;
        if r.abs() <= DEMAND_TOL * capacity {
            return Ok(ResourceSolution {
                price: mu,
                iterations: it,
            });
        }
        if r > 0.0 {
            mu_hi = mu;
        } else {
            mu_lo = mu;
        }
        if mu_hi - mu_lo <= 4.0 * f64::EPSILON * mu_hi.abs() {
            // The price is determined to rounding; the residual is summation error.
            return Ok(ResourceSolution {
                price: mu,
                iterations: it,
            });
        }
        let above = mu - base;
        let mut mn = if d > 0.0 && dd > 0.0 && r.abs() > FAR * capacity {
            // Far from the answer D behaves like a power of (mu - base).
            let elasticity = above * dd / d;
            base + above * (capacity / d).powf(1.0 / elasticity)
        } else if dd > 0.0 {
            mu - r / dd
        } else {
            f64::NAN
        };
        if !(mn > mu_lo && mn < mu_hi) {
            mn = 0.5 * (mu_lo + mu_hi);
        }
        mu = mn;
    }
    Err(failure(
        j,
        format!("{MAX_OUTER} price iterations, bracket [{mu_lo:e}, {mu_hi:e}]"),
    ))
}

/// Solves every resource: `x*` column-major, the prices and the total iterations.
pub(crate) fn solve(costs: &SeparablePolynomial, capacities: &[f64]) -> Result<(Vec<f64>, Vec<f64>, u64)> {
    let n = costs.n_agents();
    let mut x = vec![0.0; n * capacities.len()];
    let mut prices = Vec::with_capacity(capacities.len());
    let mut iterations = 0u64;
    for (j, (&c, col)) in capacities.iter().zip(x.chunks_mut(n)).enumerate() {
        let s = solve_resource(costs, j, c, col)?;
        prices.push(s.price);
        iterations += u64::from(s.iterations);
    }
    Ok((x, prices, iterations))
}
