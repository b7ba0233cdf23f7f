//! # aimd-live
//!
//! The protocol of aimd run live over real sockets: a control unit that senses the total
//! demand of each resource and broadcasts one signed bit per resource per step, and agents
//! that act on those bits with the engine's own update, reporting their demands under their
//! own keys, without ever revealing their costs. In lockstep over a perfect transport a
//! live run is the simulated run, bit for bit. The wire format and both state machines are
//! specified in `docs/protocol.md`; running it is `docs/live.md`.
//!
//! - [`frame`]: the frames, byte for byte; [`auth`]: signatures and tags; [`keyfiles`]: the
//!   key files; [`counters`]: what each side counts, every rejected frame by reason;
//! - [`transport`]: the [`Transport`](transport::Transport) trait, UDP, MQTT through a broker
//!   (feature `mqtt`), a loss shim;
//! - [`meter`]: how the control unit senses the totals (the agents' reports, or a command);
//! - [`control`]: the control unit as a service ([`ControlService`]);
//! - [`host`]: agents on this machine ([`Fleet`]: many agents of a scenario in one engine,
//!   each with its own socket and key) and [`Agent`]: one agent with a cost of its own.

pub mod auth;
pub mod control;
pub mod counters;
pub mod frame;
pub mod host;
pub mod keyfiles;
pub mod meter;
pub mod metrics;
#[cfg(feature = "mqtt")]
pub mod mosquitto;
mod params;
pub mod transport;

pub use control::{ControlService, Outcome, ServiceConfig, ServiceError};
pub use counters::{Counters, Reject};
pub use host::{Agent, Fleet, FleetError, Joined};
pub use params::{differences, run_params, scenario_from_params};
