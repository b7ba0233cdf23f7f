//! The reference optimum (docs/model.md section 6): minimise `sum_i f_i(x_i)` subject to
//! `sum_i x_ij = C_j`, `x >= 0`.
//!
//! Two methods, which must agree:
//! - **clarabel**: the problem as a conic program (linear terms into the linear objective,
//!   quadratic terms and the coupled family's `Q_i` into the quadratic objective, every other
//!   power `x^p` as an epigraph variable in a 3-d power cone of exponent `1/p`), solved by an
//!   interior-point method; the prices are the duals of the capacity rows;
//! - **separable**: for separable costs, the exact price search: per resource, the price
//!   `mu_j` at which the agents' demands `x_ij(mu_j)` (the root of `f_ij'(x) = mu_j`, or `0`
//!   where `f_ij'(0) >= mu_j`) add up to `C_j`. It runs in parallel over agents and handles
//!   millions of agents in a fraction of a second.
//!
//! [`solve`] picks the separable method for separable costs and clarabel otherwise;
//! [`kkt_report`] checks any answer against the optimality conditions.
//!
//! ```
//! use aimd_core::{OptimumMethod, Scenario, SolvedBy, optimum};
//!
//! let s = Scenario::paper(1)?;
//! let fast = optimum::solve(&s, OptimumMethod::Auto)?;
//! assert_eq!(fast.method, SolvedBy::Separable);
//! let conic = optimum::solve(&s, OptimumMethod::Clarabel)?;
//! assert!((fast.objective / conic.objective - 1.0).abs() < 1e-8);
//! // Every agent's derivative equals the price where it gets something.
//! assert!(optimum::kkt_report(&s, &fast)?.holds(1e-9));
//! # Ok::<(), aimd_core::AimdError>(())
//! ```

mod conic;
mod kkt;
mod separable;

pub use kkt::{KktReport, kkt_report, kkt_report_with};

use crate::config::OptimumMethod;
use crate::cost::CostModel;
use crate::error::{AimdError, Result};
use crate::metrics;
use crate::scenario::Scenario;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The method that actually ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SolvedBy {
    /// The conic program, solved by clarabel.
    Clarabel,
    /// The exact separable price search.
    Separable,
}

impl SolvedBy {
    /// `clarabel` or `separable`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Clarabel => "clarabel",
            Self::Separable => "separable",
        }
    }
}

/// Options of the solve (the clarabel ones do not affect the separable method, which always
/// solves to rounding accuracy).
#[derive(Debug, Clone, PartialEq)]
pub struct SolveOptions {
    /// Let clarabel print its iteration log (default: silent).
    pub verbose: bool,
    /// clarabel's absolute and relative duality-gap and feasibility tolerance, in
    /// `[1e-14, 1e-3]` (default `1e-12`, much tighter than clarabel's own `1e-8`: the error
    /// in `x*` goes roughly like the square root of the duality gap, and `1e-12` is what
    /// makes clarabel's `x*` agree with the exact price search to about `1e-6`).
    pub tolerance: f64,
    /// clarabel's iteration limit, `>= 1` (default 500).
    pub max_iter: u32,
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self {
            verbose: false,
            tolerance: 1e-12,
            max_iter: 500,
        }
    }
}

impl SolveOptions {
    /// Checks the fields.
    pub fn validate(&self) -> Result<()> {
        if !(1e-14..=1e-3).contains(&self.tolerance) {
            return Err(AimdError::parameter(
                "tolerance",
                self.tolerance,
                "a number in [1e-14, 1e-3]",
            ));
        }
        if self.max_iter == 0 {
            return Err(AimdError::parameter("max_iter", self.max_iter, "an integer >= 1"));
        }
        Ok(())
    }
}

/// The centralized optimum `x*` and its prices.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Optimum {
    /// `x*`, column-major `n x m` (resource `j` at `[j*n .. (j+1)*n]`).
    pub x: Vec<f64>,
    /// The price `mu_j` of each resource (KKT multiplier of its capacity constraint).
    pub prices: Vec<f64>,
    /// `sum_i f_i(x*_i)`.
    pub objective: f64,
    /// Which method ran.
    pub method: SolvedBy,
    /// Iterations of the solver: clarabel's interior-point iterations, or the price
    /// search's price iterations summed over resources.
    pub iterations: u64,
    /// Wall time of the solve.
    pub seconds: f64,
    /// A warning worth showing (e.g. clarabel's `AlmostSolved`, with its residuals).
    pub warning: Option<String>,
}

