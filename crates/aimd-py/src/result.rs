//! `aimd.SimulationResult` and `aimd.Trace`: what `simulate` returns, as read-only numpy
//! arrays.

use crate::args;
use crate::arrays;
use crate::errors::{PyRes, scenario_err};
use crate::optimum::PyOptimum;
use crate::pickle::{Pickled, frozen, frozen_opt, item};
use crate::scenario::PyScenario;
use crate::timeseries::{timeseries_columns, wide};
use aimd_core::{Algorithm, RunResult, Timeseries};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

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
        self.reduce(py)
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
pub struct PySimulationResult {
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
    /// How the averages followed moving capacities (``capacity=``), or ``None`` when the
    /// capacities were constant: ``band``, ``mean_distance`` (the mean over the records
    /// of the largest relative distance to ``x*(k)``) and, one entry per change,
    /// ``start`` and ``end`` (the steps the capacities moved over), ``settle_steps``
    /// (steps from ``end`` to the first record from which every resource stays within
    /// ``band`` until the next change; NaN if never), ``overshoot`` ``(changes, m)``: the
    /// largest ``sum_average / capacity - 1`` until the next change, and
    /// ``overshoot_steps`` ``(changes, m)``: steps from ``end`` until ``sum_average`` stays
    /// at most ``(1 + band) * capacity`` (NaN if it never does). The per-record
    /// ``capacity``, ``demand_ratio`` and ``average_ratio`` are in ``timeseries``.
    ///
    /// Example:
    ///     >>> r = aimd.simulate(aimd.Scenario.paper(1), steps=4000, record_every=10,
    ///     ...                   capacity={"change": [{"step": 2000, "scale": 0.7}]})
    ///     >>> r.tracking["end"].tolist(), r.series["capacity"][-1].tolist()
    ///     ([2000], [22.4, 14.0, 17.5])
    #[pyo3(get)]
    pub(crate) tracking: Option<Py<PyDict>>,
}

#[pymethods]
impl PySimulationResult {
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
        self.reduce(py)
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

impl Pickled for PyTrace {
    const KIND: &'static str = "Trace";

    /// `agent` and its three arrays.
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("agent", self.agent)?;
        d.set_item("demand", self.demand.bind(py))?;
        d.set_item("average", self.average.bind(py))?;
        d.set_item("gradient", self.gradient.bind(py))?;
        Ok(d)
    }

    fn from_state(_py: Python<'_>, d: &Bound<'_, PyDict>) -> PyRes<Self> {
        Ok(PyTrace {
            agent: item(d, "agent")?.extract()?,
            demand: frozen(d, "demand")?,
            average: frozen(d, "average")?,
            gradient: frozen(d, "gradient")?,
        })
    }
}

impl Pickled for PySimulationResult {
    const KIND: &'static str = "SimulationResult";

    /// Every field but `series`, the wide view of `timeseries`, which is made again.
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("algorithm", self.algorithm)?;
        d.set_item("steps", self.steps)?;
        d.set_item("requested_steps", self.requested_steps)?;
        d.set_item("complete", self.complete)?;
        d.set_item("n_agents", self.n_agents)?;
        d.set_item("resources", self.resources.clone())?;
        d.set_item("capacities", &self.capacities)?;
        d.set_item("thresholds", &self.thresholds)?;
        d.set_item("events", &self.events)?;
        d.set_item("lambda_clamped", &self.lambda_clamped)?;
        d.set_item("bits_lost", &self.bits_lost)?;
        d.set_item("demand", &self.demand)?;
        d.set_item("average", &self.average)?;
        d.set_item("gradient", &self.gradient)?;
        d.set_item("optimum", &self.optimum)?;
        d.set_item("prices", &self.prices)?;
        d.set_item("optimum_cost", self.optimum_cost)?;
        d.set_item("reference", &self.reference)?;
        d.set_item("timeseries", &self.timeseries)?;
        d.set_item("traces", &self.traces)?;
        d.set_item("wall_seconds", self.wall_seconds)?;
        d.set_item("tracking", &self.tracking)?;
        Ok(d)
    }

    fn from_state(py: Python<'_>, d: &Bound<'_, PyDict>) -> PyRes<Self> {
        let algorithm: String = item(d, "algorithm")?.extract()?;
        let algorithm = Algorithm::parse(&algorithm)?.name();
        let timeseries = PyDict::new(py);
        for (k, v) in item(d, "timeseries")?.cast::<PyDict>()?.iter() {
            timeseries.set_item(k, arrays::frozen_copy(&v)?)?;
        }
        let resources: Vec<String> = item(d, "resources")?.extract()?;
        let traces = PyDict::new(py);
        for (k, v) in item(d, "traces")?.cast::<PyDict>()?.iter() {
            v.cast::<PyTrace>()?;
            traces.set_item(k, v)?;
        }
        let reference = item(d, "reference")?;
        let reference = if reference.is_none() {
            None
        } else {
            Some(reference.cast::<PyOptimum>()?.clone().unbind())
        };
        Ok(PySimulationResult {
            algorithm,
            steps: item(d, "steps")?.extract()?,
            requested_steps: item(d, "requested_steps")?.extract()?,
            complete: item(d, "complete")?.extract()?,
            n_agents: item(d, "n_agents")?.extract()?,
            resources: resources.clone(),
            capacities: frozen(d, "capacities")?,
            thresholds: frozen(d, "thresholds")?,
            events: frozen(d, "events")?,
            lambda_clamped: frozen(d, "lambda_clamped")?,
            bits_lost: frozen(d, "bits_lost")?,
            demand: frozen(d, "demand")?,
            average: frozen(d, "average")?,
            gradient: frozen(d, "gradient")?,
            optimum: frozen_opt(d, "optimum")?,
            prices: frozen_opt(d, "prices")?,
            optimum_cost: item(d, "optimum_cost")?.extract()?,
            reference,
            series: wide(py, &timeseries, resources.len())?.unbind(),
            timeseries: timeseries.unbind(),
            traces: traces.unbind(),
            wall_seconds: item(d, "wall_seconds")?.extract()?,
            tracking: crate::tracking::restored(&item(d, "tracking")?)?,
        })
    }
}

fn timeseries<'py>(py: Python<'py>, r: &RunResult) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    timeseries_columns(&d, &Timeseries::from_records(&r.records), &r.resources)?;
    Ok(d)
}

/// Turns a core result into its Python object (arrays take over the vectors, no copies).
pub fn convert(
    py: Python<'_>,
    scenario: &PyScenario,
    r: RunResult,
    reference: Option<Py<PyOptimum>>,
) -> PyResult<PySimulationResult> {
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
    let tracking = r
        .tracking
        .as_ref()
        .map(|t| crate::tracking::tracking_dict(py, t, m).map(Bound::unbind))
        .transpose()?;
    Ok(PySimulationResult {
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
        tracking,
        resources: r.resources,
    })
}
