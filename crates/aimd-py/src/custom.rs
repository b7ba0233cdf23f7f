//! Costs written in Python, behind the core's `CustomCost` trait.
//!
//! The engine calls a custom cost with big blocks of agents (the whole population at
//! once), one call at a time, possibly from a worker thread while the thread that called
//! `simulate` has detached from the interpreter: each call attaches with `Python::attach`,
//! copies the block into a fresh `(rows, m)` float64 array, calls the Python function and
//! copies its answer back.

use crate::errors::PendingError;
use aimd_core::{AimdError, Columns, ColumnsMut, Cost, CustomCost, Gradient, Result};
use numpy::npyffi::NPY_ORDER;
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PySlice};
use std::ops::Range;
use std::sync::Mutex;

/// A Python cost family: `gradient(x, agents) -> (rows, m)` and `cost(x, agents) -> (rows,)`,
/// where `x` is a `(rows, m)` float64 array and `agents` the slice of agent indices.
pub struct PyCustomCost {
    n: usize,
    m: usize,
    gradient: Py<PyAny>,
    cost: Py<PyAny>,
    pending: Mutex<Option<PyErr>>,
}

impl PyCustomCost {
    /// Wraps the callables.
    pub fn new(n: usize, m: usize, gradient: Py<PyAny>, cost: Py<PyAny>) -> Self {
        Self {
            n,
            m,
            gradient,
            cost,
            pending: Mutex::new(None),
        }
    }

    /// The gradient function.
    pub fn gradient(&self) -> &Py<PyAny> {
        &self.gradient
    }

    /// The cost function.
    pub fn cost(&self) -> &Py<PyAny> {
        &self.cost
    }

    fn fail(&self, what: &str, agents: &Range<usize>, e: PyErr) -> AimdError {
        let msg = format!("{what}(x, agents=slice({}, {})) raised {e}", agents.start, agents.end);
        *self.pending.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
        AimdError::Callback(msg)
    }

    /// Calls `f(x, slice(lo, hi))` with the block as a `(rows, m)` array and returns the
    /// answer as float64, checked against `want` (its shape).
    fn call(
        &self,
        which: &str,
        f: &Py<PyAny>,
        agents: &Range<usize>,
        x: Columns<'_>,
        want: &[usize],
    ) -> Result<Vec<f64>> {
        let rows = x.rows();
        let mut block = Vec::with_capacity(rows * self.m);
        for j in 0..self.m {
            block.extend_from_slice(x.column(j));
        }
        Python::attach(|py| -> Result<Vec<f64>> {
            let run = || -> PyResult<Bound<'_, PyAny>> {
                let arr =
                    PyArray1::from_vec(py, block).reshape_with_order([rows, self.m], NPY_ORDER::NPY_FORTRANORDER)?;
                let sl = PySlice::new(py, agents.start as isize, agents.end as isize, 1);
                f.bind(py).call1((arr, sl))
            };
            let out = run().map_err(|e| self.fail(which, agents, e))?;
            let convert = || -> PyResult<Bound<'_, PyArrayDyn<f64>>> {
                let np = py.import("numpy")?;
                let kw = PyDict::new(py);
                kw.set_item("dtype", np.getattr("float64")?)?;
                Ok(np
                    .call_method("asarray", (&out,), Some(&kw))?
                    .cast_into::<PyArrayDyn<f64>>()?)
            };
            let arr = convert().map_err(|e| {
                let msg = format!(
                    "{which} returned {}, which is not an array of real numbers ({e})",
                    out.repr().map(|r| r.to_string()).unwrap_or_default()
                );
                *self.pending.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                AimdError::Callback(msg)
            })?;
            if arr.shape() != want {
                return Err(AimdError::Callback(format!(
                    "{which} returned an array of shape {:?} for agents slice({}, {}): expected shape {:?}",
                    arr.shape(),
                    agents.start,
                    agents.end,
                    want
                )));
            }
            // Column-major for the gradient (`ColumnsMut` layout), plain for the costs.
            let t = if want.len() == 2 {
                arr.call_method1("flatten", ("F",))
                    .map_err(|e| self.fail(which, agents, e))?
            } else {
                arr.call_method0("flatten").map_err(|e| self.fail(which, agents, e))?
            };
            let v: Vec<f64> = t.extract().map_err(|e| self.fail(which, agents, e))?;
            Ok(v)
        })
    }
}

impl PendingError for PyCustomCost {
    fn take_pending(&self) -> Option<PyErr> {
        self.pending.lock().unwrap_or_else(|p| p.into_inner()).take()
    }
}

impl Cost for PyCustomCost {
    fn cost_block(&self, agents: Range<usize>, x: Columns<'_>, out: &mut [f64]) -> Result<()> {
        let v = self.call("cost", &self.cost, &agents, x, &[agents.len()])?;
        out.copy_from_slice(&v);
        Ok(())
    }
}

impl Gradient for PyCustomCost {
    fn gradient_block(&self, agents: Range<usize>, x: Columns<'_>, mut out: ColumnsMut<'_>) -> Result<()> {
        let v = self.call("gradient", &self.gradient, &agents, x, &[agents.len(), self.m])?;
        out.as_mut_slice().copy_from_slice(&v);
        Ok(())
    }

    /// Unknown for Python costs: the engine then uses `lambda = 1` for an agent whose
    /// average is 0 when an event arrives (docs/model.md section 2).
    fn gradient_ratio_at_zero(&self, _agent: usize, _resource: usize, _x: Columns<'_>) -> Option<f64> {
        None
    }
}

impl CustomCost for PyCustomCost {
    fn n_agents(&self) -> usize {
        self.n
    }

    fn n_resources(&self) -> usize {
        self.m
    }
}
