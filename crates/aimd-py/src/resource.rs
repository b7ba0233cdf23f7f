//! `aimd.Resource`: one shared resource and its AIMD parameters.

use crate::args;
use crate::errors::{PyRes, type_err};
use aimd_core::Resource;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

/// One shared resource and the AIMD parameters broadcast for it.
///
/// Args:
///     name: display name (unique within a scenario).
///     capacity: ``C_j > 0``.
///     alpha: additive increase ``alpha_j > 0``.
///     beta: multiplicative decrease ``beta_j`` in ``[0, 1)``.
///     gamma_norm: the normalisation ``Gamma_j > 0`` of the scaling factor.
///     threshold: ``gamma_j`` in ``(0, 1]``: events when total demand exceeds ``gamma_j * C_j``.
///
/// Example:
///     >>> ram = aimd.Resource("RAM", 32.0, 0.025, 0.7, 1 / 90)
///     >>> ram.capacity, ram.threshold
///     (32.0, 1.0)
#[pyclass(name = "Resource", module = "aimd", frozen, eq, from_py_object)]
#[derive(Clone, PartialEq)]
pub struct PyResource {
    pub inner: Resource,
}

#[pymethods]
impl PyResource {
    #[new]
    #[pyo3(
        signature = (name, capacity, alpha, beta, gamma_norm, threshold = None),
        text_signature = "(name, capacity, alpha, beta, gamma_norm, threshold=1.0)"
    )]
    fn new(
        py: Python<'_>,
        name: &Bound<'_, PyAny>,
        capacity: &Bound<'_, PyAny>,
        alpha: &Bound<'_, PyAny>,
        beta: &Bound<'_, PyAny>,
        gamma_norm: &Bound<'_, PyAny>,
        threshold: Option<&Bound<'_, PyAny>>,
    ) -> PyRes<Self> {
        let inner = Resource {
            name: args::string(py, name, "name", "a str")?,
            capacity: args::real(py, capacity, "capacity")?,
            alpha: args::real(py, alpha, "alpha")?,
            beta: args::real(py, beta, "beta")?,
            gamma_norm: args::real(py, gamma_norm, "gamma_norm")?,
            threshold: threshold.map_or(Ok(1.0), |t| args::real(py, t, "threshold"))?,
        };
        inner.validate()?; // bare field names: "beta = 1.5 is out of range ..."
        Ok(Self { inner })
    }

    /// The name.
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }
    /// Capacity ``C_j``.
    #[getter]
    fn capacity(&self) -> f64 {
        self.inner.capacity
    }
    /// Additive increase ``alpha_j``.
    #[getter]
    fn alpha(&self) -> f64 {
        self.inner.alpha
    }
    /// Multiplicative decrease ``beta_j``.
    #[getter]
    fn beta(&self) -> f64 {
        self.inner.beta
    }
    /// Normalisation ``Gamma_j``.
    #[getter]
    fn gamma_norm(&self) -> f64 {
        self.inner.gamma_norm
    }
    /// Threshold factor ``gamma_j``.
    #[getter]
    fn threshold(&self) -> f64 {
        self.inner.threshold
    }

    /// The paper's three resources: RAM (32 GB), CPU (20 GHz), disk (25 x 10 GB).
    ///
    /// Example:
    ///     >>> [r.name for r in aimd.Resource.paper()]
    ///     ['RAM', 'CPU', 'disk']
    #[staticmethod]
    fn paper() -> Vec<PyResource> {
        Resource::paper()
            .into_iter()
            .map(|inner| PyResource { inner })
            .collect()
    }

    /// A copy with the given fields replaced (``name``, ``capacity``, ``alpha``, ``beta``,
    /// ``gamma_norm``, ``threshold``), checked like the constructor.
    ///
    /// Example:
    ///     >>> ram = aimd.Resource.paper()[0].replace(capacity=40.0, threshold=0.95)
    ///     >>> ram.name, ram.capacity, ram.alpha, ram.threshold
    ///     ('RAM', 40.0, 0.025, 0.95)
    #[pyo3(signature = (**fields))]
    fn replace(&self, py: Python<'_>, fields: Option<&Bound<'_, PyDict>>) -> PyRes<Self> {
        let mut r = self.inner.clone();
        for (key, v) in fields.into_iter().flat_map(|f| f.iter()) {
            let key: String = key.extract()?;
            match key.as_str() {
                "name" => r.name = args::string(py, &v, "name", "a str")?,
                "capacity" => r.capacity = args::real(py, &v, "capacity")?,
                "alpha" => r.alpha = args::real(py, &v, "alpha")?,
                "beta" => r.beta = args::real(py, &v, "beta")?,
                "gamma_norm" => r.gamma_norm = args::real(py, &v, "gamma_norm")?,
                "threshold" => r.threshold = args::real(py, &v, "threshold")?,
                other => {
                    return Err(type_err(
                        py,
                        format!(
                            "replace() got an unknown field {other:?}: expected one of name, capacity, alpha, beta, gamma_norm, threshold"
                        ),
                    )
                    .into());
                }
            }
        }
        r.validate()?;
        Ok(Self { inner: r })
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        // The constructor and its arguments: a resource is its six fields.
        let r = &self.inner;
        let cls = py.get_type::<PyResource>().into_any();
        let args = (r.name.clone(), r.capacity, r.alpha, r.beta, r.gamma_norm, r.threshold).into_pyobject(py)?;
        PyTuple::new(py, [cls, args.into_any()])
    }

    fn __repr__(&self) -> String {
        let r = &self.inner;
        format!(
            "Resource({}, capacity={:?}, alpha={:?}, beta={:?}, gamma_norm={:?}, threshold={:?})",
            crate::arrays::py_str(&r.name),
            r.capacity,
            r.alpha,
            r.beta,
            r.gamma_norm,
            r.threshold
        )
    }
}
