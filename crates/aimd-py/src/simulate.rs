//! `aimd.simulate`: one whole run with the GIL released, interruptible by Ctrl-C, and its
//! result as numpy arrays.

use crate::args;
use crate::arrays;
use crate::errors::{Failure, PyRes, guard, scenario_err};
use crate::optimum::{PyOptimum, optimum_arg};
use crate::options;
use crate::progress::RunObserver;
use crate::scenario::{PyRun, PyScenario};
use aimd_core::{
    Algorithm, Observer, OptimumMethod, RunConfig, RunResult, SeriesValues, Simulation, Timeseries, Varies,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PySlice, PyTuple};
use std::ops::ControlFlow;
use std::time::{Duration, Instant};

/// How often a run looks for pending signals (Ctrl-C).
const SIGNAL_INTERVAL: Duration = Duration::from_millis(50);

/// Most steps between two readings of the clock (see [`SignalCheck::due`]).
const MAX_SKIP: u32 = 1024;

/// Checks Python's signal handlers between steps, at most every [`SIGNAL_INTERVAL`]; a
/// handler that raises (`KeyboardInterrupt`) stops the run at the step boundary.
pub struct SignalCheck {
    /// When the handlers last ran (or the check started).
    last: Instant,
    /// When the clock was last read, the steps asked about since, and how many more to
    /// let pass before reading it again.
    read: Instant,
    since: u32,
    skip: u32,
    /// The exception a signal handler raised.
    pub err: Option<PyErr>,
}

impl SignalCheck {
    /// Starts the clock.
    pub fn new() -> Self {
        let now = Instant::now();
        Self {
            last: now,
            read: now,
            since: 0,
            skip: 0,
            err: None,
        }
    }

    /// Checks now if the interval has passed; `Break` when a handler raised.
    pub fn poll(&mut self) -> ControlFlow<()> {
        if self.due() {
            self.check()
        } else {
            ControlFlow::Continue(())
        }
    }

    /// Whether the interval has passed since the last check (and starts the next one).
    ///
    /// Reading the clock costs tens of nanoseconds, a few percent of a step of the paper's
    /// 60 agents, so it is read only every few steps: as many as take about a tenth of the
    /// interval at the pace of the steps since the last reading (at most [`MAX_SKIP`]), so a
    /// check comes at most about 5 ms late, and after every step when steps are slow.
    pub fn due(&mut self) -> bool {
        self.since += 1;
        if self.skip > 0 {
            self.skip -= 1;
            return false;
        }
        let now = Instant::now();
        let per_step = now.duration_since(self.read) / self.since;
        self.read = now;
        self.since = 0;
        let budget = SIGNAL_INTERVAL / 10;
        self.skip = if per_step.is_zero() {
            MAX_SKIP
        } else {
            u32::try_from(budget.as_nanos() / per_step.as_nanos()).map_or(MAX_SKIP, |s| s.min(MAX_SKIP))
        };
        if now.duration_since(self.last) < SIGNAL_INTERVAL {
            return false;
        }
        self.last = now;
        true
    }

    /// Runs Python's signal handlers now; `Break` when one raised.
    pub fn check(&mut self) -> ControlFlow<()> {
        match Python::attach(|py| py.check_signals()) {
            Ok(()) => ControlFlow::Continue(()),
            Err(e) => {
                self.err = Some(e);
                ControlFlow::Break(())
            }
        }
    }
}

impl Observer for SignalCheck {
    fn on_step(&mut self, _step: u64, _steps: u64) -> ControlFlow<()> {
        self.poll()
    }
    /// It only polls for an interruption: blocks of steps may run through.
    fn decides_every(&self) -> u64 {
        u64::MAX
    }
}

