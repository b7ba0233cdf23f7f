//! The recorded metrics in long format (one row per recorded step and resource): the
//! layout of the CLI's `timeseries.csv` and of the Python `timeseries` dict.
//!
//! Front ends do not match column names: they iterate [`Timeseries::columns`], whose
//! [`SeriesValues`] says how to write each column and whose [`Varies`] says whether it has
//! one value per resource or one per step (repeated on each resource's row), which is what
//! a wide `(records, m)` view needs.

use crate::run::metrics::Record;

/// Column names, in file order.
pub const TIMESERIES_COLUMNS: [&str; 17] = [
    "step",
    "resource",
    "total_demand",
    "events",
    "sum_average",
    "grad_min",
    "grad_max",
    "grad_mean",
    "grad_std",
    "grad_spread",
    "mean_rel_distance",
    "max_abs_distance",
    "cost_ratio",
    "lambda_clamped",
    "cost_average",
    "cost_demand",
    "threshold",
];

/// The columns a run with moving capacities adds after [`TIMESERIES_COLUMNS`] (a run whose
/// capacities are constant has none of them, so its files are as they always were).
pub const CAPACITY_COLUMNS: [&str; 3] = ["capacity", "demand_ratio", "average_ratio"];

/// Whether a column's value differs between the resources of one recorded step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Varies {
    /// One value per resource: a wide view has shape `(records, m)`.
    PerResource,
    /// One value per recorded step, repeated on each resource's row: a wide view has
    /// shape `(records,)`.
    PerStep,
}

