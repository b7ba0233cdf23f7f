//! The exception hierarchy and the one place where core errors and Rust panics become
//! Python exceptions.
//!
//! ```text
//! AimdError(Exception)
//! ├── ScenarioError(AimdError, ValueError)   bad parameters, shapes, files
//! │   ├── ScenarioTypeError(ScenarioError, TypeError)   an argument of the wrong type
//! │   ├── ScenarioFileNotFoundError(ScenarioError, FileNotFoundError)   a missing input file
//! │   └── ScenarioPermissionError(ScenarioError, PermissionError)       an unreadable one
//! ├── SolverError(AimdError)                 the reference optimum failed
//! ├── NumericalError(AimdError)              a value became NaN/inf during a run
//! ├── CustomCostError(AimdError)             a Python cost/gradient failed (__cause__ = its exception)
//! └── InternalError(AimdError)               a Rust panic: a bug in aimd, never a crash
//! ```

use aimd_core::AimdError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};
use std::panic::{AssertUnwindSafe, catch_unwind};

/// The exception classes, created once per interpreter.
pub struct Types {
    pub base: Py<PyType>,
    pub scenario: Py<PyType>,
    pub scenario_type: Py<PyType>,
    pub not_found: Py<PyType>,
    pub permission: Py<PyType>,
    pub solver: Py<PyType>,
    pub numerical: Py<PyType>,
    pub custom: Py<PyType>,
    pub internal: Py<PyType>,
}

static TYPES: PyOnceLock<Types> = PyOnceLock::new();

fn make(py: Python<'_>, name: &str, bases: Bound<'_, PyTuple>, doc: &str) -> PyResult<Py<PyType>> {
    let ns = PyDict::new(py);
    ns.set_item("__module__", "aimd")?;
    ns.set_item("__doc__", doc)?;
    let ty = py.import("builtins")?.getattr("type")?.call1((name, bases, ns))?;
    Ok(ty.cast_into::<PyType>()?.unbind())
}

/// The docstring of `aimd.SolverError`.
const DOC_SOLVER_ERROR: &str = "The reference optimum could not be computed (solver status and advice in the message).\n\n\
    >>> aimd.optimum(scenario_with_quadratic_costs, method=\"separable\")  # doctest: +SKIP\n\
    Traceback (most recent call last):\naimd.SolverError: ...";
/// The docstring of `aimd.NumericalError`.
const DOC_NUMERICAL_ERROR: &str = "A demand, average, gradient or cost became NaN or infinite during a run; the run was \
    stopped.\n\n>>> try:\n...     aimd.simulate(s, steps=100)\n... except aimd.NumericalError as e:\n\
    ...     print(e)  # doctest: +SKIP";
/// The docstring of `aimd.CustomCostError`.
const DOC_CUSTOM_COST_ERROR: &str = "A custom cost or gradient written in Python failed or returned a bad array. When the \
    Python function raised, that exception is the __cause__.\n\n\
    >>> try:\n...     aimd.simulate(s_with_broken_custom_cost, steps=10)\n\
    ... except aimd.CustomCostError as e:\n...     print(repr(e.__cause__))  # doctest: +SKIP";
/// The docstring of `aimd.InternalError`.
const DOC_INTERNAL_ERROR: &str = "A bug in aimd (a Rust panic, caught at the boundary). Please report it with the message.\n\n\
    >>> issubclass(aimd.InternalError, aimd.AimdError)\nTrue";

