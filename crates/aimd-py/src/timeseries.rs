//! The recorded metrics as numpy columns: the long table (`timeseries`) and its wide view
//! (`series`), for `SimulationResult` and the sweep's table.

use crate::arrays;
use aimd_core::{CAPACITY_COLUMNS, SeriesValues, Timeseries, Varies};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PySlice};

/// Puts the long table `ts` into `d`: every column of [`Timeseries::columns`] as a
/// read-only numpy array (the resource column as the names in `resources`, NaN for the
/// distance columns of a run without an optimum), then `resource_index`. The one writer of
/// a timeseries for Python: [`SimulationResult`](crate::result::PySimulationResult) and the sweep's table use it.
pub fn timeseries_columns(d: &Bound<'_, PyDict>, ts: &Timeseries, resources: &[String]) -> PyResult<()> {
    let py = d.py();
    let np = py.import("numpy")?;
    for col in ts.columns() {
        let v: Py<PyAny> = match col.values {
            SeriesValues::Count(v) => arrays::counts(py, v)?,
            SeriesValues::Resource(v) => {
                let names: Vec<&str> = v.iter().map(|&j| resources[j].as_str()).collect();
                arrays::frozen_copy(&np.call_method1("array", (names,))?)?.unbind()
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
    let base = Timeseries::default();
    let columns = base
        .columns()
        .into_iter()
        .map(|c| (c.name, c.varies, matches!(c.values, SeriesValues::Resource(_))));
    // The columns of moving capacities, present only in their runs' tables.
    let capacity = CAPACITY_COLUMNS
        .into_iter()
        .map(|name| (name, Varies::PerResource, false));
    for (name, varies, resource) in columns.chain(capacity) {
        if resource {
            continue; // the resources are the wide view's second axis
        }
        let Some(arr) = long.get_item(name)? else { continue };
        let rows: usize = arr.len()?;
        let view = match varies {
            Varies::PerResource => arr.call_method1("reshape", ((rows / m, m),))?,
            Varies::PerStep => arr.get_item(PySlice::new(py, 0, isize::MAX, m as isize))?,
        };
        d.set_item(name, arrays::freeze(view)?)?;
    }
    Ok(d)
}