/// The values of one column, typed so that a writer needs no column names.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SeriesValues<'a> {
    /// Steps and counts.
    Count(&'a [u64]),
    /// Resource indices (the CSV writes the resource's name).
    Resource(&'a [usize]),
    /// Real numbers; NaN only where the column's documentation says so.
    Real(&'a [f64]),
    /// Real numbers that exist only when the run had an optimum (the distance columns):
    /// `None` for a run without one (written as empty cells / NaN / nulls).
    MaybeReal(Option<&'a [f64]>),
}

/// One column of a [`Timeseries`]: its name (as in [`TIMESERIES_COLUMNS`]), how it varies
/// and its values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeseriesColumn<'a> {
    /// The column's name in files and in Python.
    pub name: &'static str,
    /// Per resource or per step.
    pub varies: Varies,
    /// The values, one per row.
    pub values: SeriesValues<'a>,
}

/// Long-format columns built from a run's records. `resource` is the resource index;
/// the distance columns are `None` when the run had no optimum, and NaN on the rows of
/// steps at which nobody participated (there is no optimum for an empty population; the
/// CLI writes an empty cell). `cost_ratio`,
/// `cost_average` and `cost_demand` are per step and repeat on each resource's row.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Timeseries {
    /// Step `k`.
    pub step: Vec<u64>,
    /// Resource index `j`.
    pub resource: Vec<usize>,
    /// `sum_i x_ij(k)`.
    pub total_demand: Vec<f64>,
    /// Capacity events sent so far.
    pub events: Vec<u64>,
    /// `sum_i xbar_ij(k)`.
    pub sum_average: Vec<f64>,
    /// Smallest derivative at the averages.
    pub grad_min: Vec<f64>,
    /// Largest derivative.
    pub grad_max: Vec<f64>,
    /// Mean derivative.
    pub grad_mean: Vec<f64>,
    /// Standard deviation of the derivatives.
    pub grad_std: Vec<f64>,
    /// `(max - min) / |mean|`.
    pub grad_spread: Vec<f64>,
    /// `sum_i |xbar_ij - x*_ij| / sum_i x*_ij`.
    pub mean_rel_distance: Option<Vec<f64>>,
    /// `max_i |xbar_ij - x*_ij|`.
    pub max_abs_distance: Option<Vec<f64>>,
    /// `sum_i f_i(xbar_i) / sum_i f_i(x*_i)`.
    pub cost_ratio: Option<Vec<f64>>,
    /// Clamped `lambda` evaluations so far.
    pub lambda_clamped: Vec<u64>,
    /// `sum_i f_i(xbar_i(k))`.
    pub cost_average: Vec<f64>,
    /// `sum_i f_i(x_i(k))`.
    pub cost_demand: Vec<f64>,
    /// The control unit's threshold factor `gamma_j(k)`.
    pub threshold: Vec<f64>,
    /// `C_j(k)`, the capacity in force (moving capacities only).
    pub capacity: Option<Vec<f64>>,
    /// `sum_i x_ij(k) / C_j(k)` (moving capacities only).
    pub demand_ratio: Option<Vec<f64>>,
    /// `sum_i xbar_ij(k) / C_j(k)` (moving capacities only).
    pub average_ratio: Option<Vec<f64>>,
}

impl Timeseries {
    /// Flattens records (all with the same number of resources) into columns.
    ///
    /// ```
    /// # use aimd_core::{simulate, Algorithm, RunConfig, Scenario, Timeseries};
    /// # use std::sync::Arc;
    /// let s = Arc::new(Scenario::paper(1)?);
    /// let mut c = RunConfig::new(Algorithm::Deterministic, 100);
    /// c.record_every = 10;
    /// c.optimum = None;
    /// let ts = Timeseries::from_records(&simulate(&s, &c)?.records);
    /// assert_eq!(ts.step.len(), 10 * 3);
    /// assert_eq!(&ts.step[..4], &[10, 10, 10, 20]);
    /// assert!(ts.cost_ratio.is_none());
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn from_records(records: &[Record]) -> Self {
        let mut t = Timeseries::default();
        let with_distance = records.iter().any(|r| r.distance.is_some());
        let with_capacity = records.first().is_some_and(|r| !r.capacity.is_empty());
        let (mut rel, mut max_abs, mut ratio) = (Vec::new(), Vec::new(), Vec::new());
        let (mut cap, mut dem, mut avg) = (Vec::new(), Vec::new(), Vec::new());
        for r in records {
            for j in 0..r.total_demand.len() {
                t.step.push(r.step);
                t.resource.push(j);
                t.total_demand.push(r.total_demand[j]);
                t.events.push(r.events[j]);
                t.sum_average.push(r.sum_average[j]);
                let g = &r.gradient[j];
                t.grad_min.push(g.min);
                t.grad_max.push(g.max);
                t.grad_mean.push(g.mean);
                t.grad_std.push(g.std);
                t.grad_spread.push(g.spread);
                if with_distance {
                    let d = r.distance.as_ref();
                    rel.push(d.map_or(f64::NAN, |d| d.mean_rel[j]));
                    max_abs.push(d.map_or(f64::NAN, |d| d.max_abs[j]));
                    ratio.push(d.map_or(f64::NAN, |d| d.cost_ratio));
                }
                t.lambda_clamped.push(r.lambda_clamped[j]);
                t.cost_average.push(r.cost_average);
                t.cost_demand.push(r.cost_demand);
                t.threshold.push(r.threshold[j]);
                if with_capacity {
                    let c = r.capacity[j];
                    cap.push(c);
                    dem.push(r.total_demand[j] / c);
                    avg.push(r.sum_average[j] / c);
                }
            }
        }
        if with_capacity {
            t.capacity = Some(cap);
            t.demand_ratio = Some(dem);
            t.average_ratio = Some(avg);
        }
        if with_distance {
            t.mean_rel_distance = Some(rel);
            t.max_abs_distance = Some(max_abs);
            t.cost_ratio = Some(ratio);
        }
        t
    }

    /// Appends `other`'s rows. The distance columns stay only when both have them (a
    /// table without an optimum has none; appending to an empty table takes `other`'s).
    pub fn append(&mut self, other: Timeseries) {
        let was_empty = self.is_empty();
        let keep = |mine: &mut Option<Vec<f64>>, theirs: Option<Vec<f64>>| match (was_empty, mine.as_mut(), theirs) {
            (true, _, t) => *mine = t,
            (false, Some(a), Some(b)) => a.extend(b),
            (false, _, _) => *mine = None,
        };
        keep(&mut self.mean_rel_distance, other.mean_rel_distance);
        keep(&mut self.max_abs_distance, other.max_abs_distance);
        keep(&mut self.cost_ratio, other.cost_ratio);
        keep(&mut self.capacity, other.capacity);
        keep(&mut self.demand_ratio, other.demand_ratio);
        keep(&mut self.average_ratio, other.average_ratio);
        self.step.extend(other.step);
        self.resource.extend(other.resource);
        self.total_demand.extend(other.total_demand);
        self.events.extend(other.events);
        self.sum_average.extend(other.sum_average);
        self.grad_min.extend(other.grad_min);
        self.grad_max.extend(other.grad_max);
        self.grad_mean.extend(other.grad_mean);
        self.grad_std.extend(other.grad_std);
        self.grad_spread.extend(other.grad_spread);
        self.lambda_clamped.extend(other.lambda_clamped);
        self.cost_average.extend(other.cost_average);
        self.cost_demand.extend(other.cost_demand);
        self.threshold.extend(other.threshold);
    }

    /// Every column in [`TIMESERIES_COLUMNS`] order, then the [`CAPACITY_COLUMNS`] when the
    /// table has them, typed: what the CLI's CSV and Parquet writers and the Python result
    /// iterate.
    ///
    /// ```
    /// # use aimd_core::{SeriesValues, Timeseries, Varies, TIMESERIES_COLUMNS};
    /// let ts = Timeseries::default();
    /// let cols = ts.columns();
    /// assert_eq!(cols.iter().map(|c| c.name).collect::<Vec<_>>(), TIMESERIES_COLUMNS);
    /// assert_eq!(cols[0].varies, Varies::PerStep); // step
    /// assert!(matches!(cols[1].values, SeriesValues::Resource(_)));
    /// ```
    pub fn columns(&self) -> Vec<TimeseriesColumn<'_>> {
        use SeriesValues::{Count, MaybeReal, Real, Resource};
        use Varies::{PerResource as R, PerStep as S};
        let col = |name, varies, values| TimeseriesColumn { name, varies, values };
        let mut cols = vec![
            col("step", S, Count(&self.step)),
            col("resource", R, Resource(&self.resource)),
            col("total_demand", R, Real(&self.total_demand)),
            col("events", R, Count(&self.events)),
            col("sum_average", R, Real(&self.sum_average)),
            col("grad_min", R, Real(&self.grad_min)),
            col("grad_max", R, Real(&self.grad_max)),
            col("grad_mean", R, Real(&self.grad_mean)),
            col("grad_std", R, Real(&self.grad_std)),
            col("grad_spread", R, Real(&self.grad_spread)),
            col("mean_rel_distance", R, MaybeReal(self.mean_rel_distance.as_deref())),
            col("max_abs_distance", R, MaybeReal(self.max_abs_distance.as_deref())),
            col("cost_ratio", S, MaybeReal(self.cost_ratio.as_deref())),
            col("lambda_clamped", R, Count(&self.lambda_clamped)),
            col("cost_average", S, Real(&self.cost_average)),
            col("cost_demand", S, Real(&self.cost_demand)),
            col("threshold", R, Real(&self.threshold)),
        ];
        for (name, v) in CAPACITY_COLUMNS
            .into_iter()
            .zip([&self.capacity, &self.demand_ratio, &self.average_ratio])
        {
            if let Some(v) = v {
                cols.push(col(name, R, Real(v)));
            }
        }
        cols
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.step.len()
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.step.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Algorithm, RunConfig, Scenario, simulate};
    use std::sync::Arc;

    #[test]
    fn columns_follow_the_file_order_and_the_records() {
        let s = Arc::new(Scenario::paper(1).unwrap());
        let mut c = RunConfig::new(Algorithm::Deterministic, 40);
        c.record_every = 10;
        let r = simulate(&s, &c).unwrap();
        let ts = Timeseries::from_records(&r.records);
        let cols = ts.columns();
        assert_eq!(cols.iter().map(|c| c.name).collect::<Vec<_>>(), TIMESERIES_COLUMNS);
        let m = r.resources.len();
        for &col in &cols {
            let len = match col.values {
                SeriesValues::Count(v) => v.len(),
                SeriesValues::Resource(v) => v.len(),
                SeriesValues::Real(v) => v.len(),
                SeriesValues::MaybeReal(v) => v.expect("the run had an optimum").len(),
            };
            assert_eq!(len, ts.len(), "{}", col.name);
            if col.varies == Varies::PerStep {
                // Per-step columns repeat on every resource's row of a step.
                let same = |a: usize, b: usize| match col.values {
                    SeriesValues::Count(v) => v[a] == v[b],
                    SeriesValues::Real(v) | SeriesValues::MaybeReal(Some(v)) => v[a].to_bits() == v[b].to_bits(),
                    _ => false,
                };
                assert!(
                    (0..ts.len()).all(|i| same(i, i - i % m)),
                    "{} varies within a step",
                    col.name
                );
            }
        }
        // Row 2 m + 1 is resource 1 of the third record.
        let rec = &r.records[2];
        assert_eq!(cols[4].values, SeriesValues::Real(&ts.sum_average));
        assert_eq!(ts.sum_average[2 * m + 1].to_bits(), rec.sum_average[1].to_bits());
        assert_eq!(ts.threshold[2 * m + 1], rec.threshold[1]);
        assert_eq!(ts.step[2 * m + 1], rec.step);
    }
}
