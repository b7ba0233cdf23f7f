//! `aimd.Scenario`: resources plus the agents sharing them, and the named runs of a
//! scenario file.

use crate::agents::{DEFAULT_SEED, PyAgents};
use crate::args;
use crate::arrays::{self, index_array};
use crate::custom::PyCustomCost;
use crate::errors::{PendingError, PyRes};
use crate::pickle::{Pickled, item};
use crate::resource::PyResource;
use crate::run::PyRun;
use aimd_core::{Scenario, ScenarioFile};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use std::path::PathBuf;
use std::sync::Arc;

/// Resources plus the agents sharing them.
///
/// Example:
///     >>> s = aimd.Scenario(aimd.Resource.paper(), aimd.Agents.tourist(60, seed=1))
///     >>> s.n_agents, s.n_resources
///     (60, 3)
#[pyclass(name = "Scenario", module = "aimd", frozen)]
pub struct PyScenario {
    pub inner: Arc<Scenario>,
    pub custom: Option<Arc<PyCustomCost>>,
    pub runs: Vec<PyRun>,
}

impl PyScenario {
    /// Where a failing custom cost left its exception.
    pub fn pending(&self) -> Option<&dyn PendingError> {
        self.custom.as_deref().map(|c| c as &dyn PendingError)
    }
}

#[pymethods]
impl PyScenario {
    #[new]
    fn new(py: Python<'_>, resources: &Bound<'_, PyAny>, agents: &Bound<'_, PyAny>) -> PyRes<Self> {
        let agents = args::instance::<PyAgents>(py, agents, "agents", "aimd.Agents")?.get();
        if resources.is_instance_of::<pyo3::types::PyString>() || resources.try_iter().is_err() {
            return Err(args::wrong_type(py, "resources", resources, "a sequence of aimd.Resource").into());
        }
        let mut res = Vec::new();
        for (j, r) in resources.try_iter()?.enumerate() {
            let r = r?;
            let r = args::instance::<PyResource>(py, &r, &format!("resources[{j}]"), "aimd.Resource")?;
            res.push(r.get().inner.clone());
        }
        let inner = Scenario::new(res, agents.inner.clone())?;
        Ok(Self {
            inner: Arc::new(inner),
            custom: agents.custom.clone(),
            runs: Vec::new(),
        })
    }

    /// The paper's experiment: 60 tourist agents drawn from ``seed`` (default 0, as in a
    /// scenario file) over RAM, CPU, disk.
    ///
    /// Example:
    ///     >>> aimd.Scenario.paper(seed=1).n_agents
    ///     60
    #[staticmethod]
    #[pyo3(signature = (seed = None), text_signature = "(seed=0)")]
    fn paper(py: Python<'_>, seed: Option<&Bound<'_, PyAny>>) -> PyRes<Self> {
        let seed = seed.map_or(Ok(DEFAULT_SEED), |s| args::u64_arg(py, s, "seed", 0))?;
        let inner = Scenario::paper(seed)?;
        Ok(Self {
            inner: Arc::new(inner),
            custom: None,
            runs: Vec::new(),
        })
    }

    /// Reads a TOML scenario file (the CLI's format, see docs/cli.md): resources, agents and
    /// the named runs, available as ``runs``.
    ///
    /// Example:
    ///     >>> s = aimd.Scenario.from_toml("scenarios/paper.toml")  # doctest: +SKIP
    ///     >>> list(s.runs)                                         # doctest: +SKIP
    ///     ['d-aimd', 's-aimd']
    ///
    /// Sizes are checked against ``max_memory`` (bytes or a size such as ``"512M"``; default:
    /// the memory available on the machine): agents, and each run's state, traces and records,
    /// that would not fit raise ``ScenarioError`` naming the key, the bytes and the limit.
    #[staticmethod]
    #[pyo3(signature = (path, *, max_memory = None))]
    fn from_toml(py: Python<'_>, path: &Bound<'_, PyAny>, max_memory: Option<&Bound<'_, PyAny>>) -> PyRes<Self> {
        let path = args::path(py, path, "path")?;
        let limit = args::max_memory(py, max_memory)?;
        let file = args::with_limit(limit, || ScenarioFile::from_path(&path))?;
        Ok(Self::from_file(file))
    }

