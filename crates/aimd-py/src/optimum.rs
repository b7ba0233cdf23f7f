//! The reference optimum `x*` (docs/model.md section 6).

use crate::args;
use crate::arrays;
use crate::errors::{Failure, PyRes, guard};
use crate::pickle::{Pickled, item};
use crate::scenario::PyScenario;
use aimd_core::{Optimum, OptimumMethod, SolveOptions};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyString, PyTuple};
use std::sync::Arc;

/// The centralized social optimum: ``x`` ``(n, m)``, the resource ``prices`` ``(m,)``, the
/// ``objective`` ``sum_i f_i(x*_i)``, the ``method`` that ran, and its KKT certificate:
/// ``status`` (``"optimal"`` or ``"inaccurate"``), ``success`` and the residuals ``kkt``.
/// Pass it to ``simulate(..., optimum=opt)`` to share one solve between runs of the same
/// scenario (another scenario's optimum is refused with ``ScenarioError``).
///
/// Example:
///     >>> opt = aimd.optimum(aimd.Scenario.paper(seed=1))
///     >>> opt.x.shape, opt.method, opt.status, opt.success
///     ((60, 3), 'separable', 'optimal', True)
#[pyclass(name = "Optimum", module = "aimd", frozen)]
pub struct PyOptimum {
    pub inner: Arc<Optimum>,
    /// Number of agents (rows of `x`).
    pub n: usize,
}

#[pymethods]
impl PyOptimum {
    /// ``x*`` as a read-only ``(n, m)`` array.
    #[getter]
    fn x(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let m = self.inner.prices.len();
        arrays::column_major(py, self.inner.x.clone(), self.n, m)
    }
    /// The price ``mu_j`` of each resource, ``(m,)``.
    #[getter]
    fn prices(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        arrays::vector(py, self.inner.prices.clone())
    }
    /// ``sum_i f_i(x*_i)``.
    #[getter]
    fn objective(&self) -> f64 {
        self.inner.objective
    }
    /// ``"clarabel"``, ``"separable"`` or ``"dual"``: the method that ran.
    #[getter]
    fn method(&self) -> &'static str {
        self.inner.method.name()
    }
    /// Solver iterations.
    #[getter]
    fn iterations(&self) -> u64 {
        self.inner.iterations
    }
    /// Wall time of the solve in seconds.
    #[getter]
    fn seconds(&self) -> f64 {
        self.inner.seconds
    }
    /// ``"optimal"`` (every KKT residual within ``kkt_tolerance``) or ``"inaccurate"``
    /// (within ``inaccurate_tolerance`` only: distances to ``x*`` below about the residuals
    /// are not meaningful). A worse answer is never returned: ``optimum`` raises instead.
    #[getter]
    fn status(&self) -> &'static str {
        self.inner.status.name()
    }
    /// ``status == "optimal"``.
    #[getter]
    fn success(&self) -> bool {
        self.inner.success()
    }
    /// The KKT certificate, a dict of relative residuals: ``capacity`` (``max_j |sum_i x_ij
    /// - C_j| / C_j``), ``negativity``, ``stationarity`` (``|grad_j f_i - mu_j| / |mu_j|``
    /// where ``x*_ij > 0``), ``dual_feasibility`` (``mu_j - grad_j f_i`` where ``x*_ij =
    /// 0``), ``complementarity``, ``objective_gap`` (a bound on the objective's excess over
    /// the optimum) and ``max_violation``, the largest of them.
    #[getter]
    fn kkt<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let k = &self.inner.kkt;
        let d = pyo3::types::PyDict::new(py);
        for (key, v) in [
            ("capacity", k.capacity),
            ("negativity", k.negativity),
            ("stationarity", k.stationarity),
            ("dual_feasibility", k.dual_feasibility),
            ("complementarity", k.complementarity),
            ("objective_gap", k.objective_gap),
            ("max_violation", k.max_violation()),
        ] {
            d.set_item(key, v)?;
        }
        Ok(d)
    }
    /// A fingerprint of the costs and capacities this optimum was solved for.
    #[getter]
    fn fingerprint(&self) -> u64 {
        self.inner.fingerprint
    }
    /// A note worth showing (clarabel's statuses when it stopped short or was retried, or
    /// why the answer is ``"inaccurate"``), or ``None``.
    #[getter]
    fn warning(&self) -> Option<String> {
        self.inner.warning.clone()
    }
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        self.reduce(py)
    }

    fn __repr__(&self) -> String {
        format!(
            "Optimum(method='{}', status='{}', objective={:?}, prices={:?})",
            self.inner.method.name(),
            self.inner.status.name(),
            self.inner.objective,
            self.inner.prices
        )
    }
}

