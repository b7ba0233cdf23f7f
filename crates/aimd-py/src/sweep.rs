//! `aimd.sweep`: many runs of one scenario in parallel (the core's `Sweep`), with the GIL
//! released, progress and Ctrl-C handled from the calling thread, and the long table as
//! numpy arrays.

use crate::arrays;
use crate::config::ConfigArgs;
use crate::errors::{Failure, PyRes, guard, param_err, scenario_err};
use crate::optimum::{PyOptimum, optimum_arg};
use crate::scenario::PyScenario;
use aimd_core::{OptimumMethod, RunConfig, Sweep, SweepColumn, SweepMonitor, SweepResult, SweepValue};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyString};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How often the calling thread looks at the sweep (signals, progress).
const POLL: Duration = Duration::from_millis(50);

/// The sweep's monitor, shared with the calling thread: counts finished runs, which that
/// thread reports, and stops the sweep when it asks.
#[derive(Default)]
struct Monitor {
    done: AtomicUsize,
    stop: AtomicBool,
}

impl SweepMonitor for Monitor {
    fn run_finished(&self, done: usize, _total: usize) {
        self.done.fetch_max(done, Ordering::Relaxed);
    }

    fn stop(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// One grid or point value: an int, a float or a string (the algorithm).
fn value(py: Python<'_>, v: &Bound<'_, PyAny>, at: &str) -> PyResult<SweepValue> {
    if v.is_instance_of::<PyBool>() {
        return Err(param_err(py, at, v.repr()?, "a number or a string, not a bool"));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(SweepValue::Float(v.extract()?));
    }
    if let Ok(i) = v.extract::<i64>() {
        return Ok(SweepValue::Int(i));
    }
    if let Ok(x) = v.extract::<f64>() {
        return Ok(SweepValue::Float(x));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(SweepValue::Text(v.extract()?));
    }
    Err(param_err(
        py,
        at,
        v.repr()?,
        "a number (seed, steps, delay, threshold, ...) or a string (algorithm)",
    ))
}

fn values(py: Python<'_>, seq: &Bound<'_, PyAny>, at: &str) -> PyResult<Vec<SweepValue>> {
    if seq.is_instance_of::<PyString>() {
        return Err(scenario_err(
            py,
            format!("{at} must be a sequence of values, got a str"),
        ));
    }
    let mut out = Vec::new();
    for (k, v) in seq
        .try_iter()
        .map_err(|_| scenario_err(py, format!("{at} must be a sequence of values")))?
        .enumerate()
    {
        out.push(value(py, &v?, &format!("{at}[{k}]"))?);
    }
    Ok(out)
}

/// `seeds=N` (0..N) or an iterable of non-negative integers.
fn seeds(py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<Vec<u64>> {
    if v.is_instance_of::<PyBool>() {
        return Err(param_err(
            py,
            "seeds",
            v.repr()?,
            "an integer count or a sequence of seeds",
        ));
    }
    if let Ok(n) = v.extract::<i64>() {
        // Checked before its seeds are made: `seeds=10**12` is a message, not 8 TB.
        return match u64::try_from(n) {
            Ok(n) if n >= 1 && n <= aimd_core::MAX_RUNS as u64 => Ok((0..n).collect()),
            Ok(n) if n >= 1 => Err(param_err(
                py,
                "seeds",
                n,
                &format!(
                    "a count of at most {max} (a sweep has at most {max} runs)",
                    max = aimd_core::MAX_RUNS
                ),
            )),
            _ => Err(param_err(py, "seeds", n, "a count >= 1 or a sequence of seeds")),
        };
    }
    let mut out = Vec::new();
    for (k, s) in v
        .try_iter()
        .map_err(|_| scenario_err(py, "seeds must be an int or a sequence of ints"))?
        .enumerate()
    {
        let s = s?;
        match s.extract::<u64>() {
            Ok(x) if !s.is_instance_of::<PyBool>() && x <= i64::MAX as u64 => out.push(x),
            _ => {
                return Err(param_err(
                    py,
                    &format!("seeds[{k}]"),
                    s.repr()?,
                    "an integer in 0..2^63",
                ));
            }
        }
    }
    if out.is_empty() {
        return Err(param_err(py, "seeds", "[]", "at least one seed"));
    }
    Ok(out)
}

/// The result of [`sweep`]: one row per run, recorded step and resource.
///
/// ``table`` maps column names to numpy arrays: ``run`` (the run's position in the sweep),
/// the swept settings (a setting named like a metric column gets ``_set``:
/// ``threshold_set`` beside the recorded ``threshold``), then ``aimd.TIMESERIES_COLUMNS``
/// and ``resource_index``.
///
/// Example:
///     >>> r = aimd.sweep(aimd.Scenario.paper(1), {"delay": [1, 2]}, seeds=3,
///     ...                algorithm="stochastic", steps=500, record_every=500)
///     >>> r.settings, r.n_runs, r.complete
///     (['delay', 'seed'], 6, True)
///     >>> sorted(set(r.table["delay"].tolist()))
///     [1, 2]
#[pyclass(name = "SweepResult", module = "aimd", frozen)]
pub struct PySweepResult {
    /// The swept settings, in the order given (``seed`` last when ``seeds`` was given).
    #[pyo3(get)]
    settings: Vec<String>,
    /// The table's columns for the settings (``threshold_set`` for ``threshold``).
    #[pyo3(get)]
    setting_columns: Vec<String>,
    /// Number of runs in the sweep.
    #[pyo3(get)]
    n_runs: usize,
    /// Number of runs carried out (fewer only when interrupted).
    #[pyo3(get)]
    runs_done: usize,
    /// Whether every run was carried out to its end.
    #[pyo3(get)]
    complete: bool,
    /// Resource names.
    #[pyo3(get)]
    resources: Vec<String>,
    /// The columns, as numpy arrays.
    #[pyo3(get)]
    table: Py<PyDict>,
    /// The optimum every run was measured against (solved once), or ``None``.
    #[pyo3(get)]
    reference: Option<Py<PyOptimum>>,
    /// Wall time of the whole sweep in seconds, optimum included.
    #[pyo3(get)]
    wall_seconds: f64,
}

#[pymethods]
impl PySweepResult {
    /// The table as a ``pandas.DataFrame`` (needs pandas).
    ///
    /// Example:
    ///     >>> s = aimd.Scenario.paper(1)
    ///     >>> df = aimd.sweep(s, {"threshold": [1.0, 0.98]}, seeds=2, algorithm="stochastic",
    ///     ...                 steps=500, record_every=500).to_pandas()
    ///     >>> df.groupby("threshold_set")["run"].nunique().tolist()
    ///     [2, 2]
    fn to_pandas<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let pd = py.import("pandas").map_err(|e| {
            pyo3::exceptions::PyImportError::new_err(format!("to_pandas() needs pandas (pip install pandas): {e}"))
        })?;
        pd.call_method1("DataFrame", (self.table.bind(py),))
    }

    fn __len__(&self) -> usize {
        self.runs_done
    }

    fn __repr__(&self) -> String {
        format!(
            "SweepResult(settings={}, n_runs={}, runs_done={}, complete={})",
            arrays::py_list(&self.settings),
            self.n_runs,
            self.runs_done,
            if self.complete { "True" } else { "False" }
        )
    }
}

fn table<'py>(py: Python<'py>, r: &SweepResult) -> PyResult<(Bound<'py, PyDict>, Vec<String>)> {
    let t = r.table();
    let np = py.import("numpy")?;
    let d = PyDict::new(py);
    d.set_item("run", arrays::counts(py, &t.run)?)?;
    let mut names = Vec::new();
    for (name, col) in &t.columns {
        let v: Py<PyAny> = match col {
            SweepColumn::Int(v) => arrays::counts(py, v)?,
            SweepColumn::Float(v) => arrays::vector(py, v.clone())?,
            SweepColumn::Text(v) => arrays::frozen_copy(&np.call_method1("array", (v.clone(),))?)?.unbind(),
        };
        d.set_item(name, v)?;
        names.push(name.clone());
    }
    crate::timeseries::timeseries_columns(&d, &t.series, &r.resources)?;
    Ok((d, names))
}

/// Reports progress from the calling thread: a callable ``f(done, total)``, a tqdm bar
/// (``progress=True`` with tqdm installed) or a line on stderr every 5 seconds.
enum Report {
    Off,
    Call(Py<PyAny>),
    Bar(Py<PyAny>),
    Lines { last: Instant, start: Instant },
}

impl Report {
    fn new(py: Python<'_>, progress: Option<&Bound<'_, PyAny>>, total: usize) -> PyResult<Self> {
        let Some(p) = progress.filter(|p| !p.is_none()) else {
            return Ok(Report::Off);
        };
        if p.is_instance_of::<PyBool>() {
            if !p.extract::<bool>()? {
                return Ok(Report::Off);
            }
            if let Ok(tqdm) = py.import("tqdm") {
                let kw = PyDict::new(py);
                kw.set_item("total", total)?;
                kw.set_item("unit", "run")?;
                kw.set_item("desc", "sweep")?;
                return Ok(Report::Bar(tqdm.getattr("tqdm")?.call((), Some(&kw))?.unbind()));
            }
            return Ok(Report::Lines {
                last: Instant::now(),
                start: Instant::now(),
            });
        }
        if p.is_callable() {
            return Ok(Report::Call(p.clone().unbind()));
        }
        Err(scenario_err(
            py,
            format!(
                "progress must be None, a bool or a callable f(done, total), got {}",
                p.get_type().name()?
            ),
        ))
    }

