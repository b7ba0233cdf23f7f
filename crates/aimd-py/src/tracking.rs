//! How a run followed its moving capacities, for Python: the core's [`Tracking`] as a
//! dict of numpy arrays (`SimulationResult.tracking`).

use crate::arrays;
use aimd_core::Tracking;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// `{"band", "mean_distance", "start", "end", "settle_steps", "overshoot",
/// "overshoot_steps"}`: one entry per change of the capacities in the arrays
/// (`settle_steps` a float array, NaN where the averages never settled; `overshoot` and
/// `overshoot_steps` `(changes, m)`, NaN where still above), read-only like every result array.
pub fn tracking_dict<'py>(py: Python<'py>, t: &Tracking, m: usize) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("band", t.band)?;
    d.set_item("mean_distance", t.mean_distance)?;
    let start: Vec<u64> = t.changes.iter().map(|c| c.start).collect();
    let end: Vec<u64> = t.changes.iter().map(|c| c.end).collect();
    let settle: Vec<f64> = t
        .changes
        .iter()
        .map(|c| c.settle_steps.map_or(f64::NAN, |s| s as f64))
        .collect();
    let rows = |f: &dyn Fn(&aimd_core::Settling) -> &[f64]| -> Vec<f64> {
        t.changes.iter().flat_map(|c| f(c).iter().copied()).collect()
    };
    let c = t.changes.len();
    d.set_item("start", arrays::counts(py, &start)?)?;
    d.set_item("end", arrays::counts(py, &end)?)?;
    d.set_item("settle_steps", arrays::vector(py, settle)?)?;
    d.set_item("overshoot", arrays::row_major(py, rows(&|s| &s.overshoot), c, m)?)?;
    let over: Vec<f64> = t
        .changes
        .iter()
        .flat_map(|c| c.overshoot_steps.iter().map(|s| s.map_or(f64::NAN, |s| s as f64)))
        .collect();
    d.set_item("overshoot_steps", arrays::row_major(py, over, c, m)?)?;
    Ok(d)
}

/// A pickled tracking dict restored: its arrays read-only again.
pub fn restored<'py>(v: &Bound<'py, PyAny>) -> PyResult<Option<Py<PyDict>>> {
    if v.is_none() {
        return Ok(None);
    }
    let d = PyDict::new(v.py());
    for (k, x) in v.cast::<PyDict>()?.iter() {
        let x = if x.hasattr("shape")? {
            arrays::frozen_copy(&x)?.into_any()
        } else {
            x
        };
        d.set_item(k, x)?;
    }
    Ok(Some(d.unbind()))
}
