//! Pickling, so that `pickle`, `copy`, `multiprocessing`, joblib, Dask and Ray can carry
//! scenarios, agents, optima and results.
//!
//! Each class reduces to `aimd._aimd._unpickle(kind, state)` with its state in plain Python
//! values and numpy arrays: agents as their cost terms (or matrices, or the Python
//! functions of custom costs) and per-agent parameters, runs and optima through the core's
//! serde types (`pythonize`), results as their arrays. Restoring goes through the same
//! constructors and checks as building the object anew, and every restored array is
//! read-only for good again (numpy's pickle would hand back writable arrays).

use crate::agents::PyAgents;
use crate::arrays::{self, float_array, index_array};
use crate::custom::PyCustomCost;
use crate::errors::{PyRes, scenario_err};
use crate::optimum::PyOptimum;
use crate::resource::PyResource;
use crate::result::{PyResult_, PyTrace};
use crate::run::PyRun;
use crate::scenario::PyScenario;
use aimd_core::{Agents, Algorithm, CoupledQuadratic, Optimum, RunConfig, Scenario, SeparablePolynomial, Term};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use std::sync::Arc;

/// `(aimd._aimd._unpickle, (kind, state))`: what `__reduce__` returns.
fn reduce<'py>(py: Python<'py>, kind: &str, state: Bound<'py, PyAny>) -> PyResult<Bound<'py, PyTuple>> {
    let f = py.import("aimd._aimd")?.getattr("_unpickle")?;
    PyTuple::new(
        py,
        [
            f,
            PyTuple::new(py, [kind.into_pyobject(py)?.into_any(), state])?.into_any(),
        ],
    )
}

fn item<'py>(state: &Bound<'py, PyDict>, key: &str) -> PyResult<Bound<'py, PyAny>> {
    state
        .get_item(key)?
        .ok_or_else(|| scenario_err(state.py(), format!("pickled state: missing {key:?}")))
}

/// Column-major `(n, m)` values (the core's layout) back to agent-major (`[i*m + j]`).
fn agent_major(col: &[f64], n: usize, m: usize) -> Vec<f64> {
    let mut out = vec![0.0; n * m];
    for j in 0..m {
        for i in 0..n {
            out[i * m + j] = col[j * n + i];
        }
    }
    out
}