impl Pickled for PyOptimum {
    const KIND: &'static str = "Optimum";

    /// `n` and `optimum` (the core's `Optimum` through serde).
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("n", self.n)?;
        d.set_item("optimum", pythonize::pythonize(py, &*self.inner)?)?;
        Ok(d)
    }

    fn from_state(_py: Python<'_>, d: &Bound<'_, PyDict>) -> PyRes<Self> {
        let inner: Optimum = pythonize::depythonize(&item(d, "optimum")?).map_err(PyErr::from)?;
        Ok(PyOptimum {
            inner: Arc::new(inner),
            n: item(d, "n")?.extract()?,
        })
    }
}

/// Parses `"auto" | "clarabel" | "separable" | "dual"`, the value of the argument `name`.
pub fn parse_method(py: Python<'_>, method: &str, name: &str) -> PyResult<OptimumMethod> {
    OptimumMethod::parse(method).map_err(|_| {
        crate::errors::param_err(
            py,
            name,
            format!("{:?}", args::cut(method)),
            "\"auto\", \"clarabel\", \"separable\" or \"dual\"",
        )
    })
}

/// What an `optimum=` argument of `simulate`, `sweep` and `predict_events` asks for.
pub enum OptimumArg {
    /// Left out or `None`: the function's default.
    Default,
    /// `False`: no optimum.
    Off,
    /// `True` (`auto`) or a method name: solve with that method.
    Solve(OptimumMethod),
    /// An `aimd.Optimum` of the scenario's shape, used as it is.
    Given(Py<PyOptimum>),
}

impl OptimumArg {
    /// Sets a run's `optimum` method from the argument: `default` for [`OptimumArg::Default`]
    /// (`None`: leave it), none for `False`, the method asked for; an `aimd.Optimum` leaves
    /// it and is returned.
    pub fn apply(
        self,
        method: &mut Option<OptimumMethod>,
        default: Option<Option<OptimumMethod>>,
    ) -> Option<Py<PyOptimum>> {
        match self {
            Self::Default => {
                if let Some(d) = default {
                    *method = d;
                }
            }
            Self::Off => *method = None,
            Self::Solve(m) => *method = Some(m),
            Self::Given(p) => return Some(p),
        }
        None
    }
}

/// What `optimum=` accepts, in messages.
pub const OPTIMUM_EXPECTED: &str = "True, False, \"auto\", \"clarabel\", \"separable\", \"dual\" or an aimd.Optimum";

/// Reads an `optimum=` argument for a scenario of `n` agents and `m` resources: an
/// `aimd.Optimum` of another shape is refused with `ScenarioError`, any other type with
/// `ScenarioTypeError`.
pub fn optimum_arg(py: Python<'_>, v: Option<&Bound<'_, PyAny>>, n: usize, m: usize) -> PyResult<OptimumArg> {
    let Some(v) = v.filter(|v| !v.is_none()) else {
        return Ok(OptimumArg::Default);
    };
    if v.is_instance_of::<PyBool>() {
        return Ok(if v.extract::<bool>()? {
            OptimumArg::Solve(OptimumMethod::Auto)
        } else {
            OptimumArg::Off
        });
    }
    if v.is_instance_of::<PyString>() {
        return Ok(OptimumArg::Solve(parse_method(py, &v.extract::<String>()?, "optimum")?));
    }
    let p = v
        .cast::<PyOptimum>()
        .map_err(|_| args::wrong_type(py, "optimum", v, OPTIMUM_EXPECTED))?;
    let inner = &p.get().inner;
    if inner.x.len() != n * m || inner.prices.len() != m {
        return Err(crate::errors::scenario_err(
            py,
            format!(
                "optimum was computed for {} agents and {} resources, but the scenario has n = {n}, m = {m}",
                p.get().n,
                inner.prices.len()
            ),
        ));
    }
    Ok(OptimumArg::Given(p.clone().unbind()))
}

