//! What is measured at a recorded step: consensus of derivatives, social costs and the
//! distance to the reference optimum. Reductions run over fixed blocks of agents whose
//! partials are combined exactly ([`ExactSum`]), so the numbers depend neither on the thread
//! count nor on how the agents are split into shards.

use crate::columns::{Columns, ColumnsMut};
use crate::cost::{Cost, CostModel, Gradient};
use crate::error::{AimdError, Result};
use crate::exact::{Combine, ExactSum, LIMBS};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Summary of `grad_j f_i(xbar_i)` across agents for one resource.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GradientStats {
    /// Smallest derivative.
    pub min: f64,
    /// Largest derivative.
    pub max: f64,
    /// Mean derivative.
    pub mean: f64,
    /// Population standard deviation.
    pub std: f64,
    /// Relative spread `(max - min) / |mean|` (0 when all are equal, including all 0).
    pub spread: f64,
}

/// Distance of the averages to the reference optimum `x*`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Distance {
    /// Per resource, `sum_i |xbar_ij - x*_ij| / sum_i x*_ij`.
    pub mean_rel: Vec<f64>,
    /// Per resource, `max_i |xbar_ij - x*_ij|`.
    pub max_abs: Vec<f64>,
    /// `sum_i f_i(xbar_i) / sum_i f_i(x*_i)`.
    pub cost_ratio: f64,
}

/// The metrics of one recorded step, over the agents participating at that step.
///
/// A step at which nobody participates (every agent has left) is legal: its sums and
/// costs are 0, its gradient statistics are all 0 (not NaN), and it has no `distance`
/// (there is no optimum for an empty population).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// The step `k` (state `x(k)`).
    pub step: u64,
    /// Per resource, `sum_i x_ij(k)`.
    pub total_demand: Vec<f64>,
    /// Per resource, capacity events sent so far.
    pub events: Vec<u64>,
    /// Per resource, `sum_i xbar_ij(k)`.
    pub sum_average: Vec<f64>,
    /// Per resource, the consensus of derivatives at the averages.
    pub gradient: Vec<GradientStats>,
    /// Per resource, clamped `lambda` evaluations so far.
    pub lambda_clamped: Vec<u64>,
    /// Per resource, the control unit's threshold factor `gamma_j` at this step (fixed, or
    /// as the adaptive controller has moved it).
    #[serde(default)]
    pub threshold: Vec<f64>,
    /// Social cost of the averages, `sum_i f_i(xbar_i(k))`.
    pub cost_average: f64,
    /// Social cost of the current demands, `sum_i f_i(x_i(k))`.
    pub cost_demand: f64,
    /// Distance to the optimum, when one was computed (`None` at a step without participants).
    /// With moving capacities it is the distance to `x*(k)`, the optimum for the capacities
    /// in force at this step.
    pub distance: Option<Distance>,
    /// Per resource, the capacity in force at this step, `C_j(k)`; empty when the run's
    /// capacities are constant (the records, and every output, are then as without it).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub capacity: Vec<f64>,
}

#[derive(Debug, Clone, Copy)]
struct Moments {
    count: f64,
    mean: f64,
    m2: f64,
    min: f64,
    max: f64,
}

impl Moments {
    const EMPTY: Self = Self {
        count: 0.0,
        mean: 0.0,
        m2: 0.0,
        min: f64::INFINITY,
        max: f64::NEG_INFINITY,
    };

    #[cfg(test)]
    fn of(v: &[f64]) -> Self {
        Self::of_masked(v, None)
    }

    fn of_masked(v: &[f64], active: Option<&[bool]>) -> Self {
        let mut s = Self::EMPTY;
        for (i, &x) in v.iter().enumerate() {
            if active.is_some_and(|a| !a[i]) {
                continue;
            }
            s.count += 1.0;
            let d = x - s.mean;
            s.mean += d / s.count;
            s.m2 += d * (x - s.mean);
            s.min = s.min.min(x);
            s.max = s.max.max(x);
        }
        s
    }

