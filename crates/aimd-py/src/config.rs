//! The keyword arguments that make a run's settings (`algorithm=`, `steps=`, ...,
//! `run=`), shared by `simulate`, `Engine`, `sweep` and `predict_events`.

use crate::args;
use crate::arrays;
use crate::errors::{PyRes, scenario_err};
use crate::options;
use crate::run::PyRun;
use crate::scenario::PyScenario;
use aimd_core::{Algorithm, RunConfig, Scenario};
use pyo3::prelude::*;

/// The keyword arguments of `simulate` (and of `Engine`) that make a `RunConfig`.
pub struct ConfigArgs<'a, 'py> {
    pub algorithm: Option<&'a Bound<'py, PyAny>>,
    pub steps: Option<&'a Bound<'py, PyAny>>,
    pub seed: Option<&'a Bound<'py, PyAny>>,
    pub delay: Option<&'a Bound<'py, PyAny>>,
    pub record_every: Option<&'a Bound<'py, PyAny>>,
    pub trace: Option<&'a Bound<'py, PyAny>>,
    pub threads: Option<&'a Bound<'py, PyAny>>,
    pub population: Option<&'a Bound<'py, PyAny>>,
    pub control: Option<&'a Bound<'py, PyAny>>,
    pub channel: Option<&'a Bound<'py, PyAny>>,
    pub averaging: Option<&'a Bound<'py, PyAny>>,
    pub capacity: Option<&'a Bound<'py, PyAny>>,
}

impl ConfigArgs<'_, '_> {
    /// Starts from `base` (a scenario file's run) or the defaults and applies every argument
    /// given over `scenario` (its agents for the population schedule, its resources for the
    /// capacities); `open_ended`: the run has no last step (an `Engine`).
    pub fn build(
        &self,
        py: Python<'_>,
        base: Option<RunConfig>,
        scenario: &Scenario,
        open_ended: bool,
    ) -> PyRes<RunConfig> {
        let n = scenario.n_agents();
        let from_run = base.is_some();
        let mut c = base.unwrap_or_else(|| RunConfig::new(Algorithm::Deterministic, 10_000));
        if let Some(a) = self.algorithm {
            let s = args::string(
                py,
                a,
                "algorithm",
                "one of \"deterministic\", \"stochastic\", \"classic\"",
            )?;
            c.algorithm = Algorithm::parse(&s)?;
        }
        if let Some(s) = self.steps {
            c.steps = args::u64_arg(py, s, "steps", 1)?;
            if !from_run && self.record_every.is_none() {
                c.record_every = (c.steps / 1000).max(1);
            }
        }
        if let Some(s) = self.seed {
            c.seed = args::u64_arg(py, s, "seed", 0)?;
        }
        if let Some(d) = self.delay {
            c.delay = args::usize_arg(py, d, "delay", 0)?;
        }
        if let Some(r) = self.record_every {
            c.record_every = args::u64_arg(py, r, "record_every", 1)?;
        }
        if let Some(t) = self.trace {
            c.trace = arrays::index_array(py, t, "trace")?;
        }
        if let Some(t) = self.threads {
            c.threads = args::opt_usize_arg(py, Some(t), "threads", 1)?;
        }
        if let Some(p) = self.population {
            c.population = options::population(py, p, n)?;
        }
        if let Some(v) = self.channel {
            c.channel = options::channel(py, v)?;
        }
        if let Some(v) = self.averaging {
            c.averaging = options::averaging(py, v)?;
        }
        if let Some(p) = self.control {
            c.control = options::control(py, p)?;
        }
        if let Some(v) = self.capacity {
            let bound = if open_ended { u64::MAX } else { c.steps };
            c.capacity = std::sync::Arc::new(options::capacity(py, v, scenario.resources(), bound)?);
        }
        // Checked as a whole by `Simulation::new` / `Engine::new` (the core's one validation),
        // once the caller has settled the optimum.
        Ok(c)
    }
}

/// The run named `r` (a string) of the scenario, or `r` itself (an `aimd.Run`).
pub fn find_run(py: Python<'_>, scenario: &PyScenario, r: &Bound<'_, PyAny>) -> PyResult<PyRun> {
    if let Ok(run) = r.cast::<PyRun>() {
        return Ok(run.get().clone());
    }
    let name = args::string(py, r, "run", "the name of one of scenario.runs or an aimd.Run")?;
    scenario.runs.iter().find(|x| x.name == name).cloned().ok_or_else(|| {
        let names: Vec<&str> = scenario.runs.iter().map(|x| x.name.as_str()).collect();
        scenario_err(
            py,
            format!(
                "run = {} is not a run of this scenario: expected one of {}",
                args::cut(&format!("{name:?}")),
                args::cut(&format!("{names:?}"))
            ),
        )
    })
}