/// Computes the reference optimum of ``scenario`` centrally (the GIL is released meanwhile).
///
/// Args:
///     scenario: the scenario.
///     method: ``"auto"`` (the exact separable price search when every cost is separable,
///         the dual decomposition for coupled quadratics, clarabel where that does not
///         certify, and the dual decomposition for custom costs), ``"clarabel"`` (the conic
///         program; not for custom costs), ``"separable"`` or ``"dual"`` (the dual
///         decomposition over agents, for coupled quadratic and custom costs: a custom
///         cost's agents are solved by Newton steps on its ``cost`` and ``gradient``, the
///         Hessian by finite differences of the gradient, every call over the whole
///         population; it must be convex and finite at every ``x >= 0``).
///     tolerance: clarabel's gap and feasibility tolerance in ``[1e-14, 1e-3]`` (default 1e-12).
///     max_iter: clarabel's iteration limit ``>= 1`` (default 500).
///     verbose: print clarabel's iteration log.
///     kkt_tolerance: the answer is ``"optimal"`` when every KKT residual is at most this,
///         in ``[1e-15, 1e-2]`` (default 1e-6).
///     inaccurate_tolerance: above ``kkt_tolerance`` but at most this the answer is
///         ``"inaccurate"``; above it ``SolverError`` is raised. In ``[kkt_tolerance, 1]``
///         (default 1e-3).
///
/// Raises:
///     SolverError: the solver failed, or its answer fails the KKT certificate (the status
///         and the residuals are in the message), or a custom cost or gradient is not
///         finite at a point the solve tried (the message names the agent and the point).
///     CustomCostError: a Python cost function failed.
///
/// Example:
///     >>> opt = aimd.optimum(aimd.Scenario.paper(seed=1), method="clarabel")
///     >>> bool(abs(opt.x.sum(axis=0) - [32, 20, 25]).max() < 1e-6)
///     True
#[pyfunction]
#[pyo3(
    signature = (scenario, method = None, *, tolerance = None, max_iter = None, verbose = None, kkt_tolerance = None, inaccurate_tolerance = None),
    text_signature = "(scenario, method='auto', *, tolerance=1e-12, max_iter=500, verbose=False, kkt_tolerance=1e-6, inaccurate_tolerance=1e-3)"
)]
#[allow(clippy::too_many_arguments)]
pub fn optimum(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    method: Option<&Bound<'_, PyAny>>,
    tolerance: Option<&Bound<'_, PyAny>>,
    max_iter: Option<&Bound<'_, PyAny>>,
    verbose: Option<&Bound<'_, PyAny>>,
    kkt_tolerance: Option<&Bound<'_, PyAny>>,
    inaccurate_tolerance: Option<&Bound<'_, PyAny>>,
) -> PyResult<PyOptimum> {
    let scenario = args::instance::<PyScenario>(py, scenario, "scenario", "aimd.Scenario")?.get();
    let defaults = SolveOptions::default();
    let method = match method {
        Some(m) if !m.is_none() => {
            let text = args::string(py, m, "method", "\"auto\", \"clarabel\", \"separable\" or \"dual\"")?;
            parse_method(py, &text, "method")?
        }
        _ => OptimumMethod::Auto,
    };
    let tolerance = tolerance.map_or(Ok(defaults.tolerance), |t| args::real(py, t, "tolerance"))?;
    let max_iter = max_iter.map_or(Ok(defaults.max_iter), |v| {
        args::int_in(py, v, "max_iter", 1, i128::from(u32::MAX)).map(|x| u32::try_from(x).expect("checked"))
    })?;
    let verbose = verbose.map_or(Ok(false), |v| args::flag(py, v, "verbose"))?;
    let kkt_tolerance = kkt_tolerance.map_or(Ok(defaults.kkt_tolerance), |t| args::real(py, t, "kkt_tolerance"))?;
    let inaccurate_tolerance = inaccurate_tolerance.map_or(Ok(defaults.inaccurate_tolerance), |t| {
        args::real(py, t, "inaccurate_tolerance")
    })?;
    let options = SolveOptions {
        verbose,
        tolerance,
        max_iter,
        kkt_tolerance,
        inaccurate_tolerance,
        ..SolveOptions::default()
    };
    let s = scenario.inner.clone();
    let run = || guard(|| aimd_core::optimum::solve_with(&s, method, &options).map_err(Failure::from));
    let r = py.detach(run);
    match r {
        Ok(o) => Ok(PyOptimum {
            inner: Arc::new(o),
            n: scenario.inner.n_agents(),
        }),
        Err(f) => Err(f.into_py(py, scenario.pending())),
    }
}