/// Computes the reference optimum of `scenario` with `method`.
///
/// `Auto` uses the separable price search for separable costs and clarabel otherwise.
///
/// Errors: `Separable` forced on costs that are not separable, any method on custom costs
/// (they have no conic form and no separable structure the engine can see), and every
/// clarabel status other than `Solved` or `AlmostSolved` (the latter is returned with
/// [`Optimum::warning`] set).
///
/// ```
/// use aimd_core::{Agents, CoupledQuadratic, OptimumMethod, Resource, Scenario, SolvedBy, optimum};
///
/// // Two agents, one resource of capacity 3: f_0 = x^2, f_1 = x^2 / 2 + x.
/// let f = CoupledQuadratic::new(2, 1, vec![2.0, 1.0], vec![0.0, 1.0])?;
/// let r = Resource::new("R", 3.0, 0.01, 0.5, 0.1)?;
/// let s = Scenario::new(vec![r], Agents::quadratic(f))?;
/// let opt = optimum::solve(&s, OptimumMethod::Auto)?;
/// assert_eq!(opt.method, SolvedBy::Clarabel);
/// // 2 x_0 = x_1 + 1 = mu with x_0 + x_1 = 3: x = (4/3, 5/3), mu = 8/3.
/// assert!((opt.x[0] - 4.0 / 3.0).abs() < 1e-7 && (opt.prices[0] - 8.0 / 3.0).abs() < 1e-7);
/// assert!(optimum::solve(&s, OptimumMethod::Separable).is_err());
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
pub fn solve(scenario: &Scenario, method: OptimumMethod) -> Result<Optimum> {
    solve_with(scenario, method, &SolveOptions::default())
}

/// [`solve`] with options.
pub fn solve_with(scenario: &Scenario, method: OptimumMethod, options: &SolveOptions) -> Result<Optimum> {
    options.validate()?;
    let start = Instant::now();
    let cost = scenario.agents().cost();
    let caps = scenario.capacities();
    let (x, prices, iterations, by, warning) = match (method, cost) {
        (_, CostModel::Custom(_)) => {
            return Err(AimdError::input(
                "optimum",
                "custom cost functions have no conic form and no separable structure the engine can \
                 use, so the reference optimum cannot be computed: switch it off (RunConfig.optimum \
                 = None) or express the costs as separable polynomials or coupled quadratics",
            ));
        }
        (OptimumMethod::Auto | OptimumMethod::Separable, CostModel::Separable(c)) => {
            let (x, p, it) = separable::solve(c, &caps)?;
            (x, p, it, SolvedBy::Separable, None)
        }
        (OptimumMethod::Separable, other) => {
            return Err(AimdError::parameter(
                "optimum method",
                "separable",
                format!(
                    "\"auto\" or \"clarabel\" for {} costs (the separable price search needs costs \
                     that are a sum of one-variable pieces)",
                    other.kind()
                ),
            ));
        }
        (OptimumMethod::Auto | OptimumMethod::Clarabel, CostModel::Quadratic(c)) => {
            let s = conic::solve_quadratic(c, &caps, options)?;
            (s.x, s.prices, s.iterations, SolvedBy::Clarabel, s.warning)
        }
        (OptimumMethod::Clarabel, CostModel::Separable(c)) => {
            let s = conic::solve_separable(c, &caps, options)?;
            (s.x, s.prices, s.iterations, SolvedBy::Clarabel, s.warning)
        }
    };
    let objective = metrics::social_cost(cost, &x, 0..scenario.n_agents(), 4096)?;
    if !objective.is_finite() {
        return Err(AimdError::Solver {
            method: by.name(),
            status: "NonFinite".into(),
            detail: format!("the social cost at the computed optimum is {objective}"),
        });
    }
    Ok(Optimum {
        x,
        prices,
        objective,
        method: by,
        iterations,
        seconds: start.elapsed().as_secs_f64(),
        warning,
    })
}
