//! The event-rate law (`docs/events.md`): the capacity events a run will send, predicted
//! from the reference prices.

use crate::arrays;
use crate::config::{ConfigArgs, find_run};
use crate::errors::{Failure, guard, scenario_err};
use crate::optimum::{OptimumArg, optimum_arg};
use crate::scenario::PyScenario;
use aimd_core::{Algorithm, EventPrediction, Optimum, OptimumMethod};
use pyo3::prelude::*;
use std::sync::Arc;

/// The predicted capacity events of one run, per resource (see ``aimd.predict_events``).
///
/// Example:
///     >>> p = aimd.predict_events(aimd.Scenario.paper(seed=1), "deterministic", steps=10_000)
///     >>> p.law, [round(float(r), 3) for r in p.rate]
///     ('balance', [0.563, 0.728, 0.622])
#[pyclass(name = "EventPrediction", module = "aimd", frozen)]
pub struct PyEventPrediction {
    inner: EventPrediction,
    resources: Vec<String>,
}

#[pymethods]
impl PyEventPrediction {
    /// ``"deterministic"``, ``"stochastic"`` or ``"classic"``.
    #[getter]
    fn algorithm(&self) -> &'static str {
        self.inner.algorithm.name()
    }
    /// ``"balance"`` (D-AIMD, S-AIMD: ``alpha / (alpha + (1 - beta) Gamma mu)``) or
    /// ``"sawtooth"`` (classic AIMD: the total demand's recursion, iterated).
    #[getter]
    fn law(&self) -> &'static str {
        self.inner.law.name()
    }
    /// The run's number of steps.
    #[getter]
    fn steps(&self) -> u64 {
        self.inner.steps
    }
    /// ``(m,)``: the predicted fraction of steps with an event after the start-up ramp, i.e.
    /// the one-bits per step sent for each resource.
    #[getter]
    fn rate(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        arrays::vector(py, self.inner.rate.clone())
    }
    /// ``(m,)``: the predicted events of the whole run, counted like ``SimulationResult.events``.
    #[getter]
    fn events(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        arrays::vector(py, self.inner.events.clone())
    }
    /// ``(m,)``: the first step whose ramping total demand exceeds the threshold.
    #[getter]
    fn first_event(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        arrays::counts(py, &self.inner.first_event)
    }
    /// ``sum(rate)``: the predicted one-bits per step over all resources.
    #[getter]
    fn bits_per_step(&self) -> f64 {
        self.inner.bits_per_step
    }
    /// Why the prediction may not hold for this scenario and run (empty when it does).
    #[getter]
    fn caveats(&self) -> Vec<String> {
        self.inner.caveats.clone()
    }
    /// The resource names.
    #[getter]
    fn resources(&self) -> Vec<String> {
        self.resources.clone()
    }
    fn __repr__(&self) -> String {
        format!(
            "EventPrediction(algorithm='{}', law='{}', steps={}, rate={:?}, caveats={})",
            self.inner.algorithm.name(),
            self.inner.law.name(),
            self.inner.steps,
            self.inner.rate,
            self.inner.caveats.len()
        )
    }
}

