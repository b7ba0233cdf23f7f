//! `aimd.live.Agent`: one agent of a live run (docs/live.md), over the Rust `aimd_live::Agent`.

use crate::agents::PyAgents;
use crate::arrays;
use crate::errors::{new_err, types};
use aimd_live::host::{Connect, Timing};
use aimd_live::keyfiles::AgentKeys;
use pyo3::prelude::*;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// One agent of a live run: it joins the control unit (``aimd-cli serve``), then each step
/// reports its demand under its own key, waits for the step's signed bits and moves by the
/// engine's own update. Its cost never leaves this process.
///
/// Args:
///     agents: the run's agents as this device knows them: an ``aimd.Agents`` of the run's
///         size whose cost of agent ``id`` is this agent's (``Agents.tourist(60, seed=1)``, a
///         custom cost in Python, ...). Only agent ``id``'s cost is ever evaluated.
///     id: the agent's id in the run (``0 <= id < n``).
///     connect: the control unit's address ``"HOST:PORT"``.
///     keys: the agent's key directory (``aimd-cli keygen --agents``): ``control.pub`` and
///         ``agents.keys`` holding this agent's key.
///     bind: the local address of its socket (default ``"0.0.0.0:0"``).
///     join_timeout, resend_after, rejoin_after: seconds (10, 0.2, 2).
///
/// Iterating gives ``(step, demand)`` after every step (``demand``: ``(m,)``), until the run
/// is over; ``run(callback)`` calls ``callback(step, demand)`` instead.
///
/// Example:
///     >>> agent = aimd.live.Agent(aimd.Agents.tourist(60, seed=1), 7, "127.0.0.1:7700", "keys/agents")  # doctest: +SKIP
///     >>> for step, x in agent:  # doctest: +SKIP
///     ...     throttle_to(x)
#[pyclass(name = "Agent", module = "aimd.live")]
pub struct PyLiveAgent {
    inner: Mutex<aimd_live::Agent>,
}

fn live_err(py: Python<'_>, msg: impl std::fmt::Display) -> PyErr {
    match types(py) {
        Ok(t) => new_err(py, &t.base, msg.to_string()),
        Err(e) => e,
    }
}

fn seconds(py: Python<'_>, name: &str, v: f64) -> PyResult<Duration> {
    if v.is_finite() && v > 0.0 && v <= 86_400.0 {
        Ok(Duration::from_secs_f64(v))
    } else {
        Err(crate::errors::param_err(
            py,
            name,
            v,
            "a number of seconds in (0, 86400]",
        ))
    }
}

/// A stop request from Python's signal handlers (Ctrl-C), kept to raise after.
type Raised = Arc<Mutex<Option<PyErr>>>;

fn stop_on_signal(raised: &Raised) -> Arc<dyn Fn() -> bool + Send + Sync> {
    let raised = raised.clone();
    Arc::new(move || {
        Python::attach(|py| match py.check_signals() {
            Ok(()) => false,
            Err(e) => {
                *raised.lock().unwrap_or_else(std::sync::PoisonError::into_inner) = Some(e);
                true
            }
        })
    })
}

#[pymethods]
impl PyLiveAgent {
    #[new]
    #[pyo3(signature = (agents, id, connect, keys, *, bind = "0.0.0.0:0", join_timeout = 10.0, resend_after = 0.2, rejoin_after = 2.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        agents: &PyAgents,
        id: u32,
        connect: &str,
        keys: PathBuf,
        bind: &str,
        join_timeout: f64,
        resend_after: f64,
        rejoin_after: f64,
    ) -> PyResult<Self> {
        let addr = |name: &str, s: &str| -> PyResult<SocketAddr> {
            use std::net::ToSocketAddrs;
            s.to_socket_addrs()
                .ok()
                .and_then(|mut a| a.next())
                .ok_or_else(|| crate::errors::param_err(py, name, format!("{s:?}"), "an address HOST:PORT"))
        };
        let (control, bind) = (addr("connect", connect)?, addr("bind", bind)?);
        let timing = Timing {
            join_timeout: seconds(py, "join_timeout", join_timeout)?,
            resend_after: seconds(py, "resend_after", resend_after)?,
            rejoin_after: seconds(py, "rejoin_after", rejoin_after)?,
        };
        let keyring = AgentKeys::read(&keys).map_err(|e| live_err(py, e))?;
        let key = keyring.key(&keys, id).map_err(|e| live_err(py, e))?.clone();
        let held = agents.inner.clone();
        let make: aimd_live::host::MakeAgents = Box::new(move |_| Ok(held.clone()));
        let raised: Raised = Arc::default();
        let stop = stop_on_signal(&raised);
        let to = Connect {
            control,
            bind,
            id,
            key: &key,
            public: keyring.public,
            timing,
        };
        let agent = py.detach(|| aimd_live::Agent::connect(to, make, stop));
        if let Some(e) = raised.lock().unwrap_or_else(std::sync::PoisonError::into_inner).take() {
            return Err(e);
        }
        let agent = agent.map_err(|e| live_err(py, e))?;
        Ok(Self {
            inner: Mutex::new(agent),
        })
    }

    /// Advances one step: the step reached, or ``None`` once the run is over.
    fn step(&self, py: Python<'_>) -> PyResult<Option<u64>> {
        let mut guard = self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let a: &mut aimd_live::Agent = &mut guard;
        let r = py.detach(|| a.step());
        r.map_err(|e| live_err(py, e))
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&self, py: Python<'_>) -> PyResult<Option<(u64, Py<PyAny>)>> {
        match self.step(py)? {
            None => Ok(None),
            Some(k) => Ok(Some((k, self.demand(py)?))),
        }
    }

    /// Runs to the end, calling ``callback(step, demand)`` after every step; whether the
    /// control unit said the run completed.
    fn run(&self, py: Python<'_>, callback: Py<PyAny>) -> PyResult<bool> {
        while let Some(k) = self.step(py)? {
            callback.call1(py, (k, self.demand(py)?))?;
        }
        Ok(self.completed().unwrap_or(false))
    }

    /// Its demand ``x(k)``, ``(m,)``.
    #[getter]
    fn demand(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let a = self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        arrays::vector(py, a.demand().to_vec())
    }

    /// Its running average, ``(m,)``.
    #[getter]
    fn average(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let a = self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        arrays::vector(py, a.average().to_vec())
    }

    /// The step it is at.
    #[getter]
    fn step_count(&self) -> u64 {
        self.inner
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .step_number()
    }

    /// The session id (hexadecimal) and the step it joined at.
    #[getter]
    fn session(&self) -> (String, u64) {
        let a = self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        (format!("{:016x}", a.joined().session), a.joined().step)
    }

    /// Whether the run completed (``None`` while it goes on).
    #[getter]
    fn completed(&self) -> Option<bool> {
        self.inner
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .completed()
    }

    /// Frames this agent dropped, by reason.
    #[getter]
    fn rejected(&self) -> std::collections::BTreeMap<&'static str, u64> {
        let a = self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        a.counters().rejections().into_iter().collect()
    }

    /// Leaves the run now (a goodbye to the control unit).
    fn leave(&self, py: Python<'_>) -> PyResult<()> {
        let mut a = self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        a.leave().map_err(|e| live_err(py, e))
    }

    fn __repr__(&self) -> String {
        let a = self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        format!("Agent(step={})", a.step_number())
    }
}