impl PyAgents {
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (n, m) = (self.inner.n_agents(), self.inner.n_resources());
        let d = PyDict::new(py);
        d.set_item("n", n)?;
        d.set_item("m", m)?;
        let per_agent = |v: Option<&[f64]>| v.map(|v| arrays::vector(py, agent_major(v, n, m))).transpose();
        d.set_item("alpha", per_agent(self.inner.alpha())?)?;
        d.set_item("beta", per_agent(self.inner.beta())?)?;
        match self.inner.cost() {
            aimd_core::CostModel::Separable(sep) => {
                d.set_item("kind", "separable")?;
                let terms = sep.terms();
                let ints = |f: fn(&Term) -> usize| -> Vec<u64> { terms.iter().map(|t| f(t) as u64).collect() };
                d.set_item("agent", arrays::counts(py, &ints(|t| t.agent))?)?;
                d.set_item("resource", arrays::counts(py, &ints(|t| t.resource))?)?;
                d.set_item("coef", arrays::vector(py, terms.iter().map(|t| t.coef).collect())?)?;
                d.set_item("power", arrays::vector(py, terms.iter().map(|t| t.power).collect())?)?;
            }
            aimd_core::CostModel::Quadratic(q) => {
                d.set_item("kind", "quadratic")?;
                let mats: Vec<f64> = (0..n).flat_map(|i| q.q_matrix(i).to_vec()).collect();
                let lin: Vec<f64> = (0..n)
                    .flat_map(|i| (0..m).map(move |j| (i, j)))
                    .map(|(i, j)| q.q_linear(i, j))
                    .collect();
                d.set_item("Q", arrays::vector(py, mats)?)?;
                d.set_item("q", arrays::vector(py, lin)?)?;
            }
            _ => {
                let c = self
                    .custom
                    .as_ref()
                    .ok_or_else(|| scenario_err(py, "these agents' costs cannot be pickled"))?;
                d.set_item("kind", "custom")?;
                d.set_item("gradient", c.gradient().clone_ref(py))?;
                d.set_item("cost", c.cost().clone_ref(py))?;
            }
        }
        Ok(d)
    }

    fn from_state(py: Python<'_>, d: &Bound<'_, PyDict>) -> PyRes<Self> {
        let n: usize = item(d, "n")?.extract()?;
        let m: usize = item(d, "m")?.extract()?;
        let kind: String = item(d, "kind")?.extract()?;
        let (mut inner, custom) = match kind.as_str() {
            "separable" => {
                let agent = index_array(py, &item(d, "agent")?, "agent")?;
                let resource = index_array(py, &item(d, "resource")?, "resource")?;
                let k = agent.len();
                let coef = float_array(py, &item(d, "coef")?, "coef", &[Some(k)], &["k"], false)?.data;
                let power = float_array(py, &item(d, "power")?, "power", &[Some(k)], &["k"], false)?.data;
                let terms: Vec<Term> = (0..k)
                    .map(|t| Term {
                        agent: agent[t],
                        resource: resource[t],
                        coef: coef[t],
                        power: power[t],
                    })
                    .collect();
                let c = SeparablePolynomial::from_terms(n, m, &terms)?;
                (Agents::separable(c), None)
            }
            "quadratic" => {
                let mats = float_array(py, &item(d, "Q")?, "Q", &[Some(n * m * m)], &["n*m*m"], true)?.data;
                let lin = float_array(py, &item(d, "q")?, "q", &[Some(n * m)], &["n*m"], true)?.data;
                let c = CoupledQuadratic::new(n, m, mats, lin)?;
                (Agents::quadratic(c), None)
            }
            "custom" => {
                let c = Arc::new(PyCustomCost::new(
                    n,
                    m,
                    item(d, "gradient")?.unbind(),
                    item(d, "cost")?.unbind(),
                ));
                (Agents::custom(c.clone())?, Some(c))
            }
            other => {
                return Err(scenario_err(py, format!("pickled state: unknown agents kind {other:?}")).into());
            }
        };
        for (key, with) in [
            ("alpha", Agents::with_alpha as fn(Agents, Vec<f64>) -> _),
            ("beta", Agents::with_beta),
        ] {
            let v = item(d, key)?;
            if !v.is_none() {
                let v = float_array(py, &v, key, &[Some(n * m)], &["n*m"], true)?.data;
                inner = with(inner, v)?;
            }
        }
        Ok(Self { inner, custom })
    }
}

/// `__reduce__` of `PyAgents`.
pub fn reduce_agents<'py>(this: &PyAgents, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
    reduce(py, "Agents", this.state(py)?.into_any())
}

/// `__reduce__` of `PyResource`.
pub fn reduce_resource<'py>(this: &PyResource, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
    let r = &this.inner;
    let cls = py.get_type::<PyResource>().into_any();
    let args = (r.name.clone(), r.capacity, r.alpha, r.beta, r.gamma_norm, r.threshold).into_pyobject(py)?;
    PyTuple::new(py, [cls, args.into_any()])
}

/// `__reduce__` of `PyRun`.
pub fn reduce_run<'py>(this: &PyRun, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
    let d = PyDict::new(py);
    d.set_item("name", &this.name)?;
    d.set_item("config", pythonize::pythonize(py, &this.config)?)?;
    reduce(py, "Run", d.into_any())
}

fn run_from_state(d: &Bound<'_, PyDict>) -> PyResult<PyRun> {
    let config: RunConfig = pythonize::depythonize(&item(d, "config")?)?;
    Ok(PyRun {
        name: item(d, "name")?.extract()?,
        config,
    })
}