/// Predicts the capacity events of a run from the reference prices, without running it.
///
/// D-AIMD and S-AIMD (``law == "balance"``): over a long run each agent's increases balance
/// its decreases, and with averages near ``x*`` the expected decrease per event is
/// ``(1 - beta_j) Gamma_j mu_j`` for every agent, so the fraction of steps with an event is
/// ``r_j = alpha_j / (alpha_j + (1 - beta_j) Gamma_j mu_j)``. Classic AIMD (``"sawtooth"``):
/// the total demand follows ``X <- X + n alpha_j`` or ``beta_j X`` whatever the costs, and the
/// prediction iterates it with the run's control unit and delay. ``caveats`` lists what puts
/// a run outside these derivations (per-agent ``alpha``/``beta``, a lossy or late channel,
/// agents coming and going, ``x* = 0``, ``lambda`` clamped at ``x*``, thresholds below 1).
/// The derivation and its measured accuracy are in ``docs/events.md``.
///
/// Args:
///     scenario: the ``aimd.Scenario``.
///     algorithm: ``"deterministic"`` (default), ``"stochastic"`` or ``"classic"``.
///     steps: the run's number of steps (default 10000).
///     delay, population, control, channel, averaging, capacity: as for ``aimd.simulate``.
///     optimum: ``None`` or ``True`` (``"auto"``), ``"auto"``, ``"clarabel"``, ``"separable"``, ``"dual"``,
///         or an ``aimd.Optimum`` computed earlier for this scenario (its prices are used).
///     run: the name of one of ``scenario.runs`` (or an ``aimd.Run``) to start from.
///
/// Raises:
///     ScenarioError: a bad argument (the message names it).
///     SolverError: the reference optimum failed.
///
/// Example:
///     >>> s = aimd.Scenario.paper(seed=1)
///     >>> p = aimd.predict_events(s, "classic", steps=10_000)
///     >>> r = aimd.simulate(s, "classic", steps=10_000, optimum=False)
///     >>> bool(abs(p.events - r.events).max() <= 5)
///     True
#[pyfunction]
#[pyo3(signature = (scenario, algorithm = None, *, steps = None, delay = None, optimum = None, run = None,
    population = None, control = None, channel = None, averaging = None, capacity = None))]
#[allow(clippy::too_many_arguments)]
pub fn predict_events(
    py: Python<'_>,
    scenario: PyRef<'_, PyScenario>,
    algorithm: Option<Bound<'_, PyAny>>,
    steps: Option<Bound<'_, PyAny>>,
    delay: Option<Bound<'_, PyAny>>,
    optimum: Option<Bound<'_, PyAny>>,
    run: Option<Bound<'_, PyAny>>,
    population: Option<Bound<'_, PyAny>>,
    control: Option<Bound<'_, PyAny>>,
    channel: Option<Bound<'_, PyAny>>,
    averaging: Option<Bound<'_, PyAny>>,
    capacity: Option<Bound<'_, PyAny>>,
) -> PyResult<PyEventPrediction> {
    let n = scenario.inner.n_agents();
    let m = scenario.inner.n_resources();
    let base = match &run {
        Some(r) if !r.is_none() => Some(find_run(py, &scenario, r)?.config),
        _ => None,
    };
    let args = ConfigArgs {
        algorithm: algorithm.as_ref(),
        steps: steps.as_ref(),
        seed: None,
        delay: delay.as_ref(),
        record_every: None,
        trace: None,
        threads: None,
        population: population.as_ref(),
        control: control.as_ref(),
        channel: channel.as_ref(),
        averaging: averaging.as_ref(),
        capacity: capacity.as_ref(),
    };
    let config = args.build(py, base, &scenario.inner, false)?;
    // None or True: solve (classic AIMD only when asked for); False is refused, the law
    // needs the prices.
    let arg = optimum_arg(py, optimum.as_ref(), n, m)?;
    let asked = !matches!(arg, OptimumArg::Default);
    let (method, given): (OptimumMethod, Option<Arc<Optimum>>) = match arg {
        OptimumArg::Default => (OptimumMethod::Auto, None),
        OptimumArg::Solve(method) => (method, None),
        OptimumArg::Given(p) => (OptimumMethod::Auto, Some(p.get().inner.clone())),
        OptimumArg::Off => {
            return Err(scenario_err(
                py,
                "optimum = False cannot be used here: the event-rate law needs the prices of the optimum \
                 (expected None, True, \"auto\", \"clarabel\", \"separable\", \"dual\" or an aimd.Optimum)",
            ));
        }
    };
    let s = scenario.inner.clone();
    let result = py.detach(|| {
        guard(|| {
            let solved;
            let opt = match &given {
                Some(o) => Some(o.as_ref()),
                // Classic AIMD's sawtooth needs no prices: no solve unless asked for.
                None if config.algorithm == Algorithm::Classic && !asked => None,
                None => {
                    solved = aimd_core::optimum::solve(&s, method)?;
                    Some(&solved)
                }
            };
            aimd_core::predict_events(&s, &config, opt).map_err(Failure::from)
        })
    });
    match result {
        Ok(inner) => Ok(PyEventPrediction {
            inner,
            resources: scenario.inner.resources().iter().map(|r| r.name.clone()).collect(),
        }),
        Err(f) => Err(f.into_py(py, scenario.pending())),
    }
}