    fn update(&mut self, py: Python<'_>, done: usize, total: usize, last_done: usize) -> PyResult<()> {
        match self {
            Report::Off => Ok(()),
            Report::Call(f) => f.call1(py, (done, total)).map(|_| ()),
            Report::Bar(bar) => bar.call_method1(py, "update", (done - last_done,)).map(|_| ()),
            Report::Lines { last, start } => {
                if last.elapsed() >= Duration::from_secs(5) || done == total {
                    *last = Instant::now();
                    let line = format!(
                        "sweep: {done}/{total} runs ({:.0}%), {:.1} s\n",
                        100.0 * done as f64 / total.max(1) as f64,
                        start.elapsed().as_secs_f64()
                    );
                    py.import("sys")?.getattr("stderr")?.call_method1("write", (line,))?;
                }
                Ok(())
            }
        }
    }

    fn close(&self, py: Python<'_>) {
        if let Report::Bar(bar) = self {
            let _ = bar.call_method0(py, "close");
        }
    }
}

/// Runs ``scenario`` many times in parallel: every combination of ``grid`` (or each of
/// ``points``), each once per seed of ``seeds``.
///
/// Args:
///     scenario: the ``aimd.Scenario`` every run shares.
///     grid: ``{setting: [values]}``; every combination is run, the first setting varying
///         slowest. Settings: ``seed``, ``steps``, ``delay``, ``record_every``,
///         ``algorithm``, ``loss_rate`` (independent bit loss), and ``threshold``,
///         ``alpha``, ``beta``, ``gamma_norm`` on every resource or one
///         (``"threshold.RAM"``).
///     points: instead of ``grid``, a list of dicts, one run per dict (all with the same
///         settings).
///     seeds: an int ``N`` (seeds ``0..N``) or a sequence of seeds, run for every grid
///         point (innermost).
///     algorithm, steps, delay, record_every, population, control, channel, averaging, capacity:
///         the base run, as in ``aimd.simulate`` (``record_every=steps`` keeps one record
///         per run, at its last step).
///     optimum: ``True`` (default; off for custom costs unless asked for), ``False``, a method name or an
///         ``aimd.Optimum``: solved once and shared by every run (a sweep changes neither
///         costs nor capacities).
///     threads: worker threads (default: all cores); each run is single-threaded, the
///         numbers are the same for any thread count.
///     progress: ``True`` (a tqdm bar when tqdm is installed, else a line on stderr every
///         5 s), or a callable ``f(done, total)`` called from this thread.
///
/// Returns:
///     ``aimd.SweepResult``. Ctrl-C stops the sweep and raises ``KeyboardInterrupt``.
///
/// Example:
///     >>> s = aimd.Scenario.paper(1)
///     >>> r = aimd.sweep(s, {"threshold": [1.0, 0.99, 0.98]}, seeds=4,
///     ...                algorithm="stochastic", steps=1000, record_every=1000)
///     >>> r.n_runs, len(r.table["run"])
///     (12, 36)
#[pyfunction]
#[pyo3(signature = (scenario, grid = None, *, points = None, seeds = None, algorithm = None,
    steps = None, delay = None, record_every = None, population = None, control = None, channel = None,
    averaging = None, capacity = None, optimum = None, threads = None, progress = None))]