    /// Parses TOML scenario text; a relative agents CSV path is resolved against ``base_dir``.
    /// ``max_memory`` as for ``from_toml``.
    ///
    /// Example:
    ///     >>> s = aimd.Scenario.from_toml_str(aimd.example_scenario())
    ///     >>> s.n_agents
    ///     60
    #[staticmethod]
    #[pyo3(signature = (text, base_dir = None, *, max_memory = None))]
    fn from_toml_str(
        py: Python<'_>,
        text: &Bound<'_, PyAny>,
        base_dir: Option<&Bound<'_, PyAny>>,
        max_memory: Option<&Bound<'_, PyAny>>,
    ) -> PyRes<Self> {
        let text = args::string(py, text, "text", "the TOML text as a str")?;
        let base = match base_dir {
            Some(b) if !b.is_none() => args::path(py, b, "base_dir")?,
            _ => PathBuf::from("."),
        };
        let limit = args::max_memory(py, max_memory)?;
        let file = args::with_limit(limit, || ScenarioFile::from_toml_str(&text, &base, "<string>"))?;
        Ok(Self::from_file(file))
    }

    /// The resources.
    #[getter]
    fn resources(&self) -> Vec<PyResource> {
        self.inner
            .resources()
            .iter()
            .map(|r| PyResource { inner: r.clone() })
            .collect()
    }

    /// The agents.
    #[getter]
    fn agents(&self) -> PyAgents {
        PyAgents {
            inner: self.inner.agents().clone(),
            custom: self.custom.clone(),
        }
    }

    /// Number of agents ``n``.
    #[getter]
    fn n_agents(&self) -> usize {
        self.inner.n_agents()
    }

    /// Number of resources ``m``.
    #[getter]
    fn n_resources(&self) -> usize {
        self.inner.n_resources()
    }

    /// The capacities ``C_j`` as an ``(m,)`` array.
    #[getter]
    fn capacities(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        arrays::vector(py, self.inner.capacities())
    }

    /// The same resources shared by the given agents only, renumbered ``0..len(agents)`` in
    /// the order given, each with its own costs (and own ``alpha``/``beta`` when set). The
    /// scenario file's runs are not kept (their traces and populations name agents of this
    /// scenario). Custom costs cannot be restricted.
    ///
    /// Example:
    ///     >>> s = aimd.Scenario.paper(1)
    ///     >>> t = s.subset([i for i in range(60) if i % 4])        # 15 agents fewer
    ///     >>> x = np.full((60, 3), 0.5)
    ///     >>> t.n_agents, bool((t.agents.gradient(x[:45])[0] == s.agents.gradient(x)[1]).all())
    ///     (45, True)
    fn subset(&self, py: Python<'_>, agents: &Bound<'_, PyAny>) -> PyRes<Self> {
        let who = index_array(py, agents, "agents")?;
        let inner = Scenario::new(self.inner.resources().to_vec(), self.inner.agents().subset(&who)?)?;
        Ok(Self {
            inner: Arc::new(inner),
            custom: None,
            runs: Vec::new(),
        })
    }

    /// The runs of the scenario file, by name, in file order (empty for scenarios built in code).
    #[getter]
    fn runs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for r in &self.runs {
            d.set_item(&r.name, Py::new(py, r.clone())?)?;
        }
        Ok(d)
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        self.reduce(py)
    }

    fn __repr__(&self) -> String {
        let names: Vec<String> = self.inner.resources().iter().map(|r| r.name.clone()).collect();
        format!(
            "Scenario(n_agents={}, resources={}, costs='{}')",
            self.inner.n_agents(),
            crate::arrays::py_list(&names),
            self.inner.agents().cost().kind()
        )
    }
}

impl PyScenario {
    fn from_file(file: ScenarioFile) -> Self {
        Self {
            inner: file.scenario,
            custom: None,
            runs: file
                .runs
                .into_iter()
                .map(|r| PyRun {
                    name: r.name,
                    config: r.config,
                })
                .collect(),
        }
    }
}

/// The example scenario file (what `aimd-cli init -` prints), as text.
///
/// Example:
///     >>> "[[resources]]" in aimd.example_scenario()
///     True
#[pyfunction]
pub fn example_scenario() -> &'static str {
    aimd_core::example_scenario()
}

impl Pickled for PyScenario {
    const KIND: &'static str = "Scenario";

    /// `resources` (as `aimd.Resource` objects), `agents` (their state) and `runs`.
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let resources: Vec<PyResource> = self
            .inner
            .resources()
            .iter()
            .map(|r| PyResource { inner: r.clone() })
            .collect();
        d.set_item("resources", resources)?;
        d.set_item("agents", self.agents().state(py)?)?;
        let runs = self
            .runs
            .iter()
            .map(|r| Py::new(py, r.clone()))
            .collect::<PyResult<Vec<_>>>()?;
        d.set_item("runs", runs)?;
        Ok(d)
    }

    fn from_state(py: Python<'_>, d: &Bound<'_, PyDict>) -> PyRes<Self> {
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
}