/// `__reduce__` of `PyScenario`.
pub fn reduce_scenario<'py>(this: &PyScenario, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
    let d = PyDict::new(py);
    let resources: Vec<PyResource> = this
        .inner
        .resources()
        .iter()
        .map(|r| PyResource { inner: r.clone() })
        .collect();
    d.set_item("resources", resources)?;
    let agents = PyAgents {
        inner: this.inner.agents().clone(),
        custom: this.custom.clone(),
    };
    d.set_item("agents", agents.state(py)?)?;
    let runs = this
        .runs
        .iter()
        .map(|r| Py::new(py, r.clone()))
        .collect::<PyResult<Vec<_>>>()?;
    d.set_item("runs", runs)?;
    reduce(py, "Scenario", d.into_any())
}

fn scenario_from_state(py: Python<'_>, d: &Bound<'_, PyDict>) -> PyRes<PyScenario> {
    let resources: Vec<PyResource> = item(d, "resources")?.extract()?;
    let agents = PyAgents::from_state(py, item(d, "agents")?.cast::<PyDict>()?)?;
    let runs: Vec<PyRun> = item(d, "runs")?
        .try_iter()?
        .map(|r| r.and_then(|r| Ok(r.cast::<PyRun>()?.get().clone())))
        .collect::<PyResult<_>>()?;
    let inner = Scenario::new(resources.into_iter().map(|r| r.inner).collect(), agents.inner)?;
    Ok(PyScenario {
        inner: Arc::new(inner),
        custom: agents.custom,
        runs,
    })
}

/// `__reduce__` of `PyOptimum`.
pub fn reduce_optimum<'py>(this: &PyOptimum, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
    let d = PyDict::new(py);
    d.set_item("n", this.n)?;
    d.set_item("optimum", pythonize::pythonize(py, &*this.inner)?)?;
    reduce(py, "Optimum", d.into_any())
}

fn optimum_from_state(d: &Bound<'_, PyDict>) -> PyResult<PyOptimum> {
    let inner: Optimum = pythonize::depythonize(&item(d, "optimum")?)?;
    Ok(PyOptimum {
        inner: Arc::new(inner),
        n: item(d, "n")?.extract()?,
    })
}

/// `__reduce__` of `PyTrace`.
pub fn reduce_trace<'py>(this: &PyTrace, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
    let d = PyDict::new(py);
    d.set_item("agent", this.agent)?;
    d.set_item("demand", this.demand.bind(py))?;
    d.set_item("average", this.average.bind(py))?;
    d.set_item("gradient", this.gradient.bind(py))?;
    reduce(py, "Trace", d.into_any())
}

/// A restored array, read-only for good.
fn sealed(d: &Bound<'_, PyDict>, key: &str) -> PyResult<Py<PyAny>> {
    Ok(arrays::sealed(&item(d, key)?)?.unbind())
}

/// A restored array or `None`.
fn sealed_opt(d: &Bound<'_, PyDict>, key: &str) -> PyResult<Option<Py<PyAny>>> {
    let v = item(d, key)?;
    if v.is_none() {
        Ok(None)
    } else {
        Ok(Some(arrays::sealed(&v)?.unbind()))
    }
}

fn trace_from_state(d: &Bound<'_, PyDict>) -> PyResult<PyTrace> {
    Ok(PyTrace {
        agent: item(d, "agent")?.extract()?,
        demand: sealed(d, "demand")?,
        average: sealed(d, "average")?,
        gradient: sealed(d, "gradient")?,
    })
}

