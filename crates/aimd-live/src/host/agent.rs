//! One agent with a cost of its own (the library's agent, in Rust and Python): a fleet of
//! one over its own socket, its own engine of one agent, a new engine when the control unit
//! restarts.

use super::step::FleetSource;
use super::{Fleet, FleetError, Joined, Timing};
use crate::auth::{Public, Secret};
use crate::frame::RunParams;
use crate::params::{config_from_params, scenario_from_params};
use crate::transport::Udp;
use aimd_core::{Agents, Engine, Exchange, PopulationSchedule};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};

/// Builds the agents of a run from its parameters (the costs of this agent, at least).
pub type MakeAgents = Box<dyn FnMut(&RunParams) -> aimd_core::Result<Agents> + Send>;

/// Where an agent connects and with which keys.
#[derive(Debug, Clone, Copy)]
pub struct Connect<'a> {
    /// The control unit's address.
    pub control: SocketAddr,
    /// The local address to bind (port 0: a free one).
    pub bind: SocketAddr,
    /// The agent's id in the run.
    pub id: u32,
    /// Its report key.
    pub key: &'a Secret,
    /// The control unit's public key.
    pub public: Public,
    /// How long it waits.
    pub timing: Timing,
}

/// One agent of a live run.
///
/// It joins the control unit's session, then each [`step`](Agent::step) reports its demand,
/// waits for the step's bits and moves by the engine's own update; its cost never leaves it.
pub struct Agent {
    fleet: Arc<Mutex<Fleet>>,
    engine: Engine,
    joined: Joined,
    id: u32,
    make: MakeAgents,
    /// Set once the run is over: whether it completed.
    over: Option<bool>,
}

impl std::fmt::Debug for Agent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Agent")
            .field("id", &self.id)
            .field("step", &self.engine.current_step())
            .finish()
    }
}

fn run_error(e: aimd_core::AimdError) -> FleetError {
    FleetError::Run(e.to_string())
}

impl Agent {
    /// Agent `to.id` joins the control unit at `to.control`; `make` gives the agents
    /// holding its cost for the run's parameters (a span of one agent, its id); `stop()`
    /// is polled while it waits (a signal).
    pub fn connect(
        to: Connect<'_>,
        make: MakeAgents,
        stop: Arc<dyn Fn() -> bool + Send + Sync>,
    ) -> Result<Self, FleetError> {
        let transport = Box::new(Udp::bind(to.bind, 1)?);
        Self::connect_over(to, transport, make, stop)
    }

    /// [`connect`](Self::connect) over a transport of one endpoint of the caller's (a loss
    /// shim in the tests; `to.bind` is not used).
    pub fn connect_over(
        to: Connect<'_>,
        transport: Box<dyn crate::transport::Transport>,
        make: MakeAgents,
        stop: Arc<dyn Fn() -> bool + Send + Sync>,
    ) -> Result<Self, FleetError> {
        let id = to.id;
        let mut fleet = Fleet::new(transport, to.control, id, &[to.key], to.public, to.timing, stop);
        let joined = fleet.join()?;
        let fleet = Arc::new(Mutex::new(fleet));
        let mut make = make;
        let engine = Self::engine(&fleet, &joined, id, &mut make)?;
        Ok(Self {
            fleet,
            engine,
            joined,
            id,
            make,
            over: None,
        })
    }

    fn engine(fleet: &Arc<Mutex<Fleet>>, j: &Joined, id: u32, make: &mut MakeAgents) -> Result<Engine, FleetError> {
        let agents = make(&j.params).map_err(run_error)?;
        let scenario = Arc::new(scenario_from_params(&j.params, agents).map_err(run_error)?);
        let mut config = config_from_params(&j.params);
        if j.step > 0 {
            config.population = PopulationSchedule::default().join_at(j.step, [id as usize]);
        }
        let source = Box::new(FleetSource(fleet.clone()));
        let range = id as usize..id as usize + 1;
        Engine::new_remote(scenario, &config, range, source).map_err(run_error)
    }

    /// The session joined and the run's parameters.
    pub fn joined(&self) -> &Joined {
        &self.joined
    }

    /// The step the agent is at.
    pub fn step_number(&self) -> u64 {
        self.engine.current_step()
    }

    /// Its demand `x(k)`, one value per resource.
    pub fn demand(&self) -> &[f64] {
        self.engine.demand()
    }

    /// Its running average, one value per resource.
    pub fn average(&self) -> &[f64] {
        self.engine.average()
    }

    /// What this agent counted (frames rejected by reason, bits missed).
    pub fn counters(&self) -> Arc<crate::Counters> {
        self.fleet
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .counters
            .clone()
    }

    /// Advances one step: `Some(k)`, the step reached (see [`demand`](Self::demand)), or
    /// `None` once the run is over (then [`completed`](Self::completed) says how).
    pub fn step(&mut self) -> Result<Option<u64>, FleetError> {
        if self.over.is_some() {
            return Ok(None);
        }
        if self.engine.current_step() >= self.joined.params.steps {
            let now = Exchange {
                step: self.engine.current_step(),
                agents: self.id as usize..self.id as usize + 1,
                demand: self.engine.demand(),
                active: self.engine.active(),
            };
            let done = self
                .fleet
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .finish(&now)?;
            self.over = Some(done);
            return Ok(None);
        }
        self.engine.step().map_err(run_error)?;
        if !self.engine.remote_stopped() {
            return Ok(Some(self.engine.current_step()));
        }
        let mut fleet = self.fleet.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some(e) = fleet.error.take() {
            return Err(e);
        }
        if let Some(j) = fleet.restarted.take() {
            // A new session: from zero, at the step the new control unit welcomed us to.
            self.joined = fleet.adopt(j);
            drop(fleet);
            self.engine = Self::engine(&self.fleet, &self.joined, self.id, &mut self.make)?;
            return Ok(Some(self.engine.current_step()));
        }
        self.over = Some(fleet.ended.is_some_and(|(_, c)| c));
        fleet.say_goodbye()?;
        Ok(None)
    }

    /// Whether the run completed (`None` while it goes on).
    pub fn completed(&self) -> Option<bool> {
        self.over
    }

    /// Runs to the end, calling `each(k, x(k))` after every step; whether the run completed.
    pub fn run(&mut self, mut each: impl FnMut(u64, &[f64])) -> Result<bool, FleetError> {
        while let Some(k) = self.step()? {
            each(k, self.demand());
        }
        Ok(self.over.unwrap_or(false))
    }

    /// Leaves the run now (a goodbye at the current step).
    pub fn leave(&mut self) -> std::io::Result<()> {
        let k = self.engine.current_step();
        self.fleet
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .goodbye(k)
    }
}
