//! Sweeps: many runs of one scenario that differ in a few settings (S-AIMD seeds, thresholds
//! `gamma`, delays, loss rates, `alpha`/`beta`, steps, the algorithm), run in parallel as many
//! small single runs, and gathered into one long table.
//!
//! Runs are spread over rayon's pool, one run per task; each run is the same computation it
//! would be alone, so the numbers do not depend on the thread count or the order in which
//! runs finish. The reference optimum depends only on the costs and the capacities, which a
//! sweep does not change: it is solved once and shared by every run.
//!
//! ```
//! use aimd_core::{Algorithm, RunConfig, Scenario, Sweep, SweepValue};
//! use std::sync::Arc;
//!
//! let scenario = Arc::new(Scenario::paper(1)?);
//! let mut base = RunConfig::new(Algorithm::Stochastic, 200);
//! base.record_every = 200; // one record per run, at the last step
//! let grid = vec![("threshold".to_string(), vec![SweepValue::Float(1.0), SweepValue::Float(0.98)])];
//! let sweep = Sweep::grid(scenario, base, grid, Some((0..4).collect()))?;
//! assert_eq!(sweep.len(), 8); // 2 thresholds x 4 seeds
//! let result = sweep.run(&())?;
//! let table = result.table();
//! assert_eq!(table.series.len(), 8 * 3); // one row per run, recorded step and resource
//! assert_eq!(table.columns[0].0, "threshold_set"); // beside the recorded `threshold`
//! # Ok::<(), aimd_core::AimdError>(())
//! ```

use crate::error::{AimdError, Result};
use crate::model::channel::Loss;
use crate::model::config::{Algorithm, RunConfig};
use crate::model::scenario::Scenario;
use crate::model::sweep::{MAX_RUNS, SweepSpec, SweepValue};
use crate::optimum::{self, Optimum};
use crate::run::simulate::{Observer, Simulation};
use crate::run::sweep_result::{ColumnKind, SweepResult, SweepRun};
use rayon::prelude::*;
use std::ops::ControlFlow;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// What a sweep column sets in each run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Setting {
    Seed,
    Steps,
    Delay,
    RecordEvery,
    Algorithm,
    /// Independent bit loss with this probability (0: a perfect channel).
    LossRate,
    /// A resource parameter, on every resource (`None`) or one.
    Resource(ResourceField, Option<usize>),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ResourceField {
    Threshold,
    Alpha,
    Beta,
    GammaNorm,
}

/// The names a sweep column may have (a resource parameter may also name one resource:
/// `threshold.RAM`).
pub const SWEEP_SETTINGS: [&str; 10] = [
    "seed",
    "steps",
    "delay",
    "record_every",
    "algorithm",
    "loss_rate",
    "threshold",
    "alpha",
    "beta",
    "gamma_norm",
];

