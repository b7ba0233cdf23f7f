//! Python bindings of the aimd engine: the extension module `aimd._aimd`, re-exported by
//! the pure-Python package `aimd` (see `docs/python.md`).
//!
//! One job per file. The classes and functions of the module: `resource`, `agents`,
//! `run` and `scenario` (what a run is made of), `optimum` (the reference optimum),
//! `simulate` and `result` (whole runs and what they return), `sweep` (many runs in
//! parallel), `engine` (stepping by hand), `events` (the event-rate law), `live` (an
//! agent of a live run), `cli` (the aimd-cli command line as a console script). What they
//! share, below them: `errors` (exception hierarchy, panic guard), `args` (scalar
//! arguments with messages that name them), `arrays` (numpy in and out), `custom`
//! (costs written in Python), `options` (the dict options, read through the core's serde
//! types), `config` (the keyword arguments that make a run's settings), `timeseries`
//! (the recorded metrics as numpy columns), `signals` and `progress` (Ctrl-C, progress
//! bars and callbacks during a run), `pickle` (what the classes' pickling shares; each class
//! pickles itself, and `unpickle` restores any of them).

mod agents;
mod args;
mod arrays;
mod cli;
mod config;
mod custom;
mod engine;
mod errors;
mod events;
mod live;
mod optimum;
mod options;
mod pickle;
mod progress;
mod resource;
mod result;
mod run;
mod scenario;
mod signals;
mod simulate;
mod sweep;
mod timeseries;
mod tracking;
mod unpickle;

use pyo3::prelude::*;

/// The compiled core of the `aimd` package.
#[pymodule]
fn _aimd(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    m.add_class::<resource::PyResource>()?;
    m.add_class::<agents::PyAgents>()?;
    m.add_class::<scenario::PyScenario>()?;
    m.add_class::<run::PyRun>()?;
    m.add_class::<optimum::PyOptimum>()?;
    m.add_class::<result::PyTrace>()?;
    m.add_class::<result::PySimulationResult>()?;
    m.add_class::<engine::PyEngine>()?;
    m.add_class::<sweep::PySweepResult>()?;
    m.add_class::<events::PyEventPrediction>()?;
    m.add_class::<live::PyLiveAgent>()?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep, m)?)?;
    m.add_function(wrap_pyfunction!(optimum::optimum, m)?)?;
    m.add_function(wrap_pyfunction!(events::predict_events, m)?)?;
    m.add_function(wrap_pyfunction!(scenario::example_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(errors::_panic_for_tests, m)?)?;
    m.add_function(wrap_pyfunction!(unpickle::_unpickle, m)?)?;
    m.add_function(wrap_pyfunction!(cli::_cli_main, m)?)?;
    m.add("TIMESERIES_COLUMNS", aimd_core::TIMESERIES_COLUMNS.to_vec())?;
    m.add("CAPACITY_COLUMNS", aimd_core::CAPACITY_COLUMNS.to_vec())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