    /// Chan et al.'s pairwise combination (the record combines blocks exactly instead).
    #[cfg(test)]
    fn merge(self, o: Self) -> Self {
        if o.count == 0.0 {
            return self;
        }
        if self.count == 0.0 {
            return o;
        }
        let count = self.count + o.count;
        let d = o.mean - self.mean;
        Self {
            count,
            mean: self.mean + d * o.count / count,
            m2: self.m2 + o.m2 + d * d * self.count * o.count / count,
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    fn stats(self) -> GradientStats {
        if self.count == 0.0 {
            // Nobody participates: report zeros rather than NaN.
            return GradientStats {
                min: 0.0,
                max: 0.0,
                mean: 0.0,
                std: 0.0,
                spread: 0.0,
            };
        }
        let std = (self.m2 / self.count).max(0.0).sqrt();
        let range = self.max - self.min;
        let spread = if range == 0.0 { 0.0 } else { range / self.mean.abs() };
        GradientStats {
            min: self.min,
            max: self.max,
            mean: self.mean,
            std,
            spread,
        }
    }
}

struct BlockMetrics {
    grad: Vec<Moments>,
    /// Per resource, the plain sum of the block's derivatives (for the exact mean).
    grad_sum: Vec<f64>,
    sum_avg: Vec<f64>,
    cost_avg: f64,
    cost_dem: f64,
    abs_dist: Vec<f64>,
    max_abs: Vec<f64>,
    sum_opt: Vec<f64>,
}

/// Inputs of a record pass.
pub(crate) struct RecordInput<'a> {
    pub cost: &'a CostModel,
    /// The agents of `demand`/`average` are global agents `offset..offset + n`.
    pub offset: usize,
    pub n: usize,
    pub m: usize,
    pub block: usize,
    pub step: u64,
    pub demand: &'a [f64],
    pub average: &'a [f64],
    /// The optimum of the same agents (`n x m`) and the optimal social cost of all agents.
    pub optimum: Option<(&'a [f64], f64)>,
    /// Who participates (`None`: everyone); absent agents are left out of every metric.
    pub active: Option<&'a [bool]>,
    /// Combines the partials with the other shards' (`None`: not sharded).
    pub group: Option<&'a dyn Combine>,
}

fn non_finite(quantity: &'static str, value: f64, step: u64, agent: usize, resource: usize) -> AimdError {
    AimdError::NonFinite {
        quantity,
        value,
        step,
        agent,
        resource,
    }
}

fn masked_sum(v: &[f64], on: impl Fn(usize) -> bool) -> f64 {
    v.iter().enumerate().filter(|&(i, _)| on(i)).map(|(_, v)| v).sum()
}

fn block_metrics(inp: &RecordInput<'_>, b: usize) -> Result<BlockMetrics> {
    let (n, m) = (inp.n, inp.m);
    let lo = b * inp.block;
    let hi = (lo + inp.block).min(n);
    let rows = hi - lo;
    let global = inp.offset + lo..inp.offset + hi;
    let avg = Columns::new(inp.average, n).block(lo..hi);
    let dem = Columns::new(inp.demand, n).block(lo..hi);
    let mut g = vec![0.0; rows * m];
    inp.cost
        .gradient_block(global.clone(), avg, ColumnsMut::new(&mut g, rows))?;
    let active = inp.active.map(|a| &a[lo..hi]);
    let on = |i: usize| active.is_none_or(|a| a[i]);
    let mut c = vec![0.0; rows];
    inp.cost.cost_block(global.clone(), avg, &mut c)?;
    let cost_avg = masked_sum(&c, on);
    if !cost_avg.is_finite() {
        let i = c.iter().position(|v| !v.is_finite()).unwrap_or(0);
        return Err(non_finite("cost", c[i], inp.step, global.start + i, 0));
    }
    inp.cost.cost_block(global.clone(), dem, &mut c)?;
    let cost_dem = masked_sum(&c, on);
    let mut out = BlockMetrics {
        grad: Vec::with_capacity(m),
        grad_sum: Vec::with_capacity(m),
        sum_avg: Vec::with_capacity(m),
        cost_avg,
        cost_dem,
        abs_dist: vec![0.0; m],
        max_abs: vec![0.0; m],
        sum_opt: vec![0.0; m],
    };
    for j in 0..m {
        let gj = &g[j * rows..(j + 1) * rows];
        if let Some(i) = gj.iter().position(|v| !v.is_finite()) {
            return Err(non_finite("gradient", gj[i], inp.step, global.start + i, j));
        }
        out.grad.push(Moments::of_masked(gj, active));
        out.grad_sum.push(masked_sum(gj, on));
        out.sum_avg.push(masked_sum(avg.column(j), on));
        if let Some((xs, _)) = inp.optimum {
            let xs = Columns::new(xs, n).block(lo..hi).column(j);
            for (i, (a, s)) in avg.column(j).iter().zip(xs).enumerate() {
                if !on(i) {
                    continue;
                }
                let d = (a - s).abs();
                out.abs_dist[j] += d;
                out.max_abs[j] = out.max_abs[j].max(d);
                out.sum_opt[j] += s;
            }
        }
    }
    Ok(out)
}

/// The exactly combined sums of a record (stage 1): per resource the sums of averages,
/// derivatives, distances and optimum demands, then the two social costs.
struct RecordSums {
    m: usize,
    sums: Vec<ExactSum>,
    count: u64,
    /// Per resource: largest derivative, minus the smallest, largest distance.
    maxima: Vec<f64>,
}

impl RecordSums {
    const PER_RESOURCE: usize = 4;

    fn of(parts: &[BlockMetrics], m: usize) -> Self {
        let mut sums = vec![ExactSum::new(); Self::PER_RESOURCE * m + 2];
        let mut maxima = vec![f64::NEG_INFINITY; 3 * m];
        let mut count = 0;
        for p in parts {
            for j in 0..m {
                let s = &mut sums[Self::PER_RESOURCE * j..Self::PER_RESOURCE * (j + 1)];
                s[0].add(p.sum_avg[j]);
                s[1].add(p.grad_sum[j]);
                s[2].add(p.abs_dist[j]);
                s[3].add(p.sum_opt[j]);
                maxima[3 * j] = maxima[3 * j].max(p.grad[j].max);
                maxima[3 * j + 1] = maxima[3 * j + 1].max(-p.grad[j].min);
                maxima[3 * j + 2] = maxima[3 * j + 2].max(p.max_abs[j]);
            }
            sums[Self::PER_RESOURCE * m].add(p.cost_avg);
            sums[Self::PER_RESOURCE * m + 1].add(p.cost_dem);
            count += p.grad.first().map_or(0, |g| g.count as u64);
        }
        Self { m, sums, count, maxima }
    }

    fn get(&self, j: usize, what: usize) -> f64 {
        self.sums[Self::PER_RESOURCE * j + what].value()
    }

    fn costs(&self) -> (f64, f64) {
        let at = Self::PER_RESOURCE * self.m;
        (self.sums[at].value(), self.sums[at + 1].value())
    }

    /// Combines with the other shards (`failed`: this shard's pass failed). Returns whether
    /// any shard failed.
    fn combine(&mut self, group: &dyn Combine, failed: bool) -> bool {
        let mut buf = Vec::with_capacity(self.sums.len() * LIMBS + 2);
        for s in &mut self.sums {
            buf.extend_from_slice(s.limbs());
        }
        buf.push(self.count as i64);
        buf.push(i64::from(failed));
        group.sum_i64(&mut buf);
        for (k, s) in self.sums.iter_mut().enumerate() {
            *s = ExactSum::from_limbs(buf[k * LIMBS..(k + 1) * LIMBS].try_into().expect("LIMBS"));
        }
        self.count = buf[buf.len() - 2] as u64;
        group.max_f64(&mut self.maxima);
        buf[buf.len() - 1] > 0
    }
}

/// Sums `f` over the blocks exactly (and over the shards, when sharded).
fn exact_sum_over(parts: &[BlockMetrics], group: Option<&dyn Combine>, f: impl Fn(&BlockMetrics) -> f64) -> f64 {
    let mut s = ExactSum::new();
    for p in parts {
        s.add(f(p));
    }
    if let Some(g) = group {
        let mut buf = s.limbs().to_vec();
        g.sum_i64(&mut buf);
        s = ExactSum::from_limbs(buf[..].try_into().expect("LIMBS"));
    }
    s.value()
}

fn gradient_stats(parts: &[BlockMetrics], sums: &RecordSums, j: usize, group: Option<&dyn Combine>) -> GradientStats {
    let count = sums.count as f64;
    if sums.count == 0 {
        return Moments::EMPTY.stats();
    }
    let mean = sums.get(j, 1) / count;
    // Chan et al.'s combination, with the exact global mean: each block adds its own
    // squared deviations and its offset from the mean, summed exactly.
    let m2 = exact_sum_over(parts, group, |p| {
        let g = p.grad[j];
        if g.count == 0.0 {
            return 0.0;
        }
        let d = g.mean - mean;
        g.m2 + g.count * d * d
    });
    Moments {
        count,
        mean,
        m2,
        min: -sums.maxima[3 * j + 1],
        max: sums.maxima[3 * j],
    }
    .stats()
}

/// Runs the record pass (the caller provides the thread pool context).
///
/// Every metric is combined from the partials of fixed blocks of agents exactly (sums) or
/// by min/max, so it does not depend on threads or on how agents are split into shards.
pub(crate) fn record(
    inp: &RecordInput<'_>,
    total_demand: &[f64],
    events: &[u64],
    clamped: &[u64],
    threshold: &[f64],
) -> Result<Record> {
    let blocks = inp.n.div_ceil(inp.block);
    let parts: Result<Vec<BlockMetrics>> = if inp.cost.is_thread_safe() && blocks > 1 {
        (0..blocks).into_par_iter().map(|b| block_metrics(inp, b)).collect()
    } else {
        (0..blocks).map(|b| block_metrics(inp, b)).collect()
    };
    let m = inp.m;
    let (parts, local) = match parts {
        Ok(p) => (p, Ok(())),
        Err(e) => (Vec::new(), Err(e)),
    };
    let mut sums = RecordSums::of(&parts, m);
    if let Some(group) = inp.group
        && sums.combine(group, local.is_err())
    {
        local?;
        return Err(AimdError::input(
            "shard",
            format!("another shard failed recording step {}", inp.step),
        ));
    }
    local?;
    let gradient = (0..m).map(|j| gradient_stats(&parts, &sums, j, inp.group)).collect();
    let (cost_avg, cost_dem) = sums.costs();
    let distance = inp.optimum.map(|(_, opt_cost)| Distance {
        mean_rel: (0..m).map(|j| sums.get(j, 2) / sums.get(j, 3)).collect(),
        max_abs: (0..m).map(|j| sums.maxima[3 * j + 2].max(0.0)).collect(),
        cost_ratio: cost_avg / opt_cost,
    });
    Ok(Record {
        step: inp.step,
        total_demand: total_demand.to_vec(),
        events: events.to_vec(),
        sum_average: (0..m).map(|j| sums.get(j, 0)).collect(),
        gradient,
        lambda_clamped: clamped.to_vec(),
        threshold: threshold.to_vec(),
        cost_average: cost_avg,
        cost_demand: cost_dem,
        distance,
        capacity: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merged_moments_equal_direct() {
        let v: Vec<f64> = (0..1000).map(|i| ((i * 37) % 101) as f64 * 0.1).collect();
        let direct = Moments::of(&v).stats();
        let merged = v
            .chunks(64)
            .map(Moments::of)
            .fold(Moments::EMPTY, Moments::merge)
            .stats();
        let mean = v.iter().sum::<f64>() / 1000.0;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 1000.0;
        for s in [direct, merged] {
            assert!((s.mean - mean).abs() < 1e-12);
            assert!((s.std - var.sqrt()).abs() < 1e-12);
            assert_eq!((s.min, s.max), (0.0, 10.0));
            assert!((s.spread - 10.0 / mean).abs() < 1e-12);
        }
        assert_eq!(Moments::of(&[2.0, 2.0]).stats().spread, 0.0);
    }
}
