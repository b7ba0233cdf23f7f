//! Checking an answer against the optimality conditions of docs/model.md section 1: the
//! certificate every [`Optimum`] carries.

use super::Optimum;
use super::separable::Span;
use crate::cost::CostModel;
use crate::error::{AimdError, Result};
use crate::exact::{CHUNK_AGENTS, ExactSum, combine_exact};
use crate::model::scenario::Scenario;
use serde::{Deserialize, Serialize};

/// How far a candidate `(x, mu)` is from satisfying the KKT conditions of the social
/// optimum: `sum_i x_ij = C_j`, `x >= 0`, `d f_i / d x_ij = mu_j` where `x_ij > 0` and
/// `>= mu_j` where `x_ij = 0`; and how far its objective can be above the optimum.
///
/// Every residual is relative, so the same answer in other units has the same report:
/// derivative gaps are relative to the price scale `|mu_j|` (1 if `mu_j = 0`), demands
/// relative to the average share `C_j / n`, the objective gap relative to
/// `max(|objective|, sum_j |mu_j| C_j)`. An entry counts as positive ("active") when it
/// exceeds `threshold[j]`: an interior-point answer has tiny positive values where the
/// exact optimum has zeros.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KktReport {
    /// Primal feasibility of the capacities: `max_j |sum_i x_ij - C_j| / C_j`.
    pub capacity: f64,
    /// Primal feasibility of the signs: `max(0, -min_ij x_ij) / (C_j / n)`, how negative
    /// the most negative entry is.
    pub negativity: f64,
    /// Stationarity: `max |d f_i / d x_ij - mu_j| / |mu_j|` over the active entries.
    pub stationarity: f64,
    /// The complementary inequality where `x*_ij = 0`: `max max(0, mu_j - d f_i / d x_ij) /
    /// |mu_j|` over the inactive entries.
    pub dual_feasibility: f64,
    /// The threshold-free residual `max_ij |min(x_ij / (C_j / n), (d f_i / d x_ij - mu_j) /
    /// |mu_j|)|`, zero exactly at a KKT point.
    pub complementarity: f64,
    /// The objective gap: by convexity `sum_i f_i(x_i) - min <= sum_j (sum_i g_ij x_ij -
    /// C_j min_i g_ij)` (`g` the gradient at `x`; the Frank-Wolfe bound, exact for feasible
    /// `x`), relative to `max(|objective|, sum_j |mu_j| C_j)`.
    #[serde(default)]
    pub objective_gap: f64,
    /// Active entries per resource.
    pub active: Vec<usize>,
    /// The activity threshold used per resource.
    pub threshold: Vec<f64>,
}

impl KktReport {
    /// The largest of the six residuals.
    pub fn max_violation(&self) -> f64 {
        self.capacity
            .max(self.negativity)
            .max(self.stationarity)
            .max(self.dual_feasibility)
            .max(self.complementarity)
            .max(self.objective_gap)
    }

    /// Whether every residual is at most `tol`.
    pub fn holds(&self, tol: f64) -> bool {
        self.max_violation() <= tol
    }

    /// `capacity ..., stationarity ...`: the residuals in one line, for messages.
    pub fn summary(&self) -> String {
        format!(
            "capacity {:.1e}, negativity {:.1e}, stationarity {:.1e}, dual feasibility {:.1e}, \
             complementarity {:.1e}, objective gap {:.1e}",
            self.capacity,
            self.negativity,
            self.stationarity,
            self.dual_feasibility,
            self.complementarity,
            self.objective_gap
        )
    }
}

/// The activity threshold of [`kkt_report`], relative to the average share `C_j / n`.
pub const ACTIVITY_THRESHOLD: f64 = 1e-6;

/// [`kkt_report_with`] with the activity threshold `1e-6 * C_j / n`.
///
/// ```
/// # use aimd_core::{OptimumMethod, Scenario, optimum};
/// let s = Scenario::paper(1)?;
/// let opt = optimum::solve(&s, OptimumMethod::Separable)?;
/// let kkt = optimum::kkt_report(&s, &opt)?;
/// assert!(kkt.holds(1e-9), "{kkt:?}");
/// assert_eq!(kkt, opt.kkt); // the answer carries the same certificate
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
pub fn kkt_report(scenario: &Scenario, optimum: &Optimum) -> Result<KktReport> {
    kkt_report_with(scenario, optimum, ACTIVITY_THRESHOLD)
}

/// Measures the KKT residuals of `optimum` (its `x`, `prices` and `objective`) for
/// `scenario`'s costs; an entry is active when `x_ij > relative_threshold * C_j / n`.
pub fn kkt_report_with(scenario: &Scenario, optimum: &Optimum, relative_threshold: f64) -> Result<KktReport> {
    measure(
        scenario.agents().cost(),
        &scenario.capacities(),
        &optimum.x,
        &optimum.prices,
        optimum.objective,
        relative_threshold,
    )
}