/// The keyword arguments of `simulate` (and of `Engine`) that make a `RunConfig`.
pub struct ConfigArgs<'a, 'py> {
    pub algorithm: Option<&'a Bound<'py, PyAny>>,
    pub steps: Option<&'a Bound<'py, PyAny>>,
    pub seed: Option<&'a Bound<'py, PyAny>>,
    pub delay: Option<&'a Bound<'py, PyAny>>,
    pub record_every: Option<&'a Bound<'py, PyAny>>,
    pub trace: Option<&'a Bound<'py, PyAny>>,
    pub threads: Option<&'a Bound<'py, PyAny>>,
    pub population: Option<&'a Bound<'py, PyAny>>,
    pub control: Option<&'a Bound<'py, PyAny>>,
    pub channel: Option<&'a Bound<'py, PyAny>>,
    pub averaging: Option<&'a Bound<'py, PyAny>>,
}

impl ConfigArgs<'_, '_> {
    /// Starts from `base` (a scenario file's run) or the defaults and applies every argument
    /// given; `n` is the number of agents (for the population schedule).
    pub fn build(&self, py: Python<'_>, base: Option<RunConfig>, n: usize) -> PyRes<RunConfig> {
        let from_run = base.is_some();
        let mut c = base.unwrap_or_else(|| RunConfig::new(Algorithm::Deterministic, 10_000));
        if let Some(a) = self.algorithm {
            let s = args::string(
                py,
                a,
                "algorithm",
                "one of \"deterministic\", \"stochastic\", \"classic\"",
            )?;
            c.algorithm = Algorithm::parse(&s)?;
        }
        if let Some(s) = self.steps {
            c.steps = args::u64_arg(py, s, "steps", 1)?;
            if !from_run && self.record_every.is_none() {
                c.record_every = (c.steps / 1000).max(1);
            }
        }
        if let Some(s) = self.seed {
            c.seed = args::u64_arg(py, s, "seed", 0)?;
        }
        if let Some(d) = self.delay {
            c.delay = args::usize_arg(py, d, "delay", 0)?;
        }
        if let Some(r) = self.record_every {
            c.record_every = args::u64_arg(py, r, "record_every", 1)?;
        }
        if let Some(t) = self.trace {
            c.trace = arrays::index_array(py, t, "trace")?;
        }
        if let Some(t) = self.threads {
            c.threads = args::opt_usize_arg(py, Some(t), "threads", 1)?;
        }
        if let Some(p) = self.population {
            c.population = options::population(py, p, n)?;
        }
        if let Some(v) = self.channel {
            c.channel = options::channel(py, v)?;
        }
        if let Some(v) = self.averaging {
            c.averaging = options::averaging(py, v)?;
        }
        if let Some(p) = self.control {
            c.control = options::control(py, p)?;
        }
        // Checked as a whole by `Simulation::new` / `Engine::new` (the core's one validation),
        // once the caller has settled the optimum.
        Ok(c)
    }
}

/// The full trajectory of one traced agent: ``demand``, ``average`` and ``gradient`` as
/// ``(steps + 1, m)`` arrays, row ``k`` the values at step ``k``.
///
/// Example:
///     >>> r = aimd.simulate(aimd.Scenario.paper(1), steps=100, trace=[42], optimum=False)
///     >>> r.traces[42].average.shape
///     (101, 3)
#[pyclass(name = "Trace", module = "aimd", frozen)]
pub struct PyTrace {
    /// The agent.
    #[pyo3(get)]
    pub(crate) agent: usize,
    /// ``x_ij(k)``, shape ``(steps + 1, m)``.
    #[pyo3(get)]
    pub(crate) demand: Py<PyAny>,
    /// ``xbar_ij(k)``, shape ``(steps + 1, m)``.
    #[pyo3(get)]
    pub(crate) average: Py<PyAny>,
    /// ``grad_j f_i(xbar_i(k))``, shape ``(steps + 1, m)``.
    #[pyo3(get)]
    pub(crate) gradient: Py<PyAny>,
}

