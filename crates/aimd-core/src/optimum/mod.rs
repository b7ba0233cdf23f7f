//! The reference optimum (SPEC.md section 6): minimise `sum_i f_i(x_i)` subject to
//! `sum_i x_ij = C_j`, `x >= 0`.

use crate::config::OptimumMethod;
use crate::error::{AimdError, Result};
use crate::scenario::Scenario;
use serde::{Deserialize, Serialize};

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

/// Options of the solve.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveOptions {
    /// Let clarabel print its iteration log.
    pub verbose: bool,
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self { verbose: false }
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
    /// Iterations of the solver (clarabel's, or the price search's outer iterations).
    pub iterations: u64,
    /// Wall time of the solve.
    pub seconds: f64,
    /// A warning worth showing (e.g. clarabel's `AlmostSolved`, with its residuals).
    pub warning: Option<String>,
}

/// Computes the reference optimum of `scenario` with `method`.
pub fn solve(scenario: &Scenario, method: OptimumMethod) -> Result<Optimum> {
    solve_with(scenario, method, &SolveOptions::default())
}

/// [`solve`] with options.
pub fn solve_with(_scenario: &Scenario, _method: OptimumMethod, _options: &SolveOptions) -> Result<Optimum> {
    Err(AimdError::Solver {
        method: "auto",
        status: "Unimplemented".into(),
        detail: "the optimum is not built yet".into(),
    })
}
