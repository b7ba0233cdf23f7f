//! Ctrl-C during a run: Python's signal handlers checked between steps while the engine
//! runs with the GIL released.

use aimd_core::Observer;
use pyo3::prelude::*;
use std::ops::ControlFlow;
use std::time::{Duration, Instant};

/// How often a run looks for pending signals (Ctrl-C).
const SIGNAL_INTERVAL: Duration = Duration::from_millis(50);

/// Most steps between two readings of the clock (see [`SignalCheck::due`]).
const MAX_SKIP: u32 = 1024;

/// Checks Python's signal handlers between steps, at most every [`SIGNAL_INTERVAL`]; a
/// handler that raises (`KeyboardInterrupt`) stops the run at the step boundary.
pub struct SignalCheck {
    /// When the handlers last ran (or the check started).
    last: Instant,
    /// When the clock was last read, the steps asked about since, and how many more to
    /// let pass before reading it again.
    read: Instant,
    since: u32,
    skip: u32,
    /// The exception a signal handler raised.
    pub err: Option<PyErr>,
}

impl SignalCheck {
    /// Starts the clock.
    pub fn new() -> Self {
        let now = Instant::now();
        Self {
            last: now,
            read: now,
            since: 0,
            skip: 0,
            err: None,
        }
    }

    /// Checks now if the interval has passed; `Break` when a handler raised.
    pub fn poll(&mut self) -> ControlFlow<()> {
        if self.due() {
            self.check()
        } else {
            ControlFlow::Continue(())
        }
    }

    /// Whether the interval has passed since the last check (and starts the next one).
    ///
    /// Reading the clock costs tens of nanoseconds, a few percent of a step of the paper's
    /// 60 agents, so it is read only every few steps: as many as take about a tenth of the
    /// interval at the pace of the steps since the last reading (at most [`MAX_SKIP`]), so a
    /// check comes at most about 5 ms late, and after every step when steps are slow.
    pub fn due(&mut self) -> bool {
        self.since += 1;
        if self.skip > 0 {
            self.skip -= 1;
            return false;
        }
        let now = Instant::now();
        let per_step = now.duration_since(self.read) / self.since;
        self.read = now;
        self.since = 0;
        let budget = SIGNAL_INTERVAL / 10;
        self.skip = if per_step.is_zero() {
            MAX_SKIP
        } else {
            u32::try_from(budget.as_nanos() / per_step.as_nanos()).map_or(MAX_SKIP, |s| s.min(MAX_SKIP))
        };
        if now.duration_since(self.last) < SIGNAL_INTERVAL {
            return false;
        }
        self.last = now;
        true
    }

    /// Runs Python's signal handlers now; `Break` when one raised.
    pub fn check(&mut self) -> ControlFlow<()> {
        match Python::attach(|py| py.check_signals()) {
            Ok(()) => ControlFlow::Continue(()),
            Err(e) => {
                self.err = Some(e);
                ControlFlow::Break(())
            }
        }
    }
}

impl Observer for SignalCheck {
    fn on_step(&mut self, _step: u64, _steps: u64) -> ControlFlow<()> {
        self.poll()
    }
    /// It only polls for an interruption: blocks of steps may run through.
    fn decides_every(&self) -> u64 {
        u64::MAX
    }
}