/// The classes (created on first use).
pub fn types(py: Python<'_>) -> PyResult<&Types> {
    TYPES.get_or_try_init(py, || {
        let exc = py.get_type::<pyo3::exceptions::PyException>();
        let value = py.get_type::<pyo3::exceptions::PyValueError>();
        let base = make(
            py,
            "AimdError",
            PyTuple::new(py, [exc])?,
            "Base class of every error raised by aimd.\n\n\
             >>> try:\n...     aimd.Resource(\"RAM\", -1.0, 0.025, 0.7, 1 / 90)\n\
             ... except aimd.AimdError as e:\n...     print(type(e).__name__)\nScenarioError",
        )?;
        let sub = |name: &str, doc: &str| make(py, name, PyTuple::new(py, [base.bind(py).clone()])?, doc);
        // A class of aimd's that is also one of Python's (`ScenarioError` is a `ValueError`).
        let also = |name: &str, ours: &Py<PyType>, builtin: Bound<'_, PyType>, doc: &str| {
            make(py, name, PyTuple::new(py, [ours.bind(py).clone(), builtin])?, doc)
        };
        let scenario = also(
            "ScenarioError",
            &base,
            value,
            "A bad scenario, parameter, array or file (also a ValueError). The message names the \
             argument, the value and what was expected.\n\n\
             >>> aimd.Resource(\"RAM\", 32.0, 0.025, 1.5, 1 / 90)\nTraceback (most recent call last):\n\
             ...\naimd.ScenarioError: beta = 1.5 is out of range: expected a number in [0, 1)",
        )?;
        let scenario_type = also(
            "ScenarioTypeError",
            &scenario,
            py.get_type::<pyo3::exceptions::PyTypeError>(),
            "An argument of the wrong type (a ScenarioError that is also a TypeError). The message \
             names the argument, quotes the value and says what was expected.\n\n\
             >>> aimd.Resource(\"RAM\", \"32\", 0.025, 0.7, 1 / 90)\nTraceback (most recent call last):\n\
             ...\naimd.ScenarioTypeError: capacity = '32' (str) has the wrong type: expected a real number",
        )?;
        let not_found = also(
            "ScenarioFileNotFoundError",
            &scenario,
            py.get_type::<pyo3::exceptions::PyFileNotFoundError>(),
            "An input file that does not exist (a ScenarioError that is also a FileNotFoundError).\n\n\
             >>> try:\n...     aimd.Scenario.from_toml(\"no-such-file.toml\")\n\
             ... except FileNotFoundError as e:\n...     print(type(e).__name__)\nScenarioFileNotFoundError",
        )?;
        let permission = also(
            "ScenarioPermissionError",
            &scenario,
            py.get_type::<pyo3::exceptions::PyPermissionError>(),
            "An input file that may not be read (a ScenarioError that is also a PermissionError).\n\n\
             >>> issubclass(aimd.ScenarioPermissionError, PermissionError)\nTrue",
        )?;
        Ok(Types {
            scenario,
            scenario_type,
            not_found,
            permission,
            solver: sub("SolverError", DOC_SOLVER_ERROR)?,
            numerical: sub("NumericalError", DOC_NUMERICAL_ERROR)?,
            custom: sub("CustomCostError", DOC_CUSTOM_COST_ERROR)?,
            internal: sub("InternalError", DOC_INTERNAL_ERROR)?,
            base,
        })
    })
}

/// Builds an exception of class `ty` with `msg`.
pub fn new_err(py: Python<'_>, ty: &Py<PyType>, msg: impl Into<String>) -> PyErr {
    PyErr::from_type(ty.bind(py).clone(), msg.into())
}

/// A `ScenarioError` with `msg`.
pub fn scenario_err(py: Python<'_>, msg: impl Into<String>) -> PyErr {
    match types(py) {
        Ok(t) => new_err(py, &t.scenario, msg),
        Err(e) => e,
    }
}

/// A `ScenarioTypeError` with `msg`.
pub fn type_err(py: Python<'_>, msg: impl Into<String>) -> PyErr {
    match types(py) {
        Ok(t) => new_err(py, &t.scenario_type, msg),
        Err(e) => e,
    }
}

/// `name = value is out of range: expected ...`, the core's wording, as a `ScenarioError`.
pub fn param_err(py: Python<'_>, name: &str, value: impl std::fmt::Display, expected: &str) -> PyErr {
    to_py(py, AimdError::parameter(name, value, expected), None)
}

/// Where a failed custom cost left its Python exception.
pub trait PendingError {
    /// Takes the exception raised by the last failing callback, if any.
    fn take_pending(&self) -> Option<PyErr>;
}

