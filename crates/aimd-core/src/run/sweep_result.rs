//! What a sweep gives back: each run's records ([`SweepRun`]), the runs in sweep order
//! ([`SweepResult`]) and the long table both front ends write ([`SweepTable`]).

use crate::model::config::Algorithm;
use crate::model::sweep::SweepValue;
use crate::optimum::Optimum;
use crate::run::metrics::Record;
use crate::run::timeseries::{TIMESERIES_COLUMNS, Timeseries};
use serde::Serialize;
use std::sync::Arc;

/// The type of a sweep column's values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ColumnKind {
    /// Non-negative integers.
    Int,
    /// Numbers.
    Float,
    /// Names.
    Text,
}

/// What one run of a sweep keeps: its records (not its final state, which for large
/// populations would dwarf them).
#[derive(Debug, Clone, Serialize)]
pub struct SweepRun {
    /// The run's position in the sweep (row of the grid or list, then seed).
    pub index: usize,
    /// The run's algorithm.
    pub algorithm: Algorithm,
    /// Steps carried out.
    pub steps: u64,
    /// Steps requested.
    pub requested_steps: u64,
    /// Whether every requested step was carried out.
    pub complete: bool,
    /// `sum_i f_i(x*_i)`, when the run had an optimum.
    pub optimum_cost: Option<f64>,
    /// The recorded metrics.
    pub records: Vec<Record>,
    /// Wall time of the run.
    pub wall_seconds: f64,
}

/// The runs of a sweep, in sweep order.
#[derive(Debug, Clone)]
pub struct SweepResult {
    /// The swept settings and their types.
    pub columns: Vec<(String, ColumnKind)>,
    /// Every run's values of the swept settings (`values[run][column]`), for all runs,
    /// also those an interruption skipped.
    pub values: Vec<Vec<SweepValue>>,
    /// Resource names.
    pub resources: Vec<String>,
    /// The runs carried out, in sweep order (all of them unless interrupted).
    pub runs: Vec<SweepRun>,
    /// Number of runs the sweep has.
    pub total_runs: usize,
    /// Whether every run was carried out to its end.
    pub complete: bool,
    /// The shared optimum, when the runs asked for one.
    pub optimum: Option<Arc<Optimum>>,
    /// Wall time of the whole sweep, optimum included.
    pub wall_seconds: f64,
}

/// The values of one sweep column for every row of a [`SweepTable`].
#[derive(Debug, Clone, PartialEq)]
pub enum SweepColumn {
    /// Integer settings (seed, steps, delay, record_every).
    Int(Vec<u64>),
    /// Number settings (thresholds, `alpha`, `beta`, loss rates).
    Float(Vec<f64>),
    /// Name settings (the algorithm).
    Text(Vec<String>),
}

/// A sweep in long format: one row per run, recorded step and resource; `run` and the
/// swept settings beside the [`Timeseries`] columns. A setting named like a timeseries
/// column is suffixed `_set` (`threshold_set` beside the recorded `threshold`).
#[derive(Debug, Clone)]
pub struct SweepTable {
    /// The run's position in the sweep.
    pub run: Vec<u64>,
    /// The swept settings, one column each, in sweep order.
    pub columns: Vec<(String, SweepColumn)>,
    /// The metrics.
    pub series: Timeseries,
}

impl SweepResult {
    /// The long table: for every run (in sweep order), its timeseries rows with the run's
    /// index and swept values in front.
    pub fn table(&self) -> SweepTable {
        let mut series = Timeseries::default();
        let mut run = Vec::new();
        let mut columns: Vec<(String, SweepColumn)> = self
            .columns
            .iter()
            .map(|(n, k)| {
                // A setting named like a metric column gets a suffix: the table's
                // `threshold` is the control unit's gamma_j(k), `threshold_set` the swept one.
                let name = if TIMESERIES_COLUMNS.contains(&n.as_str()) {
                    format!("{n}_set")
                } else {
                    n.clone()
                };
                let c = match k {
                    ColumnKind::Int => SweepColumn::Int(Vec::new()),
                    ColumnKind::Float => SweepColumn::Float(Vec::new()),
                    ColumnKind::Text => SweepColumn::Text(Vec::new()),
                };
                (name, c)
            })
            .collect();
        let with_distance = self.optimum.is_some()
            && self
                .runs
                .iter()
                .all(|r| r.records.iter().all(|rec| rec.distance.is_some()));
        for r in &self.runs {
            let mut ts = Timeseries::from_records(&r.records);
            if !with_distance {
                ts.mean_rel_distance = None;
                ts.max_abs_distance = None;
                ts.cost_ratio = None;
            }
            let rows = ts.len();
            run.extend(std::iter::repeat_n(r.index as u64, rows));
            for ((_, col), v) in columns.iter_mut().zip(&self.values[r.index]) {
                match (col, v) {
                    (SweepColumn::Int(c), SweepValue::Int(x)) => c.extend(std::iter::repeat_n(*x as u64, rows)),
                    (SweepColumn::Float(c), SweepValue::Float(x)) => c.extend(std::iter::repeat_n(*x, rows)),
                    (SweepColumn::Text(c), SweepValue::Text(x)) => {
                        let name = Algorithm::parse(x).map_or(x.clone(), |a| a.name().to_string());
                        c.extend(std::iter::repeat_n(name, rows));
                    }
                    _ => unreachable!("values are coerced to their column's type"),
                }
            }
            series.append(ts);
        }
        SweepTable { run, columns, series }
    }
}