impl Setting {
    fn parse(name: &str, scenario: &Scenario) -> Result<Self> {
        let (head, resource) = match name.split_once('.') {
            Some((h, r)) => (h, Some(r)),
            None => (name, None),
        };
        let field = match head {
            "threshold" => Some(ResourceField::Threshold),
            "alpha" => Some(ResourceField::Alpha),
            "beta" => Some(ResourceField::Beta),
            "gamma_norm" => Some(ResourceField::GammaNorm),
            _ => None,
        };
        let expected = || {
            format!(
                "one of {} (a resource parameter may name one resource, e.g. threshold.{})",
                SWEEP_SETTINGS.join(", "),
                scenario.resources()[0].name
            )
        };
        match (field, resource) {
            (Some(f), None) => Ok(Self::Resource(f, None)),
            (Some(f), Some(r)) => match scenario.resources().iter().position(|x| x.name == r) {
                Some(j) => Ok(Self::Resource(f, Some(j))),
                None => Err(AimdError::parameter(
                    "sweep setting",
                    format!("{name:?}"),
                    format!(
                        "a resource of the scenario after the dot ({})",
                        scenario
                            .resources()
                            .iter()
                            .map(|x| x.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                )),
            },
            (None, Some(_)) => Err(AimdError::parameter("sweep setting", format!("{name:?}"), expected())),
            (None, None) => match head {
                "seed" => Ok(Self::Seed),
                "steps" => Ok(Self::Steps),
                "delay" => Ok(Self::Delay),
                "record_every" => Ok(Self::RecordEvery),
                "algorithm" => Ok(Self::Algorithm),
                "loss_rate" => Ok(Self::LossRate),
                _ => Err(AimdError::parameter("sweep setting", format!("{name:?}"), expected())),
            },
        }
    }

    fn kind(self) -> ColumnKind {
        match self {
            Self::Seed | Self::Steps | Self::Delay | Self::RecordEvery => ColumnKind::Int,
            Self::Algorithm => ColumnKind::Text,
            Self::LossRate | Self::Resource(..) => ColumnKind::Float,
        }
    }

    /// The value in the column's type; `at` names it in errors.
    fn coerce(self, v: &SweepValue, at: &str) -> Result<SweepValue> {
        let wrong = |expected: &str| AimdError::parameter(at, v, expected);
        match (self.kind(), v) {
            (ColumnKind::Int, SweepValue::Int(i)) if *i >= 0 => Ok(v.clone()),
            (ColumnKind::Int, _) => Err(wrong("a non-negative integer")),
            (ColumnKind::Float, SweepValue::Int(i)) => Ok(SweepValue::Float(*i as f64)),
            (ColumnKind::Float, SweepValue::Float(x)) if x.is_finite() => Ok(v.clone()),
            (ColumnKind::Float, _) => Err(wrong("a finite number")),
            (ColumnKind::Text, SweepValue::Text(s)) => {
                Algorithm::parse(s).map_err(|_| wrong("one of \"deterministic\", \"stochastic\", \"classic\""))?;
                Ok(v.clone())
            }
            (ColumnKind::Text, _) => Err(wrong("one of \"deterministic\", \"stochastic\", \"classic\"")),
        }
    }

    /// Applies a coerced value to a run's configuration or its resources.
    fn apply(self, v: &SweepValue, config: &mut RunConfig, resources: &mut [crate::Resource]) -> Result<()> {
        let int = || match v {
            SweepValue::Int(i) => *i as u64,
            _ => unreachable!("coerced to an integer"),
        };
        let float = || match v {
            SweepValue::Float(x) => *x,
            _ => unreachable!("coerced to a number"),
        };
        match self {
            Self::Seed => config.seed = int(),
            Self::Steps => config.steps = int(),
            Self::Delay => config.delay = usize::try_from(int()).unwrap_or(usize::MAX),
            Self::RecordEvery => config.record_every = int(),
            Self::Algorithm => {
                if let SweepValue::Text(s) = v {
                    config.algorithm = Algorithm::parse(s)?;
                }
            }
            Self::LossRate => {
                let p = float();
                config.channel.loss = if p == 0.0 { Loss::None } else { Loss::Independent { p } };
            }
            Self::Resource(field, which) => {
                let x = float();
                for (j, r) in resources.iter_mut().enumerate() {
                    if which.is_some_and(|w| w != j) {
                        continue;
                    }
                    match field {
                        ResourceField::Threshold => r.threshold = x,
                        ResourceField::Alpha => r.alpha = x,
                        ResourceField::Beta => r.beta = x,
                        ResourceField::GammaNorm => r.gamma_norm = x,
                    }
                }
            }
        }
        Ok(())
    }
}

/// One run of a sweep, ready to go.
#[derive(Debug)]
struct Point {
    scenario: Arc<Scenario>,
    config: RunConfig,
}

/// Many runs of one scenario: a grid (every combination) or a list of points, times a list
/// of seeds. Every run is built and validated when the sweep is made, so a bad value is
/// reported before anything runs.
#[derive(Debug)]
pub struct Sweep {
    scenario: Arc<Scenario>,
    columns: Vec<(String, ColumnKind)>,
    values: Vec<Vec<SweepValue>>,
    points: Vec<Point>,
    optimum: Option<Arc<Optimum>>,
}

impl Sweep {
    /// Every combination of the grid's values (the first setting varies slowest), each run
    /// once per seed of `seeds` (innermost; `None`: the base's seed only). Settings not in
    /// the grid come from `base`.
    pub fn grid(
        scenario: Arc<Scenario>,
        base: RunConfig,
        grid: Vec<(String, Vec<SweepValue>)>,
        seeds: Option<Vec<u64>>,
    ) -> Result<Self> {
        let mut names: Vec<String> = grid.iter().map(|(n, _)| n.clone()).collect();
        let mut axes: Vec<Vec<SweepValue>> = grid.into_iter().map(|(_, v)| v).collect();
        for (name, values) in names.iter().zip(&axes) {
            if values.is_empty() {
                return Err(AimdError::parameter(
                    format!("sweep.grid.{name}"),
                    "[]",
                    "a non-empty list of values",
                ));
            }
        }
        if let Some(seeds) = seeds {
            names.push("seed".into());
            axes.push(seeds.iter().map(|&s| SweepValue::Int(s as i64)).collect());
            if seeds.iter().any(|&s| s > i64::MAX as u64) {
                return Err(AimdError::parameter("sweep.seeds", "> 2^63", "seeds below 2^63"));
            }
        }
        let total = axes.iter().try_fold(1usize, |acc, a| acc.checked_mul(a.len()));
        let total = match total {
            Some(t) if t <= MAX_RUNS => t,
            _ => {
                // Named by what was written: each setting's number of values.
                let lengths: Vec<String> = names
                    .iter()
                    .zip(&axes)
                    .map(|(n, a)| format!("{} {n}", a.len()))
                    .collect();
                let runs = total.map_or("more than 2^64".to_string(), |t| t.to_string());
                return Err(AimdError::parameter(
                    "sweep",
                    format!("{runs} runs ({})", lengths.join(" x ")),
                    format!("at most {MAX_RUNS} runs (the product of the grid's lengths and the seeds)"),
                ));
            }
        };
        let mut rows = Vec::with_capacity(total);
        for r in 0..total {
            let mut row = Vec::with_capacity(axes.len());
            let mut rest = r;
            for a in axes.iter().rev() {
                row.push(a[rest % a.len()].clone());
                rest /= a.len();
            }
            row.reverse();
            rows.push(row);
        }
        Self::build(scenario, base, names, rows, "sweep.grid")
    }

    /// One run per row of `rows` (values in the order of `columns`), each once per seed of
    /// `seeds` when given.
    pub fn points(
        scenario: Arc<Scenario>,
        base: RunConfig,
        columns: Vec<String>,
        rows: Vec<Vec<SweepValue>>,
        seeds: Option<Vec<u64>>,
    ) -> Result<Self> {
        for (r, row) in rows.iter().enumerate() {
            if row.len() != columns.len() {
                return Err(AimdError::input(
                    format!("sweep.points[{r}]"),
                    format!(
                        "{} values for {} settings ({})",
                        row.len(),
                        columns.len(),
                        columns.join(", ")
                    ),
                ));
            }
        }
        if rows.is_empty() {
            return Err(AimdError::parameter("sweep.points", "[]", "at least one point"));
        }
        let (mut names, mut rows) = (columns, rows);
        if let Some(seeds) = seeds {
            names.push("seed".into());
            let n = rows.len().saturating_mul(seeds.len());
            if n > MAX_RUNS {
                return Err(AimdError::parameter(
                    "sweep",
                    format!("{n} runs ({} points x {} seeds)", rows.len(), seeds.len()),
                    format!("at most {MAX_RUNS} runs (points times seeds)"),
                ));
            }
            rows = rows
                .iter()
                .flat_map(|row| {
                    seeds.iter().map(move |&s| {
                        let mut r = row.clone();
                        r.push(SweepValue::Int(s.min(i64::MAX as u64) as i64));
                        r
                    })
                })
                .collect();
        }
        Self::build(scenario, base, names, rows, "sweep.points")
    }

    fn build(
        scenario: Arc<Scenario>,
        base: RunConfig,
        names: Vec<String>,
        rows: Vec<Vec<SweepValue>>,
        prefix: &str,
    ) -> Result<Self> {
        let settings: Vec<Setting> = names
            .iter()
            .map(|n| Setting::parse(n, &scenario))
            .collect::<Result<_>>()?;
        for (c, name) in names.iter().enumerate() {
            if let Some(first) = names[..c].iter().position(|o| o == name) {
                return Err(AimdError::parameter(
                    format!("{prefix}.{name}"),
                    "given twice",
                    format!(
                        "each setting once (column {first} already sets it{})",
                        if name == "seed" {
                            "; seeds come from `seeds` or the grid, not both"
                        } else {
                            ""
                        }
                    ),
                ));
            }
        }
        let changes_resources = settings.iter().any(|s| matches!(s, Setting::Resource(..)));
        let mut values = Vec::with_capacity(rows.len());
        let mut points = Vec::with_capacity(rows.len());
        for (r, row) in rows.into_iter().enumerate() {
            let mut config = base.clone();
            let mut resources = scenario.resources().to_vec();
            let mut coerced = Vec::with_capacity(row.len());
            for ((setting, name), v) in settings.iter().zip(&names).zip(&row) {
                let at = format!("{prefix}.{name}");
                let v = setting.coerce(v, &at)?;
                setting.apply(&v, &mut config, &mut resources)?;
                coerced.push(v);
            }
            let label = format!("sweep run {r} ({})", describe(&names, &coerced));
            let context = |e: AimdError| in_run(e, &label);
            // One run per task: its own chunks stay on the task's thread for small
            // populations, or join the same pool for large ones.
            config.threads = None;
            let run_scenario = if changes_resources {
                Arc::new(Scenario::new(resources, scenario.agents().clone()).map_err(context)?)
            } else {
                scenario.clone()
            };
            crate::engine::footprint::check_run(&run_scenario, &config).map_err(context)?;
            config.validate(&run_scenario).map_err(context)?;
            points.push(Point {
                scenario: run_scenario,
                config,
            });
            values.push(coerced);
        }
        Ok(Self {
            columns: names.into_iter().zip(settings.iter().map(|s| s.kind())).collect(),
            values,
            points,
            optimum: None,
            scenario,
        })
    }

    /// Uses an optimum computed earlier instead of solving when the runs ask for one.
    pub fn with_optimum(mut self, optimum: Arc<Optimum>) -> Self {
        self.optimum = Some(optimum);
        self
    }

    /// Number of runs.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the sweep has no runs (never, once built).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The swept settings, in column order, with their value types.
    pub fn columns(&self) -> &[(String, ColumnKind)] {
        &self.columns
    }

    /// The configuration of run `r` (after the sweep's settings were applied).
    pub fn config(&self, r: usize) -> &RunConfig {
        &self.points[r].config
    }

    /// Carries out every run, in parallel over rayon's pool, and gathers their records.
    /// The optimum (when the runs ask for one) is solved once before the first run.
    /// `monitor` hears of each finished run and may stop the sweep: runs not yet started
    /// are skipped, runs under way stop at their next step (marked incomplete).
    pub fn run(&self, monitor: &dyn SweepMonitor) -> Result<SweepResult> {
        let start = Instant::now();
        let method = self.points.iter().find_map(|p| p.config.optimum);
        let optimum = match (&self.optimum, method) {
            (Some(o), _) => Some(o.clone()),
            (None, Some(m)) => Some(Arc::new(optimum::solve(&self.scenario, m)?)),
            (None, None) => None,
        };
        let done = AtomicUsize::new(0);
        let total = self.points.len();
        // The caller's memory limit holds on the worker threads too.
        let limit = crate::MemoryLimit::current();
        let outcomes: Vec<Option<Result<SweepRun>>> = (0..total)
            .into_par_iter()
            .map(|r| {
                if monitor.stop() {
                    return None;
                }
                let p = &self.points[r];
                let out = limit.scope(|| run_one(p, r, optimum.as_ref(), monitor));
                let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                monitor.run_finished(d, total);
                Some(out)
            })
            .collect();
        let mut runs = Vec::with_capacity(total);
        for (r, o) in outcomes.into_iter().enumerate() {
            match o {
                Some(Ok(run)) => runs.push(run),
                Some(Err(e)) => {
                    return Err(in_run(
                        e,
                        &format!("sweep run {r} ({})", describe_columns(&self.columns, &self.values[r])),
                    ));
                }
                None => {}
            }
        }
        let complete = runs.len() == total && runs.iter().all(|r| r.complete);
        Ok(SweepResult {
            columns: self.columns.clone(),
            values: self.values.clone(),
            resources: self.scenario.resources().iter().map(|r| r.name.clone()).collect(),
            runs,
            total_runs: total,
            complete,
            optimum,
            wall_seconds: start.elapsed().as_secs_f64(),
        })
    }
}

impl SweepSpec {
    /// The sweep over `scenario` whose runs start from `base`.
    pub fn build(&self, scenario: Arc<Scenario>, base: RunConfig) -> Result<Sweep> {
        if self.is_points {
            Sweep::points(
                scenario,
                base,
                self.columns.clone(),
                self.values.clone(),
                self.seeds.clone(),
            )
        } else {
            let grid = self.columns.iter().cloned().zip(self.values.iter().cloned()).collect();
            Sweep::grid(scenario, base, grid, self.seeds.clone())
        }
    }
}

/// Names the run an error came from, keeping its kind (input or computation). A non-finite
/// value already names its step, agent and resource and passes through unchanged.
fn in_run(e: AimdError, label: &str) -> AimdError {
    match e {
        AimdError::InvalidParameter { name, value, expected } => AimdError::InvalidParameter {
            name: format!("{label}: {name}"),
            value,
            expected,
        },
        AimdError::InvalidInput { context, message } => AimdError::InvalidInput {
            context: format!("{label}: {context}"),
            message,
        },
        AimdError::Callback(m) => AimdError::Callback(format!("{label}: {m}")),
        other => other,
    }
}

fn describe(names: &[String], values: &[SweepValue]) -> String {
    names
        .iter()
        .zip(values)
        .map(|(n, v)| format!("{n} = {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn describe_columns(columns: &[(String, ColumnKind)], values: &[SweepValue]) -> String {
    let names: Vec<String> = columns.iter().map(|(n, _)| n.clone()).collect();
    describe(&names, values)
}

/// Watches a sweep: told of every finished run, asked whether to stop. Called from the
/// worker threads, hence `Sync`.
pub trait SweepMonitor: Sync {
    /// `done` runs of `total` have finished (in any order).
    fn run_finished(&self, done: usize, total: usize) {
        let _ = (done, total);
    }

    /// Whether to stop: checked before each run starts and at every step of a run.
    fn stop(&self) -> bool {
        false
    }
}

/// A monitor that never stops the sweep.
impl SweepMonitor for () {}

/// Stops one run when the sweep's monitor says so.
struct StopWatch<'a>(&'a dyn SweepMonitor);

impl Observer for StopWatch<'_> {
    /// The monitor's stop is an interruption (Ctrl-C, a deadline), polled.
    fn decides_every(&self) -> u64 {
        u64::MAX
    }
    fn on_step(&mut self, _step: u64, _steps: u64) -> ControlFlow<()> {
        if self.0.stop() {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }
}

fn run_one(p: &Point, index: usize, optimum: Option<&Arc<Optimum>>, monitor: &dyn SweepMonitor) -> Result<SweepRun> {
    let mut sim = Simulation::new(p.scenario.clone(), p.config.clone())?;
    if let (Some(o), Some(_)) = (optimum, p.config.optimum) {
        sim = sim.with_optimum(o.clone());
    }
    let r = sim.run(&mut StopWatch(monitor))?;
    Ok(SweepRun {
        index,
        algorithm: r.algorithm,
        steps: r.steps,
        requested_steps: r.requested_steps,
        complete: r.complete,
        optimum_cost: r.optimum_cost,
        records: r.records,
        wall_seconds: r.wall_seconds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::sweep_result::SweepColumn;

    fn paper() -> Arc<Scenario> {
        Arc::new(Scenario::paper(1).unwrap())
    }

    fn floats(v: &[f64]) -> Vec<SweepValue> {
        v.iter().map(|&x| SweepValue::Float(x)).collect()
    }

    #[test]
    fn grid_order_is_first_setting_slowest_then_seeds() {
        let base = RunConfig::new(Algorithm::Stochastic, 10);
        let grid = vec![
            ("threshold".to_string(), floats(&[1.0, 0.9])),
            ("delay".to_string(), vec![SweepValue::Int(1), SweepValue::Int(2)]),
        ];
        let s = Sweep::grid(paper(), base, grid, Some(vec![5, 6])).unwrap();
        assert_eq!(s.len(), 8);
        let cols: Vec<&str> = s.columns().iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(cols, ["threshold", "delay", "seed"]);
        let c = s.config(5); // threshold 0.9, delay 1, seed 6
        assert_eq!((c.delay, c.seed), (1, 6));
        assert_eq!(s.points[5].scenario.resources()[2].threshold, 0.9);
        assert_eq!(s.points[1].scenario.resources()[0].threshold, 1.0);
    }

    #[test]
    fn bad_settings_and_values_are_named() {
        let base = RunConfig::new(Algorithm::Stochastic, 10);
        let e = Sweep::grid(paper(), base.clone(), vec![("gamma".into(), floats(&[1.0]))], None).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("sweep setting = \"gamma\" is out of range: expected one of seed"),
            "{e}"
        );
        let e = Sweep::grid(paper(), base.clone(), vec![("alpha.GPU".into(), floats(&[1.0]))], None).unwrap_err();
        assert!(e.to_string().contains("RAM, CPU, disk"), "{e}");
        let e = Sweep::grid(paper(), base.clone(), vec![("delay".into(), floats(&[1.5]))], None).unwrap_err();
        assert_eq!(
            e.to_string(),
            "sweep.grid.delay = 1.5 is out of range: expected a non-negative integer"
        );
        let e = Sweep::grid(
            paper(),
            base.clone(),
            vec![("threshold".into(), floats(&[1.0, 1.5]))],
            None,
        )
        .unwrap_err();
        assert!(
            e.to_string()
                .starts_with("sweep run 1 (threshold = 1.5): resources[0].threshold = 1.5"),
            "{e}"
        );
        let e = Sweep::grid(
            paper(),
            base.clone(),
            vec![("seed".into(), vec![SweepValue::Int(1)])],
            Some(vec![1]),
        )
        .unwrap_err();
        assert!(e.to_string().contains("not both"), "{e}");
        let e = Sweep::points(paper(), base, vec!["delay".into()], vec![vec![]], None).unwrap_err();
        assert!(
            e.to_string().starts_with("sweep.points[0]: 0 values for 1 settings"),
            "{e}"
        );
    }

    #[test]
    fn a_sweep_run_equals_the_same_run_alone() {
        let mut base = RunConfig::new(Algorithm::Stochastic, 300);
        base.record_every = 100;
        let grid = vec![
            ("loss_rate".to_string(), floats(&[0.0, 0.2])),
            ("beta.CPU".to_string(), floats(&[0.8])),
        ];
        let s = Sweep::grid(paper(), base.clone(), grid, Some(vec![3, 4])).unwrap();
        let res = s.run(&()).unwrap();
        assert!(res.complete);
        assert_eq!(res.runs.len(), 4);
        // Run 3: loss 0.2, beta.CPU 0.8, seed 4.
        let mut alone = base;
        alone.seed = 4;
        alone.channel.loss = Loss::Independent { p: 0.2 };
        let mut resources = crate::Resource::paper();
        resources[1].beta = 0.8;
        let scenario = Arc::new(Scenario::new(resources, paper().agents().clone()).unwrap());
        let single = crate::simulate(&scenario, &alone).unwrap();
        assert_eq!(res.runs[3].records, single.records);
        assert_ne!(res.runs[2].records, single.records);
        let t = res.table();
        assert_eq!(t.series.len(), 4 * 3 * 3);
        assert_eq!(t.run[..9], [0; 9]);
        assert_eq!(
            t.columns[0].1,
            SweepColumn::Float([0.0; 18].into_iter().chain([0.2; 18]).collect())
        );
        assert!(t.series.mean_rel_distance.is_some());
    }

    #[test]
    fn the_same_numbers_on_one_thread_or_many() {
        let mut base = RunConfig::new(Algorithm::Stochastic, 500);
        base.record_every = 250;
        let grid = vec![("threshold".to_string(), floats(&[1.0, 0.98]))];
        let s = Sweep::grid(paper(), base, grid, Some((0..6).collect())).unwrap();
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let four = rayon::ThreadPoolBuilder::new().num_threads(4).build().unwrap();
        let a = one.install(|| s.run(&())).unwrap();
        let b = four.install(|| s.run(&())).unwrap();
        for (x, y) in a.runs.iter().zip(&b.runs) {
            assert_eq!(x.records, y.records);
        }
        // Seeds differ in S-AIMD's draws.
        assert_ne!(a.runs[0].records, a.runs[1].records);
    }

    struct StopAfter(AtomicUsize, usize);

    impl SweepMonitor for StopAfter {
        fn run_finished(&self, done: usize, _total: usize) {
            self.0.store(done, Ordering::SeqCst);
        }
        fn stop(&self) -> bool {
            self.0.load(Ordering::SeqCst) >= self.1
        }
    }

    #[test]
    fn a_monitor_hears_every_run_and_can_stop_the_sweep() {
        let mut base = RunConfig::new(Algorithm::Deterministic, 50);
        base.optimum = None;
        let s = Sweep::grid(paper(), base, vec![], Some((0..40).collect())).unwrap();
        let all = StopAfter(AtomicUsize::new(0), usize::MAX);
        let r = s.run(&all).unwrap();
        assert_eq!(all.0.load(Ordering::SeqCst), 40);
        assert!(r.complete && r.optimum.is_none() && r.table().series.mean_rel_distance.is_none());
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let stop = StopAfter(AtomicUsize::new(0), 3);
        let r = pool.install(|| s.run(&stop)).unwrap();
        assert!(!r.complete);
        assert!(r.runs.len() < 40 && r.runs.len() >= 3, "{}", r.runs.len());
    }
}
