//! numpy in and out: validated input arrays and read-only output arrays.

use crate::errors::{PyRes, scenario_err};
use numpy::npyffi::NPY_ORDER;
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// An input array converted to float64, row-major (C order), with its shape.
pub struct FloatArray {
    pub data: Vec<f64>,
    pub shape: Vec<usize>,
}

fn index_text(flat: usize, shape: &[usize]) -> String {
    let mut idx = vec![0; shape.len()];
    let mut rest = flat;
    for d in (0..shape.len()).rev() {
        let s = shape[d].max(1);
        idx[d] = rest % s;
        rest /= s;
    }
    idx.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(", ")
}

fn shape_text(shape: &[usize]) -> String {
    if shape.len() == 1 {
        format!("({},)", shape[0])
    } else {
        format!(
            "({})",
            shape.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", ")
        )
    }
}

fn want_text(want: &[Option<usize>], names: &[&str]) -> String {
    let parts: Vec<String> = want
        .iter()
        .zip(names)
        .map(|(w, n)| w.map_or_else(|| n.to_string(), |v| v.to_string()))
        .collect();
    if parts.len() == 1 {
        format!("({},)", parts[0])
    } else {
        format!("({})", parts.join(", "))
    }
}

/// `numpy.asarray(obj)` with a dtype check: `kinds` are the accepted numpy dtype kinds.
fn as_array<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>, name: &str, kinds: &str) -> PyResult<Bound<'py, PyAny>> {
    let np = py.import("numpy")?;
    let arr = np
        .call_method1("asarray", (obj,))
        .map_err(|e| scenario_err(py, format!("{name}: cannot be read as a numeric array: {e}")))?;
    let dtype = arr.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    let size: usize = arr.getattr("size")?.extract()?;
    if !kinds.contains(kind.as_str()) && size > 0 {
        let what = if kinds == "iu" { "integers" } else { "real numbers" };
        return Err(scenario_err(
            py,
            format!("{name} has dtype {}: expected an array of {what}", dtype.str()?),
        ));
    }
    Ok(arr)
}

/// Reads a real array of the expected shape (`None` = any length along that axis; `axes`
/// names the axes for the message). With `finite`, NaN and infinities are rejected.
pub fn float_array<'py>(
    py: Python<'py>,
    obj: &Bound<'py, PyAny>,
    name: &str,
    want: &[Option<usize>],
    axes: &[&str],
    finite: bool,
) -> PyResult<FloatArray> {
    let arr = as_array(py, obj, name, "iuf")?;
    let np = py.import("numpy")?;
    let kw = PyDict::new(py);
    kw.set_item("dtype", np.getattr("float64")?)?;
    let arr = np.call_method("ascontiguousarray", (arr,), Some(&kw))?;
    let arr = arr.cast_into::<PyArrayDyn<f64>>()?;
    let shape = arr.shape().to_vec();
    let ok = shape.len() == want.len() && shape.iter().zip(want).all(|(s, w)| w.is_none_or(|w| *s == w));
    if !ok {
        return Err(scenario_err(
            py,
            format!(
                "{name} has shape {}: expected shape {}",
                shape_text(&shape),
                want_text(want, axes)
            ),
        ));
    }
    let data = arr.readonly().as_slice()?.to_vec();
    if finite && let Some(k) = data.iter().position(|v| !v.is_finite()) {
        return Err(scenario_err(
            py,
            format!(
                "{name}[{}] = {} is out of range: expected a finite number",
                index_text(k, &shape),
                data[k]
            ),
        ));
    }
    Ok(FloatArray { data, shape })
}

/// Reads a real array broadcast to `shape` by numpy's rules (a scalar, a per-resource
/// `(m,)` array for an `(n, m)` shape, or the full shape), named `axes` in messages.
pub fn broadcast_float_array<'py>(
    py: Python<'py>,
    obj: &Bound<'py, PyAny>,
    name: &str,
    shape: &[usize],
    axes: &[&str],
    finite: bool,
) -> PyRes<FloatArray> {
    let arr = as_array(py, obj, name, "iuf")?;
    // The full array is copied (and reordered) from the broadcast view: a scalar alpha for
    // 10^12 custom agents must fail fast, not abort.
    let cells = aimd_core::memory::product(&shape.iter().map(|&s| s as u128).collect::<Vec<_>>());
    aimd_core::memory::check(
        name,
        format!("an array of shape {}", shape_text(shape)),
        aimd_core::memory::product(&[cells, 8, 3]),
    )?;
    let np = py.import("numpy")?;
    let wide = np.call_method1("broadcast_to", (&arr, shape.to_vec())).map_err(|_| {
        let given: Vec<usize> = arr.getattr("shape").and_then(|s| s.extract()).unwrap_or_default();
        let want: Vec<Option<usize>> = shape.iter().map(|&s| Some(s)).collect();
        scenario_err(
            py,
            format!(
                "{name} has shape {}: expected a scalar or an array that broadcasts to shape {} = {}",
                shape_text(&given),
                want_text(&vec![None; axes.len()], axes),
                want_text(&want, axes)
            ),
        )
    })?;
    let want: Vec<Option<usize>> = shape.iter().map(|&s| Some(s)).collect();
    Ok(float_array(py, &wide, name, &want, axes, finite)?)
}