#[pymethods]
impl PyTrace {
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        crate::pickle::reduce_trace(self, py)
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let shape = self.demand.bind(py).getattr("shape")?.repr()?.to_string();
        Ok(format!("Trace(agent={}, shape={shape})", self.agent))
    }
}

/// What ``simulate`` returns. Every array is read-only float64 (counts are int64);
/// ``(n, m)`` arrays are indexed ``[agent, resource]``.
///
/// Example:
///     >>> r = aimd.simulate(aimd.Scenario.paper(1), steps=2000)
///     >>> r.average.shape, r.events.shape, r.complete
///     ((60, 3), (3,), True)
#[pyclass(name = "SimulationResult", module = "aimd", frozen)]
pub struct PyResult_ {
    /// ``"deterministic"``, ``"stochastic"`` or ``"classic"``.
    #[pyo3(get)]
    pub(crate) algorithm: &'static str,
    /// Steps carried out.
    #[pyo3(get)]
    pub(crate) steps: u64,
    /// Steps requested.
    #[pyo3(get)]
    pub(crate) requested_steps: u64,
    /// Whether every requested step was carried out.
    #[pyo3(get)]
    pub(crate) complete: bool,
    /// Number of agents ``n``.
    #[pyo3(get)]
    pub(crate) n_agents: usize,
    /// Resource names, in order.
    #[pyo3(get)]
    pub(crate) resources: Vec<String>,
    /// The capacities ``C_j``, ``(m,)``.
    #[pyo3(get)]
    pub(crate) capacities: Py<PyAny>,
    /// The threshold factors ``gamma_j``, ``(m,)``: events when demand exceeds ``gamma_j * C_j``.
    #[pyo3(get)]
    pub(crate) thresholds: Py<PyAny>,
    /// Capacity events sent per resource, ``(m,)`` int64: the communication cost.
    #[pyo3(get)]
    pub(crate) events: Py<PyAny>,
    /// Clamped ``lambda`` evaluations per resource, ``(m,)`` int64.
    #[pyo3(get)]
    pub(crate) lambda_clamped: Py<PyAny>,
    /// Event bits the agents missed per resource, ``(m,)`` int64 (agent-steps; 0 on a
    /// perfect channel).
    #[pyo3(get)]
    pub(crate) bits_lost: Py<PyAny>,
    /// Final demands ``x(K)``, ``(n, m)``.
    #[pyo3(get)]
    pub(crate) demand: Py<PyAny>,
    /// Final running averages ``xbar(K)``, ``(n, m)``.
    #[pyo3(get)]
    pub(crate) average: Py<PyAny>,
    /// Derivatives at the final averages, ``grad_j f_i(xbar_i(K))``, ``(n, m)``.
    #[pyo3(get)]
    pub(crate) gradient: Py<PyAny>,
    /// The reference optimum ``x*``, ``(n, m)``, or ``None`` when the run had none.
    #[pyo3(get)]
    pub(crate) optimum: Option<Py<PyAny>>,
    /// The optimum's resource prices ``mu_j``, ``(m,)``, or ``None``.
    #[pyo3(get)]
    pub(crate) prices: Option<Py<PyAny>>,
    /// ``sum_i f_i(x*_i)`` evaluated by the engine, or ``None``.
    #[pyo3(get)]
    pub(crate) optimum_cost: Option<f64>,
    /// The full ``aimd.Optimum`` (pass it to another run's ``optimum=``), or ``None``.
    #[pyo3(get)]
    pub(crate) reference: Option<Py<PyOptimum>>,
    /// The recorded metrics in long format, the CLI's ``timeseries.csv`` columns, as a dict
    /// of 1-d arrays (one row per recorded step and resource). ``resource`` holds the
    /// resource names (as in the CSV), ``resource_index`` their indices; the distance
    /// columns are NaN when the run had no optimum.
    #[pyo3(get)]
    pub(crate) timeseries: Py<PyDict>,
    /// The same metrics, wide: ``series["sum_average"]`` has shape ``(records, m)``, row
    /// ``r`` the ``r``-th recorded step, column ``j`` resource ``j``; the per-step columns
    /// (``step``, ``cost_ratio``, ``cost_average``, ``cost_demand``) have shape
    /// ``(records,)``. Read-only views of the ``timeseries`` arrays (no copies).
    ///
    /// Example:
    ///     >>> r = aimd.simulate(aimd.Scenario.paper(1), steps=100, record_every=10)
    ///     >>> r.series["sum_average"].shape, r.series["step"][:3].tolist()
    ///     ((10, 3), [10, 20, 30])
    #[pyo3(get)]
    pub(crate) series: Py<PyDict>,
    /// Traced agents' trajectories, ``{agent: Trace}``.
    #[pyo3(get)]
    pub(crate) traces: Py<PyDict>,
    /// Wall time of the steps and records in seconds (not of the optimum).
    #[pyo3(get)]
    pub(crate) wall_seconds: f64,
}