/// Maps a core error to its exception class; the message is the core's message.
pub fn to_py(py: Python<'_>, err: AimdError, custom: Option<&dyn PendingError>) -> PyErr {
    let t = match types(py) {
        Ok(t) => t,
        Err(e) => return e,
    };
    let msg = err.to_string();
    match err {
        AimdError::Callback(_) => {
            let pending = custom.and_then(|c| c.take_pending());
            match pending {
                // KeyboardInterrupt, SystemExit...: pass through untouched.
                Some(p) if !p.is_instance_of::<pyo3::exceptions::PyException>(py) => p,
                Some(p) => {
                    let e = new_err(py, &t.custom, msg);
                    e.set_cause(py, Some(p));
                    e
                }
                None => new_err(py, &t.custom, msg),
            }
        }
        AimdError::NonFinite { .. } => new_err(py, &t.numerical, msg),
        // I/O errors by kind: a missing file is a FileNotFoundError (and a ScenarioError).
        AimdError::Io { ref source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            new_err(py, &t.not_found, msg)
        }
        AimdError::Io { ref source, .. } if source.kind() == std::io::ErrorKind::PermissionDenied => {
            new_err(py, &t.permission, msg)
        }
        AimdError::Solver { .. } => new_err(py, &t.solver, msg),
        e if e.is_input_error() => new_err(py, &t.scenario, msg),
        _ => new_err(py, &t.base, msg),
    }
}

/// The error of the bindings' functions at the Python boundary: a Python exception, made
/// from a core error by its kind ([`to_py`]). `From` both ways lets `?` work on an
/// `AimdError` and on a `PyErr` in one function returning [`PyRes`], and pyo3 raises it.
/// (Errors of custom costs need their pending exception: those go through
/// [`Failure::into_py`].)
pub struct Error(PyErr);

/// What the bindings' functions return.
pub type PyRes<T> = Result<T, Error>;

impl From<AimdError> for Error {
    fn from(e: AimdError) -> Self {
        Error(Python::attach(|py| to_py(py, e, None)))
    }
}

impl From<PyErr> for Error {
    fn from(e: PyErr) -> Self {
        Error(e)
    }
}

impl From<pyo3::CastError<'_, '_>> for Error {
    fn from(e: pyo3::CastError<'_, '_>) -> Self {
        Error(e.into())
    }
}

impl From<Error> for PyErr {
    fn from(e: Error) -> Self {
        e.0
    }
}

/// What can go wrong inside a guarded computation (all `Send`, so it can leave `py.detach`).
pub enum Failure {
    /// The core reported an error.
    Core(AimdError),
    /// A Python exception to raise as it is (e.g. `KeyboardInterrupt` from a signal check).
    Python(PyErr),
    /// A Rust panic, with its message.
    Panic(String),
}

impl From<AimdError> for Failure {
    fn from(e: AimdError) -> Self {
        Failure::Core(e)
    }
}

impl From<PyErr> for Failure {
    fn from(e: PyErr) -> Self {
        Failure::Python(e)
    }
}

impl Failure {
    /// The exception to raise.
    pub fn into_py(self, py: Python<'_>, custom: Option<&dyn PendingError>) -> PyErr {
        match self {
            Failure::Core(e) => to_py(py, e, custom),
            Failure::Python(e) => e,
            Failure::Panic(msg) => match types(py) {
                Ok(t) => new_err(
                    py,
                    &t.internal,
                    format!("internal error (a bug in aimd, please report it): {msg}"),
                ),
                Err(e) => e,
            },
        }
    }
}

/// Runs `f`, turning a panic into [`Failure::Panic`] so that it never unwinds into Python.
pub fn guard<T>(f: impl FnOnce() -> Result<T, Failure>) -> Result<T, Failure> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let msg = if let Some(s) = payload.downcast_ref::<&str>() {
                (*s).to_string()
            } else if let Some(s) = payload.downcast_ref::<String>() {
                s.clone()
            } else {
                "a Rust panic without a message".to_string()
            };
            Err(Failure::Panic(msg))
        }
    }
}

/// Registers the classes in the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let t = types(py)?;
    m.add("AimdError", t.base.bind(py))?;
    m.add("ScenarioError", t.scenario.bind(py))?;
    m.add("ScenarioTypeError", t.scenario_type.bind(py))?;
    m.add("ScenarioFileNotFoundError", t.not_found.bind(py))?;
    m.add("ScenarioPermissionError", t.permission.bind(py))?;
    m.add("SolverError", t.solver.bind(py))?;
    m.add("NumericalError", t.numerical.bind(py))?;
    m.add("CustomCostError", t.custom.bind(py))?;
    m.add("InternalError", t.internal.bind(py))?;
    Ok(())
}

/// Panics inside the guard: lets the tests check that a Rust panic becomes `InternalError`.
#[pyfunction]
pub fn _panic_for_tests(py: Python<'_>, message: String) -> PyResult<()> {
    py.detach(|| guard(|| -> Result<(), Failure> { panic!("{message}") }))
        .map_err(|f| f.into_py(py, None))
}
