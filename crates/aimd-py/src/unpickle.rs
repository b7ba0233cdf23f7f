//! `aimd._aimd._unpickle`: the one function every pickled object of the module names, which
//! restores it by its kind (see [`crate::pickle`]).

use crate::agents::PyAgents;
use crate::errors::scenario_err;
use crate::optimum::PyOptimum;
use crate::pickle::Pickled;
use crate::result::{PySimulationResult, PyTrace};
use crate::run::PyRun;
use crate::scenario::PyScenario;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// `T` from its pickled state, as a Python object.
fn restore<T>(py: Python<'_>, state: &Bound<'_, PyDict>) -> PyResult<Py<PyAny>>
where
    T: Pickled + pyo3::PyClass + Into<pyo3::PyClassInitializer<T>>,
{
    Ok(Py::new(py, T::from_state(py, state)?)?.into_any())
}

/// Restores a pickled object (what the classes' `__reduce__` names; not for direct use).
#[pyfunction]
pub fn _unpickle(py: Python<'_>, kind: &str, state: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
    let d = state
        .cast::<PyDict>()
        .map_err(|_| scenario_err(py, "pickled state: expected a dict"))?;
    match kind {
        PyAgents::KIND => restore::<PyAgents>(py, d),
        PyScenario::KIND => restore::<PyScenario>(py, d),
        PyRun::KIND => restore::<PyRun>(py, d),
        PyOptimum::KIND => restore::<PyOptimum>(py, d),
        PyTrace::KIND => restore::<PyTrace>(py, d),
        PySimulationResult::KIND => restore::<PySimulationResult>(py, d),
        other => Err(scenario_err(py, format!("pickled state: unknown kind {other:?}"))),
    }
}
