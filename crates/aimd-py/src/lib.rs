//! Python bindings of the aimd engine: the extension module `aimd._aimd`, re-exported by
//! the pure-Python package `aimd` (see `docs/python.md`).
//!
//! One job per file: [`errors`] (exception hierarchy, panic guard), [`args`] (scalar
//! arguments with messages that name them), [`arrays`] (numpy in and out), [`scenario`] (resources, agents, scenarios, runs), [`custom`] (costs written
//! in Python), [`simulate`] (whole runs and their results), [`sweep`] (many runs in parallel), [`engine`] (stepping by hand),
//! [`optimum`] (the reference optimum), [`events`] (the event-rate law), [`live`] (an agent of a live run), [`options`] (the
//! dict options, read through the core's serde types), [`pickle`] (pickling), [`progress`]
//! (progress bars and callbacks during a run), [`cli`] (the aimd-cli command line as a
//! console script).

mod args;
mod arrays;
mod cli;
mod custom;
mod engine;
mod errors;
mod events;
mod live;
mod optimum;
mod options;
mod pickle;
mod progress;
mod scenario;
mod simulate;
mod sweep;

use pyo3::prelude::*;

/// The compiled core of the `aimd` package.
#[pymodule]
fn _aimd(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    m.add_class::<scenario::PyResource>()?;
    m.add_class::<scenario::PyAgents>()?;
    m.add_class::<scenario::PyScenario>()?;
    m.add_class::<scenario::PyRun>()?;
    m.add_class::<optimum::PyOptimum>()?;
    m.add_class::<simulate::PyTrace>()?;
    m.add_class::<simulate::PyResult_>()?;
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
    m.add_function(wrap_pyfunction!(pickle::_unpickle, m)?)?;
    m.add_function(wrap_pyfunction!(cli::_cli_main, m)?)?;
    m.add("TIMESERIES_COLUMNS", aimd_core::TIMESERIES_COLUMNS.to_vec())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
