//! How an agent that heard an event backs off ([`Decrease`]): D-AIMD, S-AIMD and classic
//! AIMD, the one place the algorithms differ; and the scaling factors `lambda` they take.

use super::lanes::{first_non_finite, lane_sum};
use super::param::Param;

/// How an agent that heard a capacity event backs off: the one place the algorithms differ.
pub(crate) trait Decrease: Copy {
    /// The new demand of agent `i` from its demand `x`; a `lambda` the clamp into `[0, 1]`
    /// changed is counted in `clamped`.
    fn decrease(self, i: usize, x: f64, clamped: &mut u64) -> f64;
    /// The rule of agents `lo..lo + len` only (see [`Param::span`]).
    fn span(self, lo: usize, len: usize) -> Self;
    /// Whether the rule has raw scaling factors ([`raw`](Decrease::raw)).
    const RAW: bool = false;
    /// The raw scaling factor of agent `i` (0 for a rule without one): the kernel adds them
    /// up as it reads them, so that a chunk whose factors need checking ([`bad_factor`]
    /// (Decrease::bad_factor)) needs no pass of its own when they are finite.
    #[inline(always)]
    fn raw(self, _i: usize) -> f64 {
        0.0
    }
    /// The first non-finite raw factor of the chunk, as the chunk's `gradient` error, where
    /// the factors are a cost's fresh values to check (else `None`). Which one is first does
    /// not depend on the order any sum of them was taken in: a non-finite value makes every
    /// sum non-finite, and a sum of finite values that overflows finds none.
    #[inline(always)]
    fn bad_factor(self) -> Option<(usize, &'static str, f64)> {
        None
    }
}

/// The first non-finite value of `lambda` as a `gradient` error if `check` (see
/// [`Decrease::bad_factor`]).
#[inline(always)]
pub(super) fn bad_factor(check: bool, lambda: &[f64]) -> Option<(usize, &'static str, f64)> {
    if check && !lane_sum(lambda).is_finite() {
        first_non_finite(lambda, "gradient")
    } else {
        None
    }
}

/// D-AIMD: `x *= lambda * beta + 1 - lambda` (docs/model.md section 2).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Deterministic<'a, B> {
    /// Raw (unclamped) scaling factors of the chunk's agents, before `gamma`.
    pub lambda: &'a [f64],
    /// Multiplies every `lambda` first (the `Gamma` of ratios not yet scaled, else 1).
    pub gamma: f64,
    pub beta: B,
    /// Whether `lambda` holds a cost's fresh values, not yet checked for finiteness (see
    /// [`Decrease::bad_factor`]).
    pub check: bool,
}

/// S-AIMD: with probability `lambda`, `x *= beta`; `uniform.at(i)` in `[0, 1)` (docs/model.md
/// section 4).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Stochastic<'a, B, U> {
    /// Raw (unclamped) scaling factors of the chunk's agents, before `gamma`.
    pub lambda: &'a [f64],
    /// Multiplies every `lambda` first (the `Gamma` of ratios not yet scaled, else 1).
    pub gamma: f64,
    /// The agents' draws: a slice the draws were filled into, or a keyed stream that computes
    /// each agent's draw inside the loop (`draws::Stream`, the AVX-512 copy's).
    pub uniform: U,
    pub beta: B,
    /// As [`Deterministic::check`].
    pub check: bool,
}

/// Classic AIMD: `lambda = 1`, `x *= beta`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Classic<B> {
    pub beta: B,
}

/// The rule of a chunk in which nobody backs off (never asked).
#[derive(Debug, Clone, Copy)]
pub(crate) struct NoDecrease;

impl<B: Param> Decrease for Deterministic<'_, B> {
    const RAW: bool = true;
    #[inline(always)]
    fn decrease(self, i: usize, x: f64, clamped: &mut u64) -> f64 {
        let lam = clamp_lambda(self.gamma * self.lambda[i], clamped);
        (lam * self.beta.at(i) + 1.0 - lam) * x
    }
    #[inline(always)]
    fn span(self, lo: usize, len: usize) -> Self {
        Self {
            lambda: &self.lambda[lo..lo + len],
            gamma: self.gamma,
            beta: self.beta.span(lo, len),
            check: self.check,
        }
    }
    #[inline(always)]
    fn raw(self, i: usize) -> f64 {
        self.lambda[i]
    }
    #[inline(always)]
    fn bad_factor(self) -> Option<(usize, &'static str, f64)> {
        bad_factor(self.check, self.lambda)
    }
}

impl<B: Param, U: Param> Decrease for Stochastic<'_, B, U> {
    const RAW: bool = true;
    #[inline(always)]
    fn decrease(self, i: usize, x: f64, clamped: &mut u64) -> f64 {
        let lam = clamp_lambda(self.gamma * self.lambda[i], clamped);
        if self.uniform.at(i) < lam {
            self.beta.at(i) * x
        } else {
            x
        }
    }
    #[inline(always)]
    fn span(self, lo: usize, len: usize) -> Self {
        Self {
            lambda: &self.lambda[lo..lo + len],
            gamma: self.gamma,
            uniform: self.uniform.span(lo, len),
            beta: self.beta.span(lo, len),
            check: self.check,
        }
    }
    #[inline(always)]
    fn raw(self, i: usize) -> f64 {
        self.lambda[i]
    }
    #[inline(always)]
    fn bad_factor(self) -> Option<(usize, &'static str, f64)> {
        bad_factor(self.check, self.lambda)
    }
}

impl<B: Param> Decrease for Classic<B> {
    #[inline(always)]
    fn decrease(self, i: usize, x: f64, _clamped: &mut u64) -> f64 {
        self.beta.at(i) * x
    }
    #[inline(always)]
    fn span(self, lo: usize, len: usize) -> Self {
        Self {
            beta: self.beta.span(lo, len),
        }
    }
}

impl Decrease for NoDecrease {
    #[inline(always)]
    fn decrease(self, _i: usize, x: f64, _clamped: &mut u64) -> f64 {
        x
    }
    #[inline(always)]
    fn span(self, _lo: usize, _len: usize) -> Self {
        self
    }
}

/// Raw scaling factors `Gamma * grad / xbar` into `lambda` (in place over the gradients),
/// with the rule of docs/model.md section 2.2 where `xbar = 0`: `ratio_at_zero(i)` gives the finite limit of
/// `grad / x` or `None` (then `lambda = 1`).
#[inline(always)]
pub(crate) fn scaling_factors(
    gamma_norm: f64,
    xbar: &[f64],
    grad_to_lambda: &mut [f64],
    ratio_at_zero: impl Fn(usize) -> Option<f64>,
) {
    let n = grad_to_lambda.len();
    let xbar = &xbar[..n];
    let mut any_zero = false;
    for i in 0..n {
        grad_to_lambda[i] = gamma_norm * grad_to_lambda[i] / xbar[i];
        any_zero |= xbar[i] == 0.0;
    }
    if any_zero {
        for i in 0..n {
            if xbar[i] == 0.0 {
                grad_to_lambda[i] = ratio_at_zero(i).map_or(1.0, |r| gamma_norm * r);
            }
        }
    }
}

/// `lambda` clamped into `[0, 1]`, counting every evaluation the clamp changed.
#[inline(always)]
pub(crate) fn clamp_lambda(raw: f64, clamped: &mut u64) -> f64 {
    let lam = raw.clamp(0.0, 1.0);
    // NaN compares unequal and is counted too; the finiteness check then stops the run.
    *clamped += u64::from(lam != raw);
    lam
}
