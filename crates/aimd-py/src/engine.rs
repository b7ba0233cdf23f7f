//! `aimd.Engine`: stepping a run by hand.

use crate::args;
use crate::arrays;
use crate::config::ConfigArgs;
use crate::custom::PyCustomCost;
use crate::errors::{Failure, PendingError, guard, new_err, types};
use crate::scenario::PyScenario;
use crate::signals::SignalCheck;
use aimd_core::Engine;
use pyo3::prelude::*;
use std::sync::Arc;

/// The state of a run, advanced by hand with ``step``.
///
/// ``demand`` and ``average`` are read-only ``(n, m)`` float64 arrays of the current state.
/// Reading one again without stepping returns the same array object (no copy); after a
/// step the first read takes one snapshot of the new state. An array you hold keeps the
/// values of the step it was read at: stepping never changes it under you, and it stays
/// valid after the engine is gone. (The engine's own buffers are never handed out: the GIL
/// is released while it steps, so a live view could be read while being written.)
///
/// Args:
///     scenario: the ``aimd.Scenario``.
///     algorithm: ``"deterministic"`` (default), ``"stochastic"`` or ``"classic"``.
///     seed, delay, threads, control, population, channel, averaging, capacity, max_memory: as in
///         ``simulate`` (an engine whose state would not fit ``max_memory`` raises
///         ``ScenarioError`` naming the key, the bytes needed and the limit).
///
/// Example:
///     >>> e = aimd.Engine(aimd.Scenario.paper(seed=1), "deterministic")
///     >>> e.step(100)
///     100
///     >>> e.demand.shape, e.step_count
///     ((60, 3), 100)
#[pyclass(name = "Engine", module = "aimd")]
pub struct PyEngine {
    engine: Engine,
    scenario: Py<PyScenario>,
    custom: Option<Arc<PyCustomCost>>,
    /// Snapshots of `(demand, average)` taken at step `.0`.
    cache: Option<(u64, Py<PyAny>, Py<PyAny>)>,
    poisoned: bool,
}

impl PyEngine {
    fn pending(&self) -> Option<&dyn PendingError> {
        self.custom.as_deref().map(|c| c as &dyn PendingError)
    }

    fn snapshots(&mut self, py: Python<'_>) -> PyResult<(Py<PyAny>, Py<PyAny>)> {
        let k = self.engine.current_step();
        if let Some((step, d, a)) = &self.cache
            && *step == k
        {
            return Ok((d.clone_ref(py), a.clone_ref(py)));
        }
        let (n, m) = (self.engine.scenario().n_agents(), self.engine.scenario().n_resources());
        let d = arrays::column_major(py, self.engine.demand().to_vec(), n, m)?;
        let a = arrays::column_major(py, self.engine.average().to_vec(), n, m)?;
        self.cache = Some((k, d.clone_ref(py), a.clone_ref(py)));
        Ok((d, a))
    }
}