/// A size of the costs (`n` agents, `m` resources): as given, or one more than the largest
/// index in the array of the terms that holds them, and how messages name it.
pub struct Size {
    pub value: usize,
    /// `n`, or `n (one more than the largest agent index, agent[7] = 99)`.
    pub named: String,
}

/// The size `size` (`n` or `m`) of costs from `terms` terms: `given`, else one more than the
/// largest entry of `indices` (the array `array`: `agent` or `resource`) as long as the terms
/// can give every agent (resource) a term; else an error naming the entry, since every agent
/// needs a strictly convex term on every resource.
pub fn size_of_terms(
    py: Python<'_>,
    given: Option<usize>,
    indices: &[usize],
    size: &str,
    array: &str,
) -> PyResult<Size> {
    if let Some(value) = given {
        return Ok(Size {
            value,
            named: size.to_string(),
        });
    }
    let Some((k, &largest)) = indices
        .iter()
        .enumerate()
        .max_by_key(|&(k, &i)| (i, std::cmp::Reverse(k)))
    else {
        return Ok(Size {
            value: 0,
            named: size.to_string(),
        });
    };
    let what = if array == "agent" { "agents" } else { "resources" };
    if largest >= indices.len() {
        let each = if array == "agent" {
            format!("every agent from 0 to {size} - 1 needs a strictly convex term on every resource")
        } else {
            format!("every agent needs a strictly convex term on every resource from 0 to {size} - 1")
        };
        return Err(scenario_err(
            py,
            format!(
                "{array}[{k}] = {largest} is the largest {array} index, so {size} (not given: one more than the \
                 largest {array} index) would be {}, but {} term(s) can give at most {} {what} a term: {each}; \
                 number the {what} from 0 without gaps",
                largest as u128 + 1,
                indices.len(),
                indices.len()
            ),
        ));
    }
    Ok(Size {
        value: largest + 1,
        named: format!("{size} (one more than the largest {array} index, {array}[{k}] = {largest})"),
    })
}

/// Reads a 1-d array of non-negative integers (indices). Signed and unsigned numpy
/// integers keep their values (a `uint64` index `2**63` is reported as itself); a list of
/// Python integers too large for numpy's integer types is read element by element, so the
/// message names the element and quotes it.
pub fn index_array<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Vec<usize>> {
    if obj.is_instance_of::<pyo3::types::PyString>() {
        return Err(crate::args::wrong_type(py, name, obj, "a 1-d array of indices"));
    }
    let arr = py
        .import("numpy")?
        .call_method1("asarray", (obj,))
        .map_err(|e| scenario_err(py, format!("{name}: cannot be read as an array of indices: {e}")))?;
    let ndim: usize = arr.getattr("ndim")?.extract()?;
    if ndim != 1 {
        let shape: Vec<usize> = arr.getattr("shape")?.extract()?;
        return Err(scenario_err(
            py,
            format!("{name} has shape {}: expected a 1-d array", shape_text(&shape)),
        ));
    }
    let kind: String = arr.getattr("dtype")?.getattr("kind")?.extract()?;
    let size: usize = arr.getattr("size")?.extract()?;
    let index_max = i128::try_from(usize::MAX).unwrap_or(i128::MAX);
    let out_of_range = |k: usize, x: &dyn std::fmt::Display| {
        scenario_err(py, format!("{name}[{k}] = {x} is out of range: expected an index >= 0"))
    };
    match kind.as_str() {
        _ if size == 0 => Ok(Vec::new()),
        "u" => {
            let v: Vec<u64> = arr
                .call_method1("astype", ("uint64",))?
                .call_method0("tolist")?
                .extract()?;
            v.iter()
                .enumerate()
                .map(|(k, &x)| usize::try_from(x).map_err(|_| out_of_range(k, &x)))
                .collect()
        }
        "i" => {
            let v: Vec<i64> = arr
                .call_method1("astype", ("int64",))?
                .call_method0("tolist")?
                .extract()?;
            v.iter()
                .enumerate()
                .map(|(k, &x)| usize::try_from(x).map_err(|_| out_of_range(k, &x)))
                .collect()
        }
        // Python integers beyond int64/uint64, or a mix of types: element by element.
        "O" => {
            let items: Vec<Bound<'py, PyAny>> = arr.call_method0("tolist")?.extract()?;
            items
                .iter()
                .enumerate()
                .map(|(k, x)| {
                    crate::args::int_in(py, x, &format!("{name}[{k}]"), 0, index_max)
                        .map(|v| usize::try_from(v).expect("checked against the usize range"))
                })
                .collect()
        }
        _ => Err(scenario_err(
            py,
            format!(
                "{name} has dtype {}: expected an array of integers",
                arr.getattr("dtype")?.str()?
            ),
        )),
    }
}

