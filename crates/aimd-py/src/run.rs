//! `aimd.Run`: one named run of a scenario file.

use crate::errors::PyRes;
use crate::pickle::{Pickled, item};
use aimd_core::{OptimumMethod, RunConfig};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

/// One named run of a scenario file: the settings ``simulate(scenario, run=name)`` uses.
///
/// Example:
///     >>> s = aimd.Scenario.from_toml("paper.toml")  # doctest: +SKIP
///     >>> s.runs["d-aimd"].algorithm                 # doctest: +SKIP
///     'deterministic'
#[pyclass(name = "Run", module = "aimd", frozen)]
#[derive(Clone)]
pub struct PyRun {
    pub name: String,
    pub config: RunConfig,
}

#[pymethods]
impl PyRun {
    /// The run's name (its output directory in the CLI).
    #[getter]
    fn name(&self) -> &str {
        &self.name
    }
    /// ``"deterministic"``, ``"stochastic"`` or ``"classic"``.
    #[getter]
    fn algorithm(&self) -> &'static str {
        self.config.algorithm.name()
    }
    /// Number of steps.
    #[getter]
    fn steps(&self) -> u64 {
        self.config.steps
    }
    /// Seed of S-AIMD's draws.
    #[getter]
    fn seed(&self) -> u64 {
        self.config.seed
    }
    /// Feedback delay.
    #[getter]
    fn delay(&self) -> usize {
        self.config.delay
    }
    /// Record interval.
    #[getter]
    fn record_every(&self) -> u64 {
        self.config.record_every
    }
    /// Traced agents.
    #[getter]
    fn trace(&self) -> Vec<usize> {
        self.config.trace.clone()
    }
    /// Worker threads, or ``None``.
    #[getter]
    fn threads(&self) -> Option<usize> {
        self.config.threads
    }
    /// The optimum method (``"auto"``, ``"clarabel"``, ``"separable"``, ``"dual"``) or ``None`` (off).
    #[getter]
    fn optimum(&self) -> Option<&'static str> {
        self.config.optimum.map(OptimumMethod::name)
    }
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        self.reduce(py)
    }

    fn __repr__(&self) -> String {
        format!(
            "Run({}, algorithm='{}', steps={}, seed={}, delay={}, record_every={})",
            crate::arrays::py_str(&self.name),
            self.config.algorithm.name(),
            self.config.steps,
            self.config.seed,
            self.config.delay,
            self.config.record_every
        )
    }
}

impl Pickled for PyRun {
    const KIND: &'static str = "Run";

    /// `name` and `config` (the core's `RunConfig` through serde).
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("name", &self.name)?;
        d.set_item("config", pythonize::pythonize(py, &self.config)?)?;
        Ok(d)
    }

    fn from_state(_py: Python<'_>, d: &Bound<'_, PyDict>) -> PyRes<Self> {
        let config: RunConfig = pythonize::depythonize(&item(d, "config")?).map_err(PyErr::from)?;
        Ok(PyRun {
            name: item(d, "name")?.extract()?,
            config,
        })
    }
}