#[pymethods]
impl PyEngine {
    #[new]
    #[pyo3(signature = (scenario, algorithm = None, *, seed = None, delay = None, threads = None, control = None, population = None, channel = None, averaging = None, capacity = None, max_memory = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        scenario: &Bound<'_, PyAny>,
        algorithm: Option<Bound<'_, PyAny>>,
        seed: Option<Bound<'_, PyAny>>,
        delay: Option<Bound<'_, PyAny>>,
        threads: Option<Bound<'_, PyAny>>,
        control: Option<Bound<'_, PyAny>>,
        population: Option<Bound<'_, PyAny>>,
        channel: Option<Bound<'_, PyAny>>,
        averaging: Option<Bound<'_, PyAny>>,
        capacity: Option<Bound<'_, PyAny>>,
        max_memory: Option<Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let scenario = args::instance::<PyScenario>(py, scenario, "scenario", "aimd.Scenario")?;
        let limit = args::max_memory(py, max_memory.as_ref())?;
        let s = scenario.get();
        let args = ConfigArgs {
            algorithm: algorithm.as_ref(),
            steps: None,
            seed: seed.as_ref(),
            delay: delay.as_ref(),
            record_every: None,
            trace: None,
            threads: threads.as_ref(),
            population: population.as_ref(),
            control: control.as_ref(),
            channel: channel.as_ref(),
            averaging: averaging.as_ref(),
            capacity: capacity.as_ref(),
        };
        let mut config = args.build(py, None, &s.inner, true)?;
        config.optimum = None;
        let inner = s.inner.clone();
        let engine = guard(|| args::with_limit(limit, || Engine::new(inner, &config)).map_err(Failure::from))
            .map_err(|f| f.into_py(py, None))?;
        Ok(Self {
            engine,
            custom: s.custom.clone(),
            scenario: scenario.clone().unbind(),
            cache: None,
            poisoned: false,
        })
    }

    /// Advances ``k >= 1`` steps (GIL released; Ctrl-C stops between steps and raises
    /// ``KeyboardInterrupt``, leaving the engine at the last completed step). Returns the
    /// step count.
    ///
    /// Example:
    ///     >>> e = aimd.Engine(aimd.Scenario.paper(seed=1))
    ///     >>> e.step(), e.step(9)
    ///     (1, 10)
    #[pyo3(signature = (k = None), text_signature = "($self, k=1)")]
    fn step(&mut self, py: Python<'_>, k: Option<&Bound<'_, PyAny>>) -> PyResult<u64> {
        let k = k.map_or(Ok(1), |k| args::u64_arg(py, k, "k", 1))?;
        if self.poisoned {
            let t = types(py)?;
            return Err(new_err(
                py,
                &t.internal,
                "the engine is unusable after an internal error; start a new one",
            ));
        }
        let engine = &mut self.engine;
        let r = py.detach(|| {
            guard(|| {
                let mut check = SignalCheck::new();
                for i in 0..k {
                    engine.step()?;
                    if i + 1 < k
                        && check.poll().is_break()
                        && let Some(e) = check.err.take()
                    {
                        return Err(Failure::Python(e));
                    }
                }
                Ok(())
            })
        });
        if let Err(f) = r {
            if matches!(f, Failure::Panic(_)) {
                self.poisoned = true;
            }
            return Err(f.into_py(py, self.pending()));
        }
        Ok(self.engine.current_step())
    }

    /// The current step ``k`` (the state is ``x(k)``).
    #[getter]
    fn step_count(&self) -> u64 {
        self.engine.current_step()
    }

    /// Current demands ``x(k)``, read-only ``(n, m)``.
    #[getter]
    fn demand(&mut self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        Ok(self.snapshots(py)?.0)
    }

    /// Current running averages ``xbar(k)``, read-only ``(n, m)``.
    #[getter]
    fn average(&mut self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        Ok(self.snapshots(py)?.1)
    }

    /// Capacity events sent so far, ``(m,)`` int64.
    #[getter]
    fn events(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        arrays::counts(py, self.engine.events())
    }

    /// Clamped ``lambda`` evaluations so far, ``(m,)`` int64.
    #[getter]
    fn lambda_clamped(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        arrays::counts(py, self.engine.lambda_clamped())
    }

    /// The control unit's current threshold factors ``gamma_j``, ``(m,)``: the resources'
    /// thresholds, or as last moved by the integral controller (``control=``).
    #[getter]
    fn thresholds(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        arrays::vector(py, self.engine.thresholds().to_vec())
    }

    /// Total demand per resource ``sum_i x_ij(k)``, ``(m,)``.
    #[getter]
    fn total_demand(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        arrays::vector(py, self.engine.total_demand().to_vec())
    }

    /// The bits the agents acted on in the last step, ``(m,)`` bool as a list.
    #[getter]
    fn last_bits(&self) -> Vec<bool> {
        self.engine.last_bits().to_vec()
    }

    /// ``"deterministic"``, ``"stochastic"`` or ``"classic"``.
    #[getter]
    fn algorithm(&self) -> &'static str {
        self.engine.algorithm().name()
    }

    /// The scenario.
    #[getter]
    fn scenario(&self, py: Python<'_>) -> Py<PyScenario> {
        self.scenario.clone_ref(py)
    }

    /// Derivatives at the current averages, ``grad_j f_i(xbar_i(k))``, ``(n, m)``.
    ///
    /// Example:
    ///     >>> e = aimd.Engine(aimd.Scenario.paper(seed=1)); _ = e.step(10)
    ///     >>> e.gradient().shape
    ///     (60, 3)
    fn gradient(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let (n, m) = (self.engine.scenario().n_agents(), self.engine.scenario().n_resources());
        let engine = &self.engine;
        let g = py
            .detach(|| guard(|| engine.gradient_at_average().map_err(Failure::from)))
            .map_err(|f| f.into_py(py, self.pending()))?;
        arrays::column_major(py, g, n, m)
    }

    fn __repr__(&self) -> String {
        format!(
            "Engine(algorithm='{}', n={}, m={}, step={})",
            self.engine.algorithm().name(),
            self.engine.scenario().n_agents(),
            self.engine.scenario().n_resources(),
            self.engine.current_step()
        )
    }
}