#[allow(clippy::too_many_arguments)]
pub fn sweep(
    py: Python<'_>,
    scenario: PyRef<'_, PyScenario>,
    grid: Option<Bound<'_, PyAny>>,
    points: Option<Bound<'_, PyAny>>,
    seeds: Option<Bound<'_, PyAny>>,
    algorithm: Option<Bound<'_, PyAny>>,
    steps: Option<Bound<'_, PyAny>>,
    delay: Option<Bound<'_, PyAny>>,
    record_every: Option<Bound<'_, PyAny>>,
    population: Option<Bound<'_, PyAny>>,
    control: Option<Bound<'_, PyAny>>,
    channel: Option<Bound<'_, PyAny>>,
    averaging: Option<Bound<'_, PyAny>>,
    capacity: Option<Bound<'_, PyAny>>,
    optimum: Option<Bound<'_, PyAny>>,
    threads: Option<Bound<'_, PyAny>>,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<PySweepResult> {
    let n = scenario.inner.n_agents();
    let args = ConfigArgs {
        algorithm: algorithm.as_ref(),
        steps: steps.as_ref(),
        seed: None,
        delay: delay.as_ref(),
        record_every: record_every.as_ref(),
        trace: None,
        threads: None,
        population: population.as_ref(),
        control: control.as_ref(),
        channel: channel.as_ref(),
        averaging: averaging.as_ref(),
        capacity: capacity.as_ref(),
    };
    let mut base: RunConfig = args.build(py, None, &scenario.inner, false)?;
    let m = scenario.inner.n_resources();
    // Custom costs (whose optimum calls the Python cost tens to hundreds of times): off unless
    // asked for.
    let default = Some(scenario.custom.is_none().then_some(OptimumMethod::Auto));
    let given = optimum_arg(py, optimum.as_ref(), n, m)?.apply(&mut base.optimum, default);
    if given.is_some() {
        base.optimum = Some(OptimumMethod::Auto);
    }
    let sweep = build_sweep(py, &scenario.inner, base, grid, points, seeds)?;
    let sweep = match &given {
        Some(p) => sweep.with_optimum(p.get().inner.clone()),
        None => sweep,
    };
    let pool = thread_pool(py, threads.as_ref())?;
    let mut report = Report::new(py, progress.as_ref(), sweep.len())?;
    let outcome = run_polled(py, &sweep, pool.as_ref(), &mut report);
    report.close(py);
    let result = outcome?.map_err(|f| f.into_py(py, scenario.pending()))?;
    let (d, setting_columns) = table(py, &result)?;
    let reference = match (given, &result.optimum) {
        (Some(p), _) => Some(p),
        (None, Some(o)) => Some(Py::new(py, PyOptimum { inner: o.clone(), n })?),
        (None, None) => None,
    };
    Ok(PySweepResult {
        settings: result.columns.iter().map(|(n, _)| n.clone()).collect(),
        setting_columns,
        n_runs: result.total_runs,
        runs_done: result.runs.len(),
        complete: result.complete,
        resources: result.resources.clone(),
        table: d.unbind(),
        reference,
        wall_seconds: result.wall_seconds,
    })
}

