//! # aimd-core
//!
//! The engine of **aimd**: distributed multi-resource allocation by additive increase,
//! multiplicative decrease, following `docs/model.md` (Alam, Shorten, Wirth, Yu, Allerton 2018).
//!
//! `n` agents share `m` resources. Each agent has a private convex cost. Every step the
//! [`ControlUnit`] compares the total demand of each resource with its capacity and
//! broadcasts one bit per resource through the [`SignalPath`]; agents increase their demand
//! by `alpha_j` or, on an event, back off deterministically (D-AIMD), randomly (S-AIMD) or
//! always (classic AIMD). Their running averages approach the social optimum, which
//! [`optimum::solve`] computes centrally as the yardstick.
//!
//! ```
//! use aimd_core::{simulate, Algorithm, RunConfig, Scenario};
//! use std::sync::Arc;
//!
//! let scenario = Arc::new(Scenario::paper(1)?); // 60 tourist agents, RAM/CPU/disk
//! let mut config = RunConfig::new(Algorithm::Deterministic, 1_000);
//! config.optimum = None;
//! let result = simulate(&scenario, &config)?;
//! assert_eq!(result.steps, 1_000);
//! assert!(result.events.iter().all(|&e| e > 0));
//! # Ok::<(), aimd_core::AimdError>(())
//! ```

mod columns;
mod control;
pub mod cost;
mod engine;
mod error;
pub mod exact;
mod limits;
mod model;
pub mod optimum;
mod run;

pub use limits::{bounded, memory};

pub use columns::{Columns, ColumnsMut};
pub use control::{ControlUnit, SignalPath};
pub use cost::{
    Coefficients, Cost, CostModel, CoupledQuadratic, CustomCost, Gradient, SeparableCost, SeparablePolynomial, Term,
    Tourist, TouristType, read_terms_csv, read_terms_csv_span, write_terms_csv,
};
pub use engine::Engine;
pub use engine::exchange::{BitSource, Exchange, total_demand};
pub use engine::reduction::MAX_BLOCK_STEPS;
pub use error::{AimdError, Result};
pub use exact::{CHUNK_AGENTS, Combine, ExactSum, Shard, ThreadGroup, shard_ranges};
pub use limits::memory::MemoryLimit;
pub use model::averaging::{Averaging, MAX_WINDOW};
pub use model::capacity::{
    CapacitySchedule, Change, Cursor, DEFAULT_BAND, Knot, MAX_CAPACITY_KNOTS, MAX_PERIOD, Periodic, RawCapacity,
};
pub use model::channel::{Channel, ExtraDelay, Loss, MAX_EXTRA_DELAY};
pub use model::config::{Algorithm, MAX_DELAY, OptimumMethod, RunConfig};
pub use model::control::{ControlPolicy, MAX_ADAPTIVE_THRESHOLD};
pub use model::population::{ChangeKind, PopulationChange, PopulationSchedule, RandomChurn};
pub use model::resource::{MAX_NAME_CHARS, Resource};
pub use model::scenario::{Agents, Scenario};
pub use model::scenario_file::{AgentSource, NamedRun, RawPopulation, ScenarioFile, example_scenario};
pub use model::sweep::{MAX_RUNS, SweepSpec, SweepValue};
pub use optimum::{Optimum, OptimumStatus, SolveOptions, SolvedBy};
pub use run::events::{EventLaw, EventPrediction, caveat_counts, predict_events, predict_events_counted};
pub use run::metrics::{Distance, GradientStats, Record};
pub use run::recovery::{recovery_steps, recovery_steps_long};
pub use run::results::{RunResult, Trace};
pub use run::simulate::{Observer, Simulation, record, simulate};
pub use run::sweep::{SWEEP_SETTINGS, Sweep, SweepMonitor};
pub use run::sweep_result::{ColumnKind, SweepColumn, SweepResult, SweepRun, SweepTable};
pub use run::timeseries::{CAPACITY_COLUMNS, SeriesValues, TIMESERIES_COLUMNS, Timeseries, TimeseriesColumn, Varies};
pub use run::tracking::{Settling, Tracking, tracking};
