//! Scalar arguments from Python (integers, real numbers, flags, strings, paths and the
//! package's own classes), read so that every misuse raises a `ScenarioError` naming the
//! argument, quoting (a prefix of) the value and saying what was expected: a value out of
//! range is a `ScenarioError` (a `ValueError`), a value of the wrong type a
//! `ScenarioTypeError` (also a `TypeError`). pyo3's own conversions would raise a bare
//! `OverflowError` or a `TypeError` that does not say which argument it was.

use crate::errors::{PyRes, param_err, type_err};
use aimd_core::MemoryLimit;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyFloat, PyInt, PyString};
use std::path::PathBuf;

/// Longest quoted value in a message; longer ones are cut with `...`.
const MAX_QUOTED: usize = 40;

/// `repr(v)`, cut to [`MAX_QUOTED`] characters.
pub fn quote(v: &Bound<'_, PyAny>) -> String {
    let text = v
        .repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| "<unprintable>".into());
    cut(&text)
}

/// `text`, cut to [`MAX_QUOTED`] characters.
pub fn cut(text: &str) -> String {
    if text.chars().count() <= MAX_QUOTED {
        text.to_string()
    } else {
        let head: String = text.chars().take(MAX_QUOTED).collect();
        format!("{head}...")
    }
}

/// Longest message passed on from a parser (which may quote a whole value).
const MAX_MESSAGE: usize = 200;

/// A parser's message, cut to [`MAX_MESSAGE`] characters.
pub fn cut_message(text: &str) -> String {
    if text.chars().count() <= MAX_MESSAGE {
        text.to_string()
    } else {
        let head: String = text.chars().take(MAX_MESSAGE).collect();
        format!("{head}...")
    }
}

/// The Python type name of `v`.
fn type_name(v: &Bound<'_, PyAny>) -> String {
    v.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "?".into())
}

/// `name = value (type) has the wrong type: expected ...` as a `ScenarioTypeError`.
pub fn wrong_type(py: Python<'_>, name: &str, v: &Bound<'_, PyAny>, expected: &str) -> PyErr {
    type_err(
        py,
        format!(
            "{name} = {} ({}) has the wrong type: expected {expected}",
            quote(v),
            type_name(v)
        ),
    )
}

/// `numpy.bool_` (called `numpy.bool` in numpy 2): a flag, not a number, here.
fn is_numpy_bool(v: &Bound<'_, PyAny>) -> bool {
    let t = v.get_type();
    let module = t.module().map(|m| m.to_string()).unwrap_or_default();
    module == "numpy" && t.name().is_ok_and(|n| n == "bool_" || n == "bool")
}

/// `2^k - 1` for the largest values of the unsigned types, the number otherwise.
fn bound_text(v: i128) -> String {
    match v {
        v if v == i128::from(u64::MAX) => "2^64 - 1".into(),
        v if v == i128::from(i64::MAX) => "2^63 - 1".into(),
        v if v == i128::from(u32::MAX) => "2^32 - 1".into(),
        v => v.to_string(),
    }
}

/// What an integer in `[min, max]` is called in messages.
pub fn int_range(min: i128, max: i128) -> String {
    format!("an integer in [{}, {}]", bound_text(min), bound_text(max))
}

/// An integer in `[min, max]`: a Python `int` or anything with `__index__` (numpy integers),
/// not a `bool`.
pub fn int_in(py: Python<'_>, v: &Bound<'_, PyAny>, name: &str, min: i128, max: i128) -> PyResult<i128> {
    let expected = int_range(min, max);
    let is_int = !v.is_instance_of::<PyBool>()
        && (v.is_instance_of::<PyInt>() || v.hasattr("__index__").unwrap_or(false))
        && !is_numpy_bool(v);
    if !is_int {
        return Err(wrong_type(py, name, v, &expected));
    }
    match v.extract::<i128>() {
        Ok(x) if (min..=max).contains(&x) => Ok(x),
        // Out of range, or beyond i128 (an OverflowError): quote what was given.
        _ => Err(param_err(py, name, cut(&v.str()?.to_string()), &expected)),
    }
}

/// An unsigned 64-bit integer `>= min`.
pub fn u64_arg(py: Python<'_>, v: &Bound<'_, PyAny>, name: &str, min: u64) -> PyResult<u64> {
    let x = int_in(py, v, name, i128::from(min), i128::from(u64::MAX))?;
    Ok(u64::try_from(x).expect("checked against the u64 range"))
}