/// The sweep of `grid` (axes of values) or `points` (one dict per run), each with `seeds`
/// innermost, over `scenario` with the base run `base`.
fn build_sweep(
    py: Python<'_>,
    scenario: &Arc<aimd_core::Scenario>,
    base: RunConfig,
    grid: Option<Bound<'_, PyAny>>,
    points: Option<Bound<'_, PyAny>>,
    seeds: Option<Bound<'_, PyAny>>,
) -> PyRes<Sweep> {
    let seeds = match seeds.as_ref().filter(|s| !s.is_none()) {
        Some(s) => Some(self::seeds(py, s)?),
        None => None,
    };
    let grid = grid.filter(|g| !g.is_none());
    let points = points.filter(|p| !p.is_none());
    let sweep = match (grid, points) {
        (Some(_), Some(_)) => return Err(scenario_err(py, "give either grid or points, not both").into()),
        (Some(g), None) => {
            let d = g
                .cast::<PyDict>()
                .map_err(|_| scenario_err(py, "grid must be a dict {setting: [values]}"))?;
            let mut axes = Vec::new();
            for (k, v) in d.iter() {
                let name: String = k
                    .extract()
                    .map_err(|_| scenario_err(py, "grid keys must be setting names (str)"))?;
                let vals = values(py, &v, &format!("grid[{}]", crate::args::cut(&format!("{name:?}"))))?;
                axes.push((name, vals));
            }
            Sweep::grid(scenario.clone(), base, axes, seeds)
        }
        (None, Some(p)) => {
            let mut columns: Vec<String> = Vec::new();
            let mut rows = Vec::new();
            for (k, point) in p
                .try_iter()
                .map_err(|_| scenario_err(py, "points must be a list of dicts"))?
                .enumerate()
            {
                let point = point?;
                let d = point
                    .cast::<PyDict>()
                    .map_err(|_| scenario_err(py, format!("points[{k}] must be a dict {{setting: value}}")))?;
                let keys: Vec<String> = d.keys().extract()?;
                if k == 0 {
                    columns = keys.clone();
                } else if keys.len() != columns.len() || keys.iter().any(|c| !columns.contains(c)) {
                    return Err(scenario_err(
                        py,
                        format!(
                            "points[{k}] sets {keys:?}: every point sets the same settings as the first ({columns:?})"
                        ),
                    )
                    .into());
                }
                let mut row = Vec::with_capacity(columns.len());
                for c in &columns {
                    let v = d
                        .get_item(c)?
                        .ok_or_else(|| scenario_err(py, format!("points[{k}] sets no {c}")))?;
                    row.push(value(py, &v, &format!("points[{k}][{c:?}]"))?);
                }
                rows.push(row);
            }
            Sweep::points(scenario.clone(), base, columns, rows, seeds)
        }
        (None, None) => match seeds {
            Some(s) => Sweep::grid(scenario.clone(), base, Vec::new(), Some(s)),
            None => return Err(scenario_err(py, "nothing to sweep: give grid, points or seeds").into()),
        },
    }?;
    Ok(sweep)
}