#[pymethods]
impl PyResult_ {
    /// The optimum's certificate status, ``"optimal"`` or ``"inaccurate"`` (distances and
    /// the cost ratio are then only as good as its residuals, ``reference.kkt``), or
    /// ``None`` when the run had no optimum.
    #[getter]
    fn optimum_status(&self) -> Option<&'static str> {
        self.reference.as_ref().map(|r| r.get().inner.status.name())
    }
    /// The timeseries as a ``pandas.DataFrame`` (needs pandas).
    ///
    /// Example:
    ///     >>> df = aimd.simulate(aimd.Scenario.paper(1), steps=1000).to_pandas()
    ///     >>> df.columns[:3].tolist()
    ///     ['step', 'resource', 'total_demand']
    fn to_pandas<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let pd = py.import("pandas").map_err(|e| {
            pyo3::exceptions::PyImportError::new_err(format!("to_pandas() needs pandas (pip install pandas): {e}"))
        })?;
        pd.call_method1("DataFrame", (self.timeseries.bind(py),))
    }

    /// Steps each change needed to come back within ``threshold`` of the optimum: for every
    /// step in ``changes``, the first recorded step at or after it at which every resource's
    /// mean relative distance is at most ``threshold``, minus the change step; ``None`` if
    /// it never did within the run (or the run had no optimum). The core's
    /// ``recovery_steps``; record often (``record_every``) for a fine answer.
    ///
    /// Example:
    ///     >>> s = aimd.Scenario.paper(1)
    ///     >>> r = aimd.simulate(s, steps=4000, record_every=10, population=[(2000, 3, "leave")])
    ///     >>> r.recovery_steps([2000], threshold=1.0)
    ///     [0]
    #[pyo3(signature = (changes, threshold = None), text_signature = "($self, changes, threshold=0.05)")]
    fn recovery_steps(
        &self,
        py: Python<'_>,
        changes: &Bound<'_, PyAny>,
        threshold: Option<&Bound<'_, PyAny>>,
    ) -> PyRes<Vec<Option<u64>>> {
        let changes: Vec<u64> = arrays::index_array(py, changes, "changes")?
            .into_iter()
            .map(|c| c as u64)
            .collect();
        let threshold = threshold.map_or(Ok(0.05), |t| args::real(py, t, "threshold"))?;
        if !(threshold.is_finite() && threshold >= 0.0) {
            return Err(crate::errors::param_err(py, "threshold", threshold, "a finite number >= 0").into());
        }
        let ts = self.timeseries.bind(py);
        let column = |name: &str| -> PyResult<Bound<'_, PyAny>> {
            ts.get_item(name)?
                .ok_or_else(|| scenario_err(py, format!("timeseries has no {name} column")))
        };
        let step = column("step")?.extract::<numpy::PyReadonlyArray1<i64>>()?;
        let step: Vec<u64> = step.as_array().iter().map(|&k| k as u64).collect();
        let rel = column("mean_rel_distance")?.extract::<numpy::PyReadonlyArray1<f64>>()?;
        let rel: Vec<f64> = rel.as_array().to_vec();
        Ok(aimd_core::recovery_steps_long(&step, &rel, &changes, threshold)?)
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        crate::pickle::reduce_result(self, py)
    }

    fn __repr__(&self) -> String {
        format!(
            "SimulationResult(algorithm='{}', steps={}, n_agents={}, resources={}, complete={})",
            self.algorithm,
            self.steps,
            self.n_agents,
            arrays::py_list(&self.resources),
            if self.complete { "True" } else { "False" }
        )
    }
}