/// `__reduce__` of `PyResult_`.
pub fn reduce_result<'py>(this: &PyResult_, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
    let d = PyDict::new(py);
    d.set_item("algorithm", this.algorithm)?;
    d.set_item("steps", this.steps)?;
    d.set_item("requested_steps", this.requested_steps)?;
    d.set_item("complete", this.complete)?;
    d.set_item("n_agents", this.n_agents)?;
    d.set_item("resources", this.resources.clone())?;
    d.set_item("capacities", &this.capacities)?;
    d.set_item("thresholds", &this.thresholds)?;
    d.set_item("events", &this.events)?;
    d.set_item("lambda_clamped", &this.lambda_clamped)?;
    d.set_item("bits_lost", &this.bits_lost)?;
    d.set_item("demand", &this.demand)?;
    d.set_item("average", &this.average)?;
    d.set_item("gradient", &this.gradient)?;
    d.set_item("optimum", &this.optimum)?;
    d.set_item("prices", &this.prices)?;
    d.set_item("optimum_cost", this.optimum_cost)?;
    d.set_item("reference", &this.reference)?;
    d.set_item("timeseries", &this.timeseries)?;
    d.set_item("traces", &this.traces)?;
    d.set_item("wall_seconds", this.wall_seconds)?;
    reduce(py, "SimulationResult", d.into_any())
}

fn result_from_state(py: Python<'_>, d: &Bound<'_, PyDict>) -> PyRes<PyResult_> {
    let algorithm: String = item(d, "algorithm")?.extract()?;
    let algorithm = Algorithm::parse(&algorithm)?.name();
    let timeseries = PyDict::new(py);
    for (k, v) in item(d, "timeseries")?.cast::<PyDict>()?.iter() {
        timeseries.set_item(k, arrays::sealed(&v)?)?;
    }
    let resources: Vec<String> = item(d, "resources")?.extract()?;
    let traces = PyDict::new(py);
    for (k, v) in item(d, "traces")?.cast::<PyDict>()?.iter() {
        v.cast::<PyTrace>()?;
        traces.set_item(k, v)?;
    }
    let reference = item(d, "reference")?;
    let reference = if reference.is_none() {
        None
    } else {
        Some(reference.cast::<PyOptimum>()?.clone().unbind())
    };
    Ok(PyResult_ {
        algorithm,
        steps: item(d, "steps")?.extract()?,
        requested_steps: item(d, "requested_steps")?.extract()?,
        complete: item(d, "complete")?.extract()?,
        n_agents: item(d, "n_agents")?.extract()?,
        resources: resources.clone(),
        capacities: sealed(d, "capacities")?,
        thresholds: sealed(d, "thresholds")?,
        events: sealed(d, "events")?,
        lambda_clamped: sealed(d, "lambda_clamped")?,
        bits_lost: sealed(d, "bits_lost")?,
        demand: sealed(d, "demand")?,
        average: sealed(d, "average")?,
        gradient: sealed(d, "gradient")?,
        optimum: sealed_opt(d, "optimum")?,
        prices: sealed_opt(d, "prices")?,
        optimum_cost: item(d, "optimum_cost")?.extract()?,
        reference,
        series: crate::timeseries::wide(py, &timeseries, resources.len())?.unbind(),
        timeseries: timeseries.unbind(),
        traces: traces.unbind(),
        wall_seconds: item(d, "wall_seconds")?.extract()?,
    })
}

/// Restores a pickled object (what the classes' `__reduce__` names; not for direct use).
#[pyfunction]
pub fn _unpickle(py: Python<'_>, kind: &str, state: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
    let d = state
        .cast::<PyDict>()
        .map_err(|_| scenario_err(py, "pickled state: expected a dict"))?;
    Ok(match kind {
        "Agents" => Py::new(py, PyAgents::from_state(py, d)?)?.into_any(),
        "Scenario" => Py::new(py, scenario_from_state(py, d)?)?.into_any(),
        "Run" => Py::new(py, run_from_state(d)?)?.into_any(),
        "Optimum" => Py::new(py, optimum_from_state(d)?)?.into_any(),
        "Trace" => Py::new(py, trace_from_state(d)?)?.into_any(),
        "SimulationResult" => Py::new(py, result_from_state(py, d)?)?.into_any(),
        other => return Err(scenario_err(py, format!("pickled state: unknown kind {other:?}"))),
    })
}
