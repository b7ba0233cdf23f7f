//! The dict options of `simulate` and `Engine` (`control=`, `channel=`, `averaging=`,
//! `population=`, `capacity=`), read with `pythonize` straight into the core's serde types: the same
//! types, and so the same keys, defaults and unknown-key errors, as the scenario file's
//! `control`, `channel`, `averaging` and `population` keys.

use crate::args;
use crate::errors::{PyRes, param_err, scenario_err};
use aimd_core::{
    Averaging, CapacitySchedule, ChangeKind, Channel, ControlPolicy, PopulationChange, PopulationSchedule, RawCapacity,
    RawPopulation, Resource,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use serde::de::DeserializeOwned;

/// Reads the dict `v`, the value of the argument `what`, into `T` through serde. Errors
/// name the key path inside the dict (`channel.loss.p: invalid type ...`).
fn from_dict<T: DeserializeOwned>(py: Python<'_>, v: &Bound<'_, PyAny>, what: &str, shape: &str) -> PyResult<T> {
    if !v.is_instance_of::<PyDict>() {
        return Err(args::wrong_type(py, what, v, shape));
    }
    let mut de = pythonize::Depythonizer::from_object(v);
    serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let message = e.inner().to_string();
        let mut segments: Vec<&serde_path_to_error::Segment> = e.path().iter().collect();
        // The path of an unknown key ends in the key itself, which the message names.
        if message.starts_with("unknown field") {
            segments.pop();
        }
        // Walk to the value the error is about: serde cannot see the field names inside
        // internally tagged variants, so the message quotes the dict it was reading.
        let mut at = what.to_string();
        let mut value = Some(v.clone());
        for s in segments {
            let key = match s {
                serde_path_to_error::Segment::Seq { index } => {
                    at.push_str(&format!("[{index}]"));
                    index.into_pyobject(py).map(|k| k.into_any()).ok()
                }
                other => {
                    let name = other.to_string();
                    at.push_str(&format!(".{name}"));
                    name.into_pyobject(py).map(|k| k.into_any()).ok()
                }
            };
            value = value.zip(key).and_then(|(v, k)| v.get_item(k).ok());
        }
        if let Some(value) = value.filter(|_| !message.starts_with("unknown field")) {
            at.push_str(&format!(" = {}", args::quote(&value)));
        }
        scenario_err(py, format!("{at}: {}", args::cut_message(&message)))
    })
}

/// A string `s` stands for the dict `{tag: s}` (a variant without parameters: `"full"`,
/// `"fixed"`), read by the same rule.
fn tagged<T: DeserializeOwned>(
    py: Python<'_>,
    v: &Bound<'_, PyAny>,
    what: &str,
    tag: &str,
    shape: &str,
) -> PyResult<T> {
    if v.is_instance_of::<PyString>() {
        let d = PyDict::new(py);
        d.set_item(tag, v)?;
        return from_dict(py, d.as_any(), what, shape);
    }
    from_dict(py, v, what, shape)
}

/// `control=None | "fixed" | {"policy": "fixed"} | {"policy": "integral", "gain": g,
/// "min_threshold": lo, "max_threshold": hi}` (bounds optional), as the TOML `control` key.
pub fn control(py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<ControlPolicy> {
    if v.is_none() {
        return Ok(ControlPolicy::Fixed);
    }
    let shape = "None, \"fixed\" or a dict {\"policy\": \"integral\", \"gain\": g, ...}";
    tagged(py, v, "control", "policy", shape)
}

/// `channel=None | {"loss": {...}, "extra_delay": {...}}`, as the TOML `channel` key.
pub fn channel(py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<Channel> {
    if v.is_none() {
        return Ok(Channel::default());
    }
    from_dict(
        py,
        v,
        "channel",
        "None or a dict {\"loss\": {...}, \"extra_delay\": {...}}",
    )
}

/// `averaging=None | "full" | {"kind": "window", "steps": W} | {"kind": "exponential",
/// "weight": w}`, as the TOML `averaging` key.
pub fn averaging(py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<Averaging> {
    if v.is_none() {
        return Ok(Averaging::default());
    }
    let shape = "None, \"full\" or a dict {\"kind\": \"window\" | \"exponential\", ...}";
    tagged(py, v, "averaging", "kind", shape)
}

/// `population=None`, a dict as the TOML `population` key (`{"leave": [{"step": s,
/// "agents": [...]}], "join": [...]}` or `{"random": {...}}`), or a sequence of
/// `(step, agent, "join" | "leave")` tuples, for `n` agents (a random churn is drawn when
/// the run starts, over its steps).
pub fn population(py: Python<'_>, v: &Bound<'_, PyAny>, n: usize) -> PyRes<PopulationSchedule> {
    if v.is_none() {
        return Ok(PopulationSchedule::default());
    }
    if v.is_instance_of::<PyDict>() {
        let spec: RawPopulation = from_dict(py, v, "population", "a dict")?;
        // A random churn is drawn when the run starts, over its steps (after a memory check).
        return Ok(spec.schedule(n)?);
    }
    let shape = "None, a dict {\"leave\": [...], \"join\": [...]} or {\"random\": {...}}, or a sequence of \
                 (step, agent, \"join\" | \"leave\") tuples";
    if v.is_instance_of::<PyString>() || v.try_iter().is_err() {
        return Err(args::wrong_type(py, "population", v, shape).into());
    }
    let tuple = "a (step, agent, \"join\" | \"leave\") tuple";
    let mut changes = Vec::new();
    for (k, item) in v.try_iter()?.enumerate() {
        let item = item?;
        let name = format!("population[{k}]");
        if item.is_instance_of::<PyString>() || item.len().ok() != Some(3) {
            return Err(args::wrong_type(py, &name, &item, tuple).into());
        }
        let step = args::u64_arg(py, &item.get_item(0)?, &format!("{name}.step"), 0)?;
        let agent = args::usize_arg(py, &item.get_item(1)?, &format!("{name}.agent"), 0)?;
        let kind = args::string(py, &item.get_item(2)?, &format!("{name}.kind"), "\"join\" or \"leave\"")?;
        let kind = match kind.as_str() {
            "join" => ChangeKind::Join,
            "leave" => ChangeKind::Leave,
            other => {
                return Err(param_err(
                    py,
                    &format!("{name}.kind"),
                    format!("{:?}", args::cut(other)),
                    "\"join\" or \"leave\"",
                )
                .into());
            }
        };
        changes.push(PopulationChange { step, agent, kind });
    }
    // The same rule as the scenario file's lists: absent until a first (in step order) join.
    Ok(PopulationSchedule::from_changes(changes))
}

/// `capacity=`: `None` (the scenario's constant capacities) or a dict with the keys of the
/// scenario file's `capacity` table (`change`, `ramp`, `periodic`, `trace`, `band`); a
/// relative trace path is looked up in the current directory. `steps` bounds the steps of
/// the changes (`u64::MAX`: an `Engine`, which has no last step).
pub fn capacity(py: Python<'_>, v: &Bound<'_, PyAny>, resources: &[Resource], steps: u64) -> PyRes<CapacitySchedule> {
    if v.is_none() {
        return Ok(CapacitySchedule::default());
    }
    let shape = "None or a dict {\"change\": [...], \"ramp\": [...], \"periodic\": {...}, \"trace\": \"file.csv\", \"band\": 0.05}";
    let spec: RawCapacity = from_dict(py, v, "capacity", shape)?;
    Ok(spec.schedule(resources, steps, std::path::Path::new("."))?)
}