fn timeseries<'py>(py: Python<'py>, r: &RunResult) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    timeseries_columns(&d, &Timeseries::from_records(&r.records), &r.resources)?;
    Ok(d)
}

/// Puts the long table `ts` into `d`: every column of [`Timeseries::columns`] as a
/// read-only numpy array (the resource column as the names in `resources`, NaN for the
/// distance columns of a run without an optimum), then `resource_index`. The one writer of
/// a timeseries for Python: [`SimulationResult`](PyResult_) and the sweep's table use it.
pub fn timeseries_columns(d: &Bound<'_, PyDict>, ts: &Timeseries, resources: &[String]) -> PyResult<()> {
    let py = d.py();
    let np = py.import("numpy")?;
    for col in ts.columns() {
        let v: Py<PyAny> = match col.values {
            SeriesValues::Count(v) => arrays::counts(py, v)?,
            SeriesValues::Resource(v) => {
                let names: Vec<&str> = v.iter().map(|&j| resources[j].as_str()).collect();
                arrays::sealed(&np.call_method1("array", (names,))?)?.unbind()
            }
            SeriesValues::Real(v) => arrays::vector(py, v.to_vec())?,
            SeriesValues::MaybeReal(v) => {
                arrays::vector(py, v.map_or_else(|| vec![f64::NAN; ts.len()], <[f64]>::to_vec))?
            }
        };
        d.set_item(col.name, v)?;
    }
    let idx: Vec<u64> = ts.resource.iter().map(|&j| j as u64).collect();
    d.set_item("resource_index", arrays::counts(py, &idx)?)?;
    Ok(())
}

/// The wide view of the long table `long` of a run with `m` resources: every column that
/// varies per resource as a `(records, m)` view, every per-step column as a `(records,)`
/// view (no copies; read-only like the long arrays).
pub fn wide<'py>(py: Python<'py>, long: &Bound<'py, PyDict>, m: usize) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    if m == 0 {
        return Ok(d);
    }
    for col in Timeseries::default().columns() {
        if matches!(col.values, SeriesValues::Resource(_)) {
            continue; // the resources are the wide view's second axis
        }
        let Some(arr) = long.get_item(col.name)? else { continue };
        let rows: usize = arr.len()?;
        let view = match col.varies {
            Varies::PerResource => arr.call_method1("reshape", ((rows / m, m),))?,
            Varies::PerStep => arr.get_item(PySlice::new(py, 0, isize::MAX, m as isize))?,
        };
        d.set_item(col.name, arrays::freeze(view)?)?;
    }
    Ok(d)
}

