//! Checking an answer against the optimality conditions of docs/model.md section 1.

use super::Optimum;
use crate::error::{AimdError, Result};
use crate::metrics;
use crate::scenario::Scenario;
use serde::{Deserialize, Serialize};

/// How far a candidate `(x, mu)` is from satisfying the KKT conditions of the social
/// optimum: `sum_i x_ij = C_j`, `x >= 0`, `d f_i / d x_ij = mu_j` where `x_ij > 0` and
/// `>= mu_j` where `x_ij = 0`.
///
/// Derivative gaps are relative to the price scale `|mu_j|` (1 if `mu_j = 0`), demands
/// relative to the average share `C_j / n`. An entry counts as positive ("active") when it
/// exceeds `threshold[j]`: an interior-point answer has tiny positive values where the
/// exact optimum has zeros.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KktReport {
    /// `max_j |sum_i x_ij - C_j| / C_j`.
    pub capacity: f64,
    /// `max(0, -min_ij x_ij) / (C_j / n)`: how negative the most negative entry is.
    pub negativity: f64,
    /// `max |d f_i / d x_ij - mu_j| / |mu_j|` over the active entries.
    pub stationarity: f64,
    /// `max max(0, mu_j - d f_i / d x_ij) / |mu_j|` over the inactive entries.
    pub dual_feasibility: f64,
    /// The threshold-free residual `max_ij |min(x_ij / (C_j / n), (d f_i / d x_ij - mu_j) /
    /// |mu_j|)|`, zero exactly at a KKT point.
    pub complementarity: f64,
    /// Active entries per resource.
    pub active: Vec<usize>,
    /// The activity threshold used per resource.
    pub threshold: Vec<f64>,
}

impl KktReport {
    /// The largest of the five residuals.
    pub fn max_violation(&self) -> f64 {
        self.capacity
            .max(self.negativity)
            .max(self.stationarity)
            .max(self.dual_feasibility)
            .max(self.complementarity)
    }

    /// Whether every residual is at most `tol`.
    pub fn holds(&self, tol: f64) -> bool {
        self.max_violation() <= tol
    }
}

/// [`kkt_report_with`] with the activity threshold `1e-6 * C_j / n`.
///
/// ```
/// # use aimd_core::{OptimumMethod, Scenario, optimum};
/// let s = Scenario::paper(1)?;
/// let opt = optimum::solve(&s, OptimumMethod::Separable)?;
/// let kkt = optimum::kkt_report(&s, &opt)?;
/// assert!(kkt.holds(1e-9), "{kkt:?}");
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
pub fn kkt_report(scenario: &Scenario, optimum: &Optimum) -> Result<KktReport> {
    kkt_report_with(scenario, optimum, 1e-6)
}

/// Measures the KKT residuals of `optimum` (its `x` and `prices`) for `scenario`'s costs;
/// an entry is active when `x_ij > relative_threshold * C_j / n`.
pub fn kkt_report_with(scenario: &Scenario, optimum: &Optimum, relative_threshold: f64) -> Result<KktReport> {
    let (n, m) = (scenario.n_agents(), scenario.n_resources());
    if optimum.x.len() != n * m || optimum.prices.len() != m {
        return Err(AimdError::input(
            "KKT check",
            format!(
                "the optimum has {} demands and {} prices, the scenario needs n*m = {} and m = {}",
                optimum.x.len(),
                optimum.prices.len(),
                n * m,
                m
            ),
        ));
    }
    if !(relative_threshold.is_finite() && relative_threshold >= 0.0) {
        return Err(AimdError::parameter(
            "relative_threshold",
            relative_threshold,
            "a finite number >= 0",
        ));
    }
    let cost = scenario.agents().cost();
    let grad = metrics::gradient_matrix(cost, &optimum.x, 0..n, 4096)?;
    let caps = scenario.capacities();
    let mut r = KktReport {
        capacity: 0.0,
        negativity: 0.0,
        stationarity: 0.0,
        dual_feasibility: 0.0,
        complementarity: 0.0,
        active: vec![0; m],
        threshold: vec![0.0; m],
    };
    for j in 0..m {
        let share = caps[j] / n as f64;
        let thr = relative_threshold * share;
        r.threshold[j] = thr;
        let mu = optimum.prices[j];
        let scale = if mu != 0.0 { mu.abs() } else { 1.0 };
        let x = &optimum.x[j * n..(j + 1) * n];
        let g = &grad[j * n..(j + 1) * n];
        let total: f64 = x.iter().sum();
        r.capacity = r.capacity.max((total - caps[j]).abs() / caps[j]);
        for (&xi, &gi) in x.iter().zip(g) {
            let gap = (gi - mu) / scale;
            r.negativity = r.negativity.max(-xi / share);
            if xi > thr {
                r.active[j] += 1;
                r.stationarity = r.stationarity.max(gap.abs());
            } else {
                r.dual_feasibility = r.dual_feasibility.max(-gap);
            }
            r.complementarity = r.complementarity.max((xi / share).min(gap).abs());
        }
    }
    for v in [r.capacity, r.stationarity, r.dual_feasibility, r.complementarity] {
        if !v.is_finite() {
            return Err(AimdError::input(
                "KKT check",
                format!("a residual is {v}: the optimum or the costs' derivatives there are not finite"),
            ));
        }
    }
    Ok(r)
}
