//! What `simulate` does between steps: look for Ctrl-C, move a progress bar
//! (`progress=True`: tqdm when it is installed, else a plain line on stderr) and call a
//! user callback every N steps (`callback=`, `callback_every=`).
//!
//! The engine runs with the GIL released; the observer attaches only when it has something
//! to do: at most every [`SIGNAL_INTERVAL`] for signals and the bar, and every N steps for
//! the callback, so a run without them costs one clock read per step.

use crate::args;
use crate::signals::SignalCheck;
use aimd_core::Observer;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::ops::ControlFlow;
use std::time::{Duration, Instant};

/// How often the plain progress line (without tqdm) is printed.
const LINE_INTERVAL: Duration = Duration::from_secs(1);

/// A progress display.
enum Bar {
    /// A `tqdm.tqdm` instance and the step it shows.
    Tqdm(Py<PyAny>, u64),
    /// A plain `step k/K (p%)` line on `sys.stderr`, printed at most every [`LINE_INTERVAL`].
    Line(Instant),
}

/// The observer of one `simulate` call.
pub struct RunObserver {
    signals: SignalCheck,
    bar: Option<Bar>,
    callback: Option<(Py<PyAny>, u64)>,
    /// The exception a callback raised.
    pub err: Option<PyErr>,
}

impl RunObserver {
    /// Reads `progress=`, `callback=` and `callback_every=` for a run of `steps` steps.
    pub fn new(
        py: Python<'_>,
        progress: Option<&Bound<'_, PyAny>>,
        callback: Option<&Bound<'_, PyAny>>,
        callback_every: Option<&Bound<'_, PyAny>>,
        steps: u64,
    ) -> PyResult<Self> {
        let show = match progress {
            Some(p) if !p.is_none() => args::flag(py, p, "progress")?,
            _ => false,
        };
        let bar = if show { Some(open_bar(py, steps)?) } else { None };
        let callback = match callback {
            Some(c) if !c.is_none() => {
                if !c.is_callable() {
                    return Err(args::wrong_type(py, "callback", c, "a callable f(step, steps)"));
                }
                let every = match callback_every {
                    Some(e) if !e.is_none() => args::u64_arg(py, e, "callback_every", 1)?,
                    _ => (steps / 100).max(1),
                };
                Some((c.clone().unbind(), every))
            }
            _ => {
                if let Some(e) = callback_every.filter(|e| !e.is_none()) {
                    return Err(args::wrong_type(
                        py,
                        "callback_every",
                        e,
                        "None unless callback= is given",
                    ));
                }
                None
            }
        };
        Ok(Self {
            signals: SignalCheck::new(),
            bar,
            callback,
            err: None,
        })
    }

    /// The exception a callback or a signal handler raised, if any.
    pub fn take_err(&mut self) -> Option<PyErr> {
        self.err.take().or_else(|| self.signals.err.take())
    }

    /// Shows the final step and closes the bar (after the run, with the GIL held).
    pub fn finish(&mut self, py: Python<'_>, step: u64, steps: u64) {
        match self.bar.take() {
            Some(Bar::Tqdm(bar, shown)) => {
                let bar = bar.bind(py);
                let _ = bar.call_method1("update", (step.saturating_sub(shown),));
                let _ = bar.call_method0("close");
            }
            Some(Bar::Line(_)) => print_line(py, step, steps, "\n"),
            None => {}
        }
    }

    /// Moves the bar to `step` (the interval has passed; the GIL is held).
    fn show(&mut self, py: Python<'_>, step: u64, steps: u64) {
        match &mut self.bar {
            Some(Bar::Tqdm(bar, shown)) => {
                let _ = bar.bind(py).call_method1("update", (step - *shown,));
                *shown = step;
            }
            Some(Bar::Line(last)) if last.elapsed() >= LINE_INTERVAL => {
                *last = Instant::now();
                print_line(py, step, steps, "\r");
            }
            _ => {}
        }
    }
}

/// A tqdm bar when tqdm is installed, else the plain line.
fn open_bar(py: Python<'_>, steps: u64) -> PyResult<Bar> {
    match py.import("tqdm") {
        Ok(tqdm) => {
            let kw = PyDict::new(py);
            kw.set_item("total", steps)?;
            kw.set_item("unit", "step")?;
            kw.set_item("unit_scale", true)?;
            kw.set_item("desc", "aimd")?;
            Ok(Bar::Tqdm(tqdm.call_method("tqdm", (), Some(&kw))?.unbind(), 0))
        }
        Err(_) => Ok(Bar::Line(Instant::now())),
    }
}

/// Writes `aimd: step k/K (p%)` to `sys.stderr`, ending in `end`.
fn print_line(py: Python<'_>, step: u64, steps: u64, end: &str) {
    let pct = if steps == 0 {
        100.0
    } else {
        100.0 * step as f64 / steps as f64
    };
    let text = format!("\raimd: step {step}/{steps} ({pct:.0}%){end}");
    if let Ok(err) = py.import("sys").and_then(|s| s.getattr("stderr")) {
        let _ = err.call_method1("write", (text,));
        let _ = err.call_method0("flush");
    }
}

impl Observer for RunObserver {
    /// The callback may stop the run at its steps (multiples of its `every`); signals are
    /// an interruption, polled.
    fn decides_every(&self) -> u64 {
        self.callback.as_ref().map_or(u64::MAX, |(_, every)| *every)
    }
    fn on_step(&mut self, step: u64, steps: u64) -> ControlFlow<()> {
        if let Some((f, every)) = &self.callback
            && step.is_multiple_of(*every)
        {
            let r = Python::attach(|py| -> PyResult<bool> {
                let out = f.bind(py).call1((step, steps))?;
                // `False` stops the run (the result has complete=False); anything else goes on.
                let stop = out.is_instance_of::<pyo3::types::PyBool>() && !out.extract::<bool>()?;
                Ok(!stop)
            });
            match r {
                Ok(true) => {}
                Ok(false) => return ControlFlow::Break(()),
                Err(e) => {
                    self.err = Some(e);
                    return ControlFlow::Break(());
                }
            }
        }
        if !self.signals.due() {
            return ControlFlow::Continue(());
        }
        if self.bar.is_some() {
            Python::attach(|py| self.show(py, step, steps));
        }
        self.signals.check()
    }
}