/// Turns a core result into its Python object (arrays take over the vectors, no copies).
pub fn convert(
    py: Python<'_>,
    scenario: &PyScenario,
    r: RunResult,
    reference: Option<Py<PyOptimum>>,
) -> PyResult<PyResult_> {
    let res = scenario.inner.resources();
    let capacities = arrays::vector(py, res.iter().map(|x| x.capacity).collect())?;
    let thresholds = arrays::vector(py, res.iter().map(|x| x.threshold).collect())?;
    let (n, m) = (r.n_agents, r.resources.len());
    let ts = timeseries(py, &r)?;
    let series = wide(py, &ts, m)?.unbind();
    let ts = ts.unbind();
    let traces = PyDict::new(py);
    for t in &r.traces {
        let k = t.len(m);
        let tr = PyTrace {
            agent: t.agent,
            demand: arrays::row_major(py, t.demand.clone(), k, m)?,
            average: arrays::row_major(py, t.average.clone(), k, m)?,
            gradient: arrays::row_major(py, t.gradient.clone(), k, m)?,
        };
        traces.set_item(t.agent, Py::new(py, tr)?)?;
    }
    let reference = match (reference, &r.optimum) {
        (Some(p), _) => Some(p),
        (None, Some(o)) => Some(Py::new(py, PyOptimum { inner: o.clone(), n })?),
        (None, None) => None,
    };
    let optimum = r
        .optimum
        .as_ref()
        .map(|o| arrays::column_major(py, o.x.clone(), n, m))
        .transpose()?;
    let prices = r
        .optimum
        .as_ref()
        .map(|o| arrays::vector(py, o.prices.clone()))
        .transpose()?;
    Ok(PyResult_ {
        algorithm: r.algorithm.name(),
        steps: r.steps,
        requested_steps: r.requested_steps,
        complete: r.complete,
        n_agents: n,
        capacities,
        thresholds,
        events: arrays::counts(py, &r.events)?,
        lambda_clamped: arrays::counts(py, &r.lambda_clamped)?,
        bits_lost: arrays::counts(py, &r.bits_lost)?,
        demand: arrays::column_major(py, r.demand, n, m)?,
        average: arrays::column_major(py, r.average, n, m)?,
        gradient: arrays::column_major(py, r.gradient, n, m)?,
        optimum,
        prices,
        optimum_cost: r.optimum_cost,
        reference,
        timeseries: ts,
        series,
        traces: traces.unbind(),
        wall_seconds: r.wall_seconds,
        resources: r.resources,
    })
}