/// The optimum's shape (`x_len` demands and `prices_len` prices for `n` agents and `m`
/// resources) and the activity threshold, checked before anything is measured.
fn check_inputs(n: usize, m: usize, x_len: usize, prices_len: usize, relative_threshold: f64) -> Result<()> {
    if x_len != n * m || prices_len != m {
        return Err(AimdError::input(
            "KKT check",
            format!(
                "the optimum has {} demands and {} prices, the scenario needs n*m = {} and m = {}",
                x_len,
                prices_len,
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
    Ok(())
}

/// Agents per block of cost and gradient calls: the whole population for custom costs
/// (a Python cost is called once per block).
pub(crate) fn block_size(cost: &CostModel) -> usize {
    if cost.is_thread_safe() {
        // The chunks of a shard (which starts on a multiple of them): sums over blocks are
        // then the same in one process and in shards.
        CHUNK_AGENTS
    } else {
        cost.n_agents().max(1)
    }
}

/// The residuals of `(x, prices)` with objective `objective` for `cost` and `capacities`.
pub(crate) fn measure(
    cost: &CostModel,
    caps: &[f64],
    x_all: &[f64],
    prices: &[f64],
    objective: f64,
    relative_threshold: f64,
) -> Result<KktReport> {
    if !cost.holds_all() {
        return Err(AimdError::input(
            "KKT check",
            "the costs held here are a window of the agents (one rank of a sharded run): the certificate \
             of the whole population needs every agent's costs",
        ));
    }
    let span = Span::all(cost.n_agents());
    measure_span(cost, caps, x_all, prices, objective, relative_threshold, &span)
}

/// [`measure`] of the span's part of `x` (`x_span` holds its agents, column-major), every
/// sum (per chunk of agents, added exactly), count and extreme combined with the other
/// shards': the same report on every shard, bit for bit that of one process. Only the
/// span's participants count (`span.active`; `n` is `span.participants`): an absent agent
/// is in no sum, count or extreme.
pub(crate) fn measure_span(
    cost: &CostModel,
    caps: &[f64],
    x_span: &[f64],
    prices: &[f64],
    objective: f64,
    relative_threshold: f64,
    span: &Span<'_>,
) -> Result<KktReport> {
    let (n, m) = (span.participants, caps.len());
    let rows = span.agents.len();
    check_inputs(rows, m, x_span.len(), prices.len(), relative_threshold)?;
    let grad = crate::cost::blocks::gradient_matrix(cost, x_span, span.agents.clone(), block_size(cost))?;
    let mut r = KktReport {
        capacity: 0.0,
        negativity: 0.0,
        stationarity: 0.0,
        dual_feasibility: 0.0,
        complementarity: 0.0,
        objective_gap: 0.0,
        active: vec![0; m],
        threshold: vec![0.0; m],
    };
    // Per resource: the sums of x and of g x (exact sums of chunk sums) and the active
    // count, and the extremes (the smallest derivative as the largest -g), all combined
    // over the shards before they are used.
    let mut sums = vec![ExactSum::new(); 2 * m];
    let mut active = vec![0i64; m];
    let mut extremes = vec![0.0; 4 + m];
    for j in 0..m {
        let share = caps[j] / n as f64;
        let thr = relative_threshold * share;
        r.threshold[j] = thr;
        let mu = prices[j];
        let scale = if mu != 0.0 { mu.abs() } else { 1.0 };
        let x = &x_span[j * rows..(j + 1) * rows];
        let g = &grad[j * rows..(j + 1) * rows];
        let mut gmin = f64::INFINITY;
        for (c, (xc, gc)) in x.chunks(CHUNK_AGENTS).zip(g.chunks(CHUNK_AGENTS)).enumerate() {
            let on = span.mask(c * CHUNK_AGENTS, xc.len());
            let (mut total, mut gx) = (0.0, 0.0);
            for (k, (&xi, &gi)) in xc.iter().zip(gc).enumerate() {
                if on.is_some_and(|a| !a[k]) {
                    continue;
                }
                let dev = (gi - mu) / scale;
                r.negativity = r.negativity.max(-xi / share);
                if xi > thr {
                    active[j] += 1;
                    r.stationarity = r.stationarity.max(dev.abs());
                } else {
                    r.dual_feasibility = r.dual_feasibility.max(-dev);
                }
                r.complementarity = r.complementarity.max((xi / share).min(dev).abs());
                total += xi;
                gx += gi * xi;
                gmin = gmin.min(gi);
            }
            sums[2 * j].add(total);
            sums[2 * j + 1].add(gx);
        }
        extremes[4 + j] = -gmin;
    }
    extremes[..4].copy_from_slice(&[r.negativity, r.stationarity, r.dual_feasibility, r.complementarity]);
    span.max_of(&mut extremes);
    let totals = combine_exact(&mut sums, &mut active, span.group);
    r.negativity = extremes[0];
    r.stationarity = extremes[1];
    r.dual_feasibility = extremes[2];
    r.complementarity = extremes[3];
    let (mut gap, mut price_scale) = (0.0, 0.0);
    for j in 0..m {
        let (total, gx, gmin) = (totals[2 * j], totals[2 * j + 1], -extremes[4 + j]);
        r.active[j] = active[j] as usize;
        r.capacity = r.capacity.max((total - caps[j]).abs() / caps[j]);
        gap += gx - caps[j] * gmin;
        price_scale += prices[j].abs() * caps[j];
    }
    // A positive gap over a zero scale is infinite (reported below), no gap is no gap.
    r.objective_gap = if gap > 0.0 {
        gap / objective.abs().max(price_scale)
    } else {
        0.0
    };
    finite(r)
}

/// The report, or the error of its first residual that is not finite.
fn finite(r: KktReport) -> Result<KktReport> {
    let residuals = [
        r.capacity,
        r.negativity,
        r.stationarity,
        r.dual_feasibility,
        r.complementarity,
        r.objective_gap,
    ];
    if let Some(v) = residuals.into_iter().find(|v| !v.is_finite()) {
        return Err(AimdError::input(
            "KKT check",
            format!("a residual is {v}: the optimum or the costs' derivatives there are not finite"),
        ));
    }
    Ok(r)
}
