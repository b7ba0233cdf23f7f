//! Pickling, so that `pickle`, `copy`, `multiprocessing`, joblib, Dask and Ray can carry
//! scenarios, agents, optima and results.
//!
//! Each class reduces to `aimd._aimd._unpickle(kind, state)` with its state in plain Python
//! values and numpy arrays: agents as their cost terms (or matrices, or the Python
//! functions of custom costs) and per-agent parameters, runs and optima through the core's
//! serde types (`pythonize`), results as their arrays. Restoring goes through the same
//! constructors and checks as building the object anew, and every restored array is
//! read-only for good again (numpy's pickle would hand back writable arrays).
//!
//! A class writes and reads its own state, beside its other methods, by implementing
//! [`Pickled`]; this module holds what they share, and `unpickle` the function that
//! restores any of them.

use crate::arrays;
use crate::errors::{PyRes, scenario_err};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

/// A class that pickles as its state: `__reduce__` returns [`Pickled::reduce`], and
/// `aimd._aimd._unpickle` restores it with [`Pickled::from_state`].
pub trait Pickled: Sized {
    /// The name `_unpickle` knows the class by (the class's Python name).
    const KIND: &'static str;

    /// The state: plain Python values and numpy arrays.
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>>;

    /// The object again, from what [`Pickled::state`] gave, through the checks of building
    /// it anew.
    fn from_state(py: Python<'_>, state: &Bound<'_, PyDict>) -> PyRes<Self>;

    /// `(aimd._aimd._unpickle, (KIND, state))`: what `__reduce__` returns.
    fn reduce<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let f = py.import("aimd._aimd")?.getattr("_unpickle")?;
        let state = self.state(py)?.into_any();
        PyTuple::new(
            py,
            [
                f,
                PyTuple::new(py, [Self::KIND.into_pyobject(py)?.into_any(), state])?.into_any(),
            ],
        )
    }
}

/// The value of `key` in a pickled state.
pub fn item<'py>(state: &Bound<'py, PyDict>, key: &str) -> PyResult<Bound<'py, PyAny>> {
    state
        .get_item(key)?
        .ok_or_else(|| scenario_err(state.py(), format!("pickled state: missing {key:?}")))
}

/// A restored array, read-only for good.
pub fn frozen(d: &Bound<'_, PyDict>, key: &str) -> PyResult<Py<PyAny>> {
    Ok(arrays::frozen_copy(&item(d, key)?)?.unbind())
}

/// A restored array or `None`.
pub fn frozen_opt(d: &Bound<'_, PyDict>, key: &str) -> PyResult<Option<Py<PyAny>>> {
    let v = item(d, key)?;
    if v.is_none() {
        Ok(None)
    } else {
        Ok(Some(arrays::frozen_copy(&v)?.unbind()))
    }
}