/// Runs AIMD on ``scenario`` to the end and returns a ``SimulationResult``.
///
/// The GIL is released while the engine runs; Ctrl-C stops it between steps and raises
/// ``KeyboardInterrupt`` (also with ``progress=`` or ``callback=``). Arguments left out take the named ``run``'s value when ``run`` is
/// given, otherwise the defaults below.
///
/// Args:
///     scenario: the ``aimd.Scenario``.
///     algorithm: ``"deterministic"`` (D-AIMD, default), ``"stochastic"`` (S-AIMD) or ``"classic"``.
///     steps: number of steps ``K >= 1`` (default 10000).
///     seed: seed of S-AIMD's draws (default 0).
///     delay: feedback delay ``d >= 0`` (default 1, the paper's timing).
///     record_every: record the metrics every this many steps and at the last step
///         (default ``max(1, steps // 1000)``).
///     trace: agents whose every step is kept (default none).
///     threads: worker threads (default ``None``: all cores).
///     optimum: ``True`` (``"auto"``; the default, except for custom costs, whose optimum
///         (the dual method) calls the Python cost tens to hundreds of times, so they default to
///         ``False``), ``False``, ``"auto"``, ``"clarabel"``, ``"separable"``, ``"dual"``, or an
///         ``aimd.Optimum`` computed earlier for this scenario.
///     run: the name of one of ``scenario.runs`` (or an ``aimd.Run``) to start from.
///     population: agents that come and go, as ``(step, agent, "join" | "leave")`` tuples;
///         an agent whose first change is a join is absent from step 0 until it joins. A
///         leaving agent's demand is released at once and it drops out of every metric; a
///         joining agent starts from zero and averages over its own life; the distance
///         metrics use the optimum of the agents participating at each recorded step.
///         Example: ``population=[(15_000, i, "leave") for i in range(0, 60, 4)]``. Or
///         random churn drawn from its own seed: ``population={"random": {"initial": 40,
///         "arrival_rate": 0.05, "mean_lifetime": 2000.0, "cap": 60, "seed": 1}}`` (Poisson
///         arrivals, exponential lifetimes, at most ``cap`` present).
///     control: how the control unit sets its thresholds: ``None`` or ``"fixed"`` (the
///         resources' ``gamma_j``, the paper), or the integral controller that holds the
///         long-run average total demand at capacity, ``{"policy": "integral", "gain": 0.01,
///         "min_threshold": 0.5, "max_threshold": 2.0}`` (bounds optional, defaults shown):
///         each step ``gamma_j -= gain * (total_j - C_j) / C_j``, clamped into the bounds,
///         still one bit per resource per step. See ``docs/python.md``.
///     channel: a lossy, late channel, as a dict like the TOML key: ``{"loss": {"model":
///         "independent", "p": 0.1}}`` (each bit on its own), ``{"loss": {"model": "per_step",
///         "p": 0.1}}`` (all of an agent's bits of a step together), ``{"loss": {"model":
///         "gilbert_elliott", "good_to_bad": 0.05, "bad_to_good": 0.2, "loss_good": 0.01,
///         "loss_bad": 0.5}}``, ``{"extra_delay": {"model": "uniform", "max": 3}}`` or
///         ``{"extra_delay": {"model": "per_agent", "steps": [...]}}`` (both keys optional; default: a perfect channel). Only event bits
///         can be missed; ``result.bits_lost`` counts them.
///     averaging: the agents' running average: ``"full"`` (default, the paper's),
///         ``{"kind": "window", "steps": W}`` or ``{"kind": "exponential", "weight": w}``.
///     progress: ``True`` shows a progress bar (tqdm when it is installed, else a plain
///         ``aimd: step k/K (p%)`` line on stderr, at most once a second). Default off.
///     callback: ``f(step, steps)``, called every ``callback_every`` steps (default
///         ``max(1, steps // 100)``) with the step just reached. Returning ``False`` stops
///         the run there (the result has ``complete=False``); an exception it raises stops
///         the run and propagates.
///     callback_every: the callback's interval in steps, ``>= 1``.
///     max_memory: the memory the run may take, in bytes or as a size such as ``"512M"`` or
///         ``"8G"`` (K, M, G, T: powers of 1024); default ``None``: the memory available on
///         the machine. The run's state, traces and records are estimated before anything
///         is allocated; a run that would not fit raises ``ScenarioError`` naming the key
///         (``trace``, ``record_every``, ``agents``, ...), the bytes needed and the limit.
///
/// Raises:
///     ScenarioError: a bad argument (the message names it), or a run that would not fit
///         ``max_memory``.
///     NumericalError: a value became NaN or infinite.
///     SolverError: the reference optimum failed.
///     CustomCostError: a Python cost function failed.
///
/// Example:
///     >>> s = aimd.Scenario.paper(seed=1)
///     >>> d = aimd.simulate(s, "deterministic", steps=5000)
///     >>> st = aimd.simulate(s, "stochastic", steps=5000, optimum=d.reference)
///     >>> dist = lambda r: r.timeseries["mean_rel_distance"][-3:].sum()  # last step, 3 resources
///     >>> bool(dist(d) < dist(st))  # D-AIMD is closer to x* than S-AIMD
///     True
#[pyfunction]
#[pyo3(signature = (scenario, algorithm = None, *, steps = None, seed = None, delay = None,
    record_every = None, trace = None, threads = None, optimum = None, run = None, population = None, control = None, channel = None, averaging = None,
    progress = None, callback = None, callback_every = None, max_memory = None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    algorithm: Option<Bound<'_, PyAny>>,
    steps: Option<Bound<'_, PyAny>>,
    seed: Option<Bound<'_, PyAny>>,
    delay: Option<Bound<'_, PyAny>>,
    record_every: Option<Bound<'_, PyAny>>,
    trace: Option<Bound<'_, PyAny>>,
    threads: Option<Bound<'_, PyAny>>,
    optimum: Option<Bound<'_, PyAny>>,
    run: Option<Bound<'_, PyAny>>,
    population: Option<Bound<'_, PyAny>>,
    control: Option<Bound<'_, PyAny>>,
    channel: Option<Bound<'_, PyAny>>,
    averaging: Option<Bound<'_, PyAny>>,
    progress: Option<Bound<'_, PyAny>>,
    callback: Option<Bound<'_, PyAny>>,
    callback_every: Option<Bound<'_, PyAny>>,
    max_memory: Option<Bound<'_, PyAny>>,
) -> PyRes<PyResult_> {
    let scenario = args::instance::<PyScenario>(py, scenario, "scenario", "aimd.Scenario")?.get();
    let limit = args::max_memory(py, max_memory.as_ref())?;
    let n = scenario.inner.n_agents();
    let m = scenario.inner.n_resources();
    let base = match &run {
        None => None,
        Some(r) if r.is_none() => None,
        Some(r) => Some(find_run(py, scenario, r)?.config),
    };
    let from_run = base.is_some();
    let args = ConfigArgs {
        algorithm: algorithm.as_ref(),
        steps: steps.as_ref(),
        seed: seed.as_ref(),
        delay: delay.as_ref(),
        record_every: record_every.as_ref(),
        trace: trace.as_ref(),
        threads: threads.as_ref(),
        population: population.as_ref(),
        control: control.as_ref(),
        channel: channel.as_ref(),
        averaging: averaging.as_ref(),
    };
    let mut config = args.build(py, base, n)?;
    // A named run keeps its own optimum setting; for custom costs (whose optimum calls the
    // Python cost tens to hundreds of times) it is off unless asked for.
    let default = (!from_run).then(|| scenario.custom.is_none().then_some(OptimumMethod::Auto));
    let given = optimum_arg(py, optimum.as_ref(), n, m)?.apply(&mut config.optimum, default);
    let steps_to_run = config.steps;
    let mut sim = args::with_limit(limit, || Simulation::new(scenario.inner.clone(), config))?;
    if let Some(p) = &given {
        sim = sim.with_optimum(p.get().inner.clone());
    }
    let mut observer = RunObserver::new(
        py,
        progress.as_ref(),
        callback.as_ref(),
        callback_every.as_ref(),
        steps_to_run,
    )?;
    let result = py.detach(|| {
        guard(|| {
            let r = args::with_limit(limit, || sim.run(&mut observer));
            if let Some(e) = observer.take_err() {
                return Err(Failure::Python(e));
            }
            r.map_err(Failure::from)
        })
    });
    let reached = result.as_ref().map_or(0, |r| r.steps);
    observer.finish(py, reached, steps_to_run);
    match result {
        Ok(r) => Ok(convert(py, scenario, r, given)?),
        Err(f) => Err(f.into_py(py, scenario.pending()).into()),
    }
}

/// The run named `r` (a string) of the scenario, or `r` itself (an `aimd.Run`).
pub fn find_run(py: Python<'_>, scenario: &PyScenario, r: &Bound<'_, PyAny>) -> PyResult<PyRun> {
    if let Ok(run) = r.cast::<PyRun>() {
        return Ok(run.get().clone());
    }
    let name = args::string(py, r, "run", "the name of one of scenario.runs or an aimd.Run")?;
    scenario.runs.iter().find(|x| x.name == name).cloned().ok_or_else(|| {
        let names: Vec<&str> = scenario.runs.iter().map(|x| x.name.as_str()).collect();
        scenario_err(
            py,
            format!(
                "run = {} is not a run of this scenario: expected one of {}",
                args::cut(&format!("{name:?}")),
                args::cut(&format!("{names:?}"))
            ),
        )
    })
}