/// `threads=`: `None` (the global pool, all cores) or a pool of 1 to 4096 worker threads.
fn thread_pool(py: Python<'_>, threads: Option<&Bound<'_, PyAny>>) -> PyResult<Option<rayon::ThreadPool>> {
    Ok(match threads.filter(|t| !t.is_none()) {
        None => None,
        Some(t) => {
            let k = match t.extract::<u64>() {
                Ok(k) if (1..=4096).contains(&k) && !t.is_instance_of::<PyBool>() => k as usize,
                _ => return Err(param_err(py, "threads", t.repr()?, "an integer in 1..=4096")),
            };
            Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(k)
                    .build()
                    .map_err(|e| scenario_err(py, format!("cannot start {k} worker threads: {e}")))?,
            )
        }
    })
}

/// Runs `sweep` on a worker thread (in `pool` if given) with the GIL released, checking for
/// Ctrl-C and reporting progress from this thread every `POLL`; a signal or a failing
/// progress callback stops the sweep at the next run boundary.
fn run_polled(
    py: Python<'_>,
    sweep: &Sweep,
    pool: Option<&rayon::ThreadPool>,
    report: &mut Report,
) -> Result<Result<SweepResult, Failure>, PyErr> {
    let total = sweep.len();
    let monitor = Arc::new(Monitor::default());
    let outcome: Mutex<Option<Result<SweepResult, Failure>>> = Mutex::new(None);
    let mut raised: Option<PyErr> = None;
    py.detach(|| {
        std::thread::scope(|s| {
            let worker = s.spawn(|| {
                let r = guard(|| {
                    let run = || sweep.run(&*monitor).map_err(Failure::from);
                    match pool {
                        Some(p) => p.install(run),
                        None => run(),
                    }
                });
                if let Ok(mut o) = outcome.lock() {
                    *o = Some(r);
                }
            });
            let mut reported = 0;
            loop {
                let finished = worker.is_finished();
                let done = monitor.done.load(Ordering::Relaxed);
                Python::attach(|py| {
                    if raised.is_none() {
                        if let Err(e) = py.check_signals() {
                            monitor.stop.store(true, Ordering::Relaxed);
                            raised = Some(e);
                        } else if done > reported
                            && let Err(e) = report.update(py, done, total, reported)
                        {
                            monitor.stop.store(true, Ordering::Relaxed);
                            raised = Some(e);
                        }
                    }
                });
                reported = reported.max(done);
                if finished {
                    break;
                }
                std::thread::sleep(POLL);
            }
        });
    });
    if let Some(e) = raised {
        return Err(e);
    }
    Ok(outcome
        .into_inner()
        .ok()
        .flatten()
        .unwrap_or_else(|| Err(Failure::Panic("the sweep's thread ended without a result".into()))))
}