/// Makes `arr` read-only for good: clears `WRITEABLE` on it and on every array it is a
/// view of. numpy lets `setflags(write=True)` turn `WRITEABLE` back on when the array owns
/// its memory or when any base array in its chain is still writeable; the arrays handed
/// out here own nothing (their final base is the Rust vector's holder, which exposes no
/// writable buffer), so once no base is writeable the flag can never be set again.
pub fn freeze<'py, T>(arr: Bound<'py, T>) -> PyResult<Bound<'py, T>> {
    let np = arr.py().import("numpy")?;
    let ndarray = np.getattr("ndarray")?;
    let kw = PyDict::new(arr.py());
    kw.set_item("write", false)?;
    let mut cur = arr.as_any().clone();
    while cur.is_instance(&ndarray)? {
        cur.call_method("setflags", (), Some(&kw))?;
        cur = cur.getattr("base")?;
    }
    Ok(arr)
}

/// A read-only copy of any numpy array whose `WRITEABLE` flag can never be set again: the
/// copy's memory belongs to an immutable `bytes` object. For arrays numpy made itself
/// (string columns, arrays restored by pickle), which own their memory.
pub fn frozen_copy<'py>(arr: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let py = arr.py();
    let np = py.import("numpy")?;
    let arr = np.call_method1("asarray", (arr,))?;
    let fortran: bool = arr.getattr("flags")?.getattr("f_contiguous")?.extract::<bool>()?
        && !arr.getattr("flags")?.getattr("c_contiguous")?.extract::<bool>()?;
    let order = if fortran { "F" } else { "C" };
    let bytes = arr.call_method1("tobytes", (order,))?;
    let kw = PyDict::new(py);
    kw.set_item("dtype", arr.getattr("dtype")?)?;
    let flat = np.call_method("frombuffer", (bytes,), Some(&kw))?;
    let kw = PyDict::new(py);
    kw.set_item("order", order)?;
    flat.call_method("reshape", (arr.getattr("shape")?,), Some(&kw))
}

/// A read-only `(rows, cols)` float64 array that takes over `data` (column-major, the
/// core's layout) without copying.
pub fn column_major(py: Python<'_>, data: Vec<f64>, rows: usize, cols: usize) -> PyResult<Py<PyAny>> {
    let a = PyArray1::from_vec(py, data).reshape_with_order([rows, cols], NPY_ORDER::NPY_FORTRANORDER)?;
    Ok(freeze(a)?.into_any().unbind())
}

/// A read-only `(rows, cols)` float64 array from row-major `data`, without copying.
pub fn row_major(py: Python<'_>, data: Vec<f64>, rows: usize, cols: usize) -> PyResult<Py<PyAny>> {
    let a = PyArray1::from_vec(py, data).reshape_with_order([rows, cols], NPY_ORDER::NPY_CORDER)?;
    Ok(freeze(a)?.into_any().unbind())
}

/// A read-only 1-d float64 array.
pub fn vector(py: Python<'_>, data: Vec<f64>) -> PyResult<Py<PyAny>> {
    Ok(freeze(PyArray1::from_vec(py, data))?.into_any().unbind())
}

/// A read-only 1-d int64 array.
pub fn counts(py: Python<'_>, data: &[u64]) -> PyResult<Py<PyAny>> {
    let v: Vec<i64> = data.iter().map(|&x| i64::try_from(x).unwrap_or(i64::MAX)).collect();
    Ok(freeze(PyArray1::from_vec(py, v))?.into_any().unbind())
}

/// Column-major copy of a row-major `(rows, cols)` array.
pub fn to_column_major(row_major: &[f64], rows: usize, cols: usize) -> Vec<f64> {
    let mut out = vec![0.0; rows * cols];
    for i in 0..rows {
        for j in 0..cols {
            out[j * rows + i] = row_major[i * cols + j];
        }
    }
    out
}

/// Row-major copy of a column-major `(rows, cols)` array (the core's layout).
pub fn to_row_major(column_major: &[f64], rows: usize, cols: usize) -> Vec<f64> {
    let mut out = vec![0.0; rows * cols];
    for j in 0..cols {
        for i in 0..rows {
            out[i * cols + j] = column_major[j * rows + i];
        }
    }
    out
}

/// A Python-style string literal (single quotes).
pub fn py_str(s: &str) -> String {
    format!("'{}'", s.replace('\\', "\\\\").replace('\'', "\\'"))
}

/// A Python-style list of strings.
pub fn py_list(v: &[String]) -> String {
    format!("[{}]", v.iter().map(|s| py_str(s)).collect::<Vec<_>>().join(", "))
}
