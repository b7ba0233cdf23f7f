//! What a run is: the resources, the agents and their costs' families, the run's settings
//! (algorithm, delay, channel, population, averaging, control, moving capacities) and the TOML scenario file
//! that holds them. Plain data with its validation; nothing here moves a step.

pub(crate) mod averaging;
pub(crate) mod capacity;
pub(crate) mod channel;
pub(crate) mod config;
pub(crate) mod control;
pub(crate) mod population;
pub(crate) mod resource;
pub(crate) mod scenario;
pub(crate) mod scenario_file;
pub(crate) mod sweep;
pub(crate) mod tagged;