/// A count or index `>= min` (a `usize`).
pub fn usize_arg(py: Python<'_>, v: &Bound<'_, PyAny>, name: &str, min: usize) -> PyResult<usize> {
    let max = i128::try_from(usize::MAX).unwrap_or(i128::MAX);
    let x = int_in(py, v, name, min as i128, max)?;
    Ok(usize::try_from(x).expect("checked against the usize range"))
}

/// `None` or a count `>= min`.
pub fn opt_usize_arg(py: Python<'_>, v: Option<&Bound<'_, PyAny>>, name: &str, min: usize) -> PyResult<Option<usize>> {
    match v {
        Some(v) if !v.is_none() => usize_arg(py, v, name, min).map(Some),
        _ => Ok(None),
    }
}

/// A real number (a Python `int` or `float`, numpy scalars, anything with `__float__`; not
/// a `bool` or a string). The range is the core's to check, so that its message names it.
pub fn real(py: Python<'_>, v: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    let numeric = !v.is_instance_of::<PyBool>()
        && !is_numpy_bool(v)
        && (v.is_instance_of::<PyFloat>()
            || v.is_instance_of::<PyInt>()
            || v.hasattr("__float__").unwrap_or(false)
            || v.hasattr("__index__").unwrap_or(false));
    if !numeric {
        return Err(wrong_type(py, name, v, "a real number"));
    }
    v.extract::<f64>().map_err(|_| {
        param_err(
            py,
            name,
            cut(&v.str().map(|s| s.to_string()).unwrap_or_default()),
            "a real number that fits a float64",
        )
    })
}

/// `True` or `False` (numpy booleans too).
pub fn flag(py: Python<'_>, v: &Bound<'_, PyAny>, name: &str) -> PyResult<bool> {
    v.extract::<bool>()
        .map_err(|_| wrong_type(py, name, v, "True or False"))
}

/// A `str`.
pub fn string(py: Python<'_>, v: &Bound<'_, PyAny>, name: &str, expected: &str) -> PyResult<String> {
    if !v.is_instance_of::<PyString>() {
        return Err(wrong_type(py, name, v, expected));
    }
    v.extract::<String>()
}

/// A file system path: a `str` or an `os.PathLike`.
pub fn path(py: Python<'_>, v: &Bound<'_, PyAny>, name: &str) -> PyResult<PathBuf> {
    v.extract::<PathBuf>()
        .map_err(|_| wrong_type(py, name, v, "a path (str or os.PathLike)"))
}

/// An instance of the package's class `T` (`what` is its Python name, e.g. `aimd.Scenario`).
pub fn instance<'a, 'py, T: pyo3::PyClass>(
    py: Python<'py>,
    v: &'a Bound<'py, PyAny>,
    name: &str,
    what: &str,
) -> PyResult<&'a Bound<'py, T>> {
    v.cast::<T>()
        .map_err(|_| wrong_type(py, name, v, &format!("an {what}")))
}

/// What `max_memory=` accepts, in messages.
const MAX_MEMORY_EXPECTED: &str =
    "None, a number of bytes >= 1 or a size such as \"512M\" or \"8G\" (K, M, G, T: powers of 1024)";

/// `max_memory=`: `None` (the memory available on the machine), an integer number of bytes
/// or a size string (`"512M"`, `"8G"`), read by the core's [`MemoryLimit::parse`].
pub fn max_memory(py: Python<'_>, v: Option<&Bound<'_, PyAny>>) -> PyRes<Option<MemoryLimit>> {
    let Some(v) = v.filter(|v| !v.is_none()) else {
        return Ok(None);
    };
    if v.is_instance_of::<PyString>() {
        let text: String = v.extract()?;
        return Ok(Some(MemoryLimit::parse("max_memory", &text)?));
    }
    let is_int = !v.is_instance_of::<PyBool>()
        && (v.is_instance_of::<PyInt>() || v.hasattr("__index__").unwrap_or(false))
        && !is_numpy_bool(v);
    if !is_int {
        return Err(wrong_type(py, "max_memory", v, MAX_MEMORY_EXPECTED).into());
    }
    let bytes = int_in(py, v, "max_memory", 1, i128::from(u64::MAX))?;
    Ok(Some(MemoryLimit::bytes(
        u64::try_from(bytes).expect("checked against the u64 range"),
    )))
}

/// Runs `f` under `limit` (`None`: the limit in force, by default the machine's available memory).
pub fn with_limit<R>(limit: Option<MemoryLimit>, f: impl FnOnce() -> R) -> R {
    match limit {
        Some(l) => l.scope(f),
        None => f(),
    }
}
