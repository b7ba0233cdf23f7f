//! Progress on stderr (a bar on a terminal, plain lines in a log), as an [`Observer`] of a
//! run or a [`SweepMonitor`] of a sweep; either stops its run or sweep once a signal asks
//! to ([`crate::signals`]).

use crate::signals::interrupt_flag;
use aimd_core::{Observer, SweepMonitor};
use indicatif::{HumanCount, ProgressBar, ProgressDrawTarget, ProgressState, ProgressStyle};
use std::io::IsTerminal;
use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How progress is shown.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// Nothing (`--quiet`).
    Off,
    /// A bar redrawn in place: stderr is a terminal.
    Bar,
    /// A plain line every [`Mode::Lines`] seconds: stderr is a file or a pipe (batch logs).
    Lines(Duration),
}

/// Default seconds between two progress lines when stderr is not a terminal.
pub const LINE_INTERVAL_SECONDS: f64 = 5.0;

impl Mode {
    /// Off when quiet, a bar on a terminal, else lines every `AIMD_PROGRESS_INTERVAL`
    /// seconds (default [`LINE_INTERVAL_SECONDS`]).
    pub fn pick(quiet: bool) -> Self {
        if quiet {
            Mode::Off
        } else if std::io::stderr().is_terminal() {
            Mode::Bar
        } else {
            let secs = std::env::var("AIMD_PROGRESS_INTERVAL")
                .ok()
                .and_then(|v| v.trim().parse::<f64>().ok())
                .filter(|s| s.is_finite() && *s >= 0.0 && *s < 1e9)
                .unwrap_or(LINE_INTERVAL_SECONDS);
            Mode::Lines(Duration::from_secs_f64(secs))
        }
    }
}

/// `12.3 s`, `4 min 05 s`, `2 h 03 min`.
fn duration_text(secs: f64) -> String {
    let s = secs.max(0.0);
    if s < 60.0 {
        format!("{s:.1} s")
    } else if s < 3600.0 {
        format!("{} min {:02} s", (s / 60.0) as u64, (s % 60.0) as u64)
    } else {
        format!("{} h {:02} min", (s / 3600.0) as u64, ((s % 3600.0) / 60.0) as u64)
    }
}

/// One progress line: `what: 12000/30000 steps (40%), 2.1 s elapsed, ETA 3.2 s`.
fn line(what: &str, done: u64, total: u64, unit: &str, elapsed: f64) -> String {
    let pct = 100.0 * done as f64 / total.max(1) as f64;
    let eta = if done > 0 {
        duration_text(elapsed * (total - done.min(total)) as f64 / done as f64)
    } else {
        "?".into()
    };
    format!(
        "{what}: {done}/{total} {unit} ({pct:.0}%), {} elapsed, ETA {eta}",
        duration_text(elapsed)
    )
}

/// Watches one run: checks the interrupt flag every step and shows progress on stderr:
/// a bar once the run looks like it will take more than about a second, or plain lines.
/// The bar exists (hidden) from the first step so that its rate and ETA cover the whole run.
pub struct Progress {
    flag: Arc<AtomicBool>,
    label: String,
    mode: Mode,
    enabled: bool,
    shown: bool,
    start: Instant,
    last_line: Instant,
    bar: Option<ProgressBar>,
}

impl Progress {
    /// A run named `label`, shown as `mode` says.
    pub fn new(label: &str, mode: Mode) -> Self {
        Self {
            flag: interrupt_flag(),
            label: label.to_string(),
            mode,
            enabled: mode == Mode::Bar,
            shown: false,
            start: Instant::now(),
            last_line: Instant::now(),
            bar: None,
        }
    }

    fn make_bar(&self, steps: u64) -> ProgressBar {
        let bar = ProgressBar::with_draw_target(Some(steps), ProgressDrawTarget::hidden());
        let style = ProgressStyle::with_template(
            "{prefix:>12} [{elapsed_precise}] {wide_bar} {human_pos}/{human_len} steps  {rate}  ETA {eta}",
        )
        .map(|s| {
            s.with_key("rate", |state: &ProgressState, w: &mut dyn std::fmt::Write| {
                let _ = write!(w, "{} steps/s", HumanCount(state.per_sec() as u64));
            })
        })
        .unwrap_or_else(|_| ProgressStyle::default_bar());
        bar.set_style(style);
        bar.set_prefix(self.label.clone());
        bar
    }

    /// Removes the bar, if one was drawn.
    pub fn finish(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
    }
}

impl Observer for Progress {
    /// It stops a run only on an interruption (Ctrl-C), polled.
    fn decides_every(&self) -> u64 {
        u64::MAX
    }
    fn on_step(&mut self, step: u64, steps: u64) -> ControlFlow<()> {
        if self.flag.load(Ordering::Relaxed) {
            return ControlFlow::Break(());
        }
        if let Mode::Lines(every) = self.mode {
            if step.is_multiple_of(16) && self.last_line.elapsed() >= every {
                self.last_line = Instant::now();
                let what = format!("run {}", self.label);
                eprintln!(
                    "{}",
                    line(&what, step, steps, "steps", self.start.elapsed().as_secs_f64())
                );
            }
            return ControlFlow::Continue(());
        }
        if self.enabled && step.is_multiple_of(16) {
            if self.bar.is_none() {
                self.bar = Some(self.make_bar(steps));
            }
            if let Some(bar) = &self.bar {
                bar.set_position(step);
                if !self.shown {
                    // Draw once half a second has passed and at least as much remains.
                    let elapsed = self.start.elapsed();
                    if elapsed > Duration::from_millis(500) {
                        let remaining = elapsed.as_secs_f64() * (steps - step) as f64 / step.max(1) as f64;
                        if remaining > 0.5 {
                            bar.set_draw_target(ProgressDrawTarget::stderr());
                            self.shown = true;
                        } else {
                            self.enabled = false;
                        }
                    }
                }
            }
        }
        ControlFlow::Continue(())
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.finish();
    }
}

/// Watches a sweep: counts finished runs (a bar, or a line every few seconds) and stops it
/// on Ctrl-C. Locks only once per finished run, never inside a step.
pub struct SweepProgress {
    flag: Arc<AtomicBool>,
    mode: Mode,
    start: Instant,
    bar: Option<ProgressBar>,
    last_line: Mutex<Instant>,
}

impl SweepProgress {
    /// A sweep of `total` runs.
    pub fn new(total: usize, mode: Mode) -> Self {
        let bar = (mode == Mode::Bar).then(|| {
            let bar = ProgressBar::new(total as u64);
            let style = ProgressStyle::with_template(
                "{prefix:>12} [{elapsed_precise}] {wide_bar} {human_pos}/{human_len} runs  ETA {eta}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar());
            bar.set_style(style);
            bar.set_prefix("sweep");
            bar
        });
        Self {
            flag: interrupt_flag(),
            mode,
            start: Instant::now(),
            bar,
            last_line: Mutex::new(Instant::now()),
        }
    }

    /// Removes the bar, if one was drawn.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

impl SweepMonitor for SweepProgress {
    fn run_finished(&self, done: usize, total: usize) {
        if let Some(bar) = &self.bar {
            bar.set_position(done as u64);
        }
        if let Mode::Lines(every) = self.mode {
            let Ok(mut last) = self.last_line.lock() else { return };
            if last.elapsed() >= every || done == total {
                *last = Instant::now();
                let elapsed = self.start.elapsed().as_secs_f64();
                eprintln!("{}", line("sweep", done as u64, total as u64, "runs", elapsed));
            }
        }
    }

    fn stop(&self) -> bool {
        self.flag.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_lines_say_how_far_and_how_long() {
        assert_eq!(
            line("run a", 12_000, 30_000, "steps", 2.0),
            "run a: 12000/30000 steps (40%), 2.0 s elapsed, ETA 3.0 s"
        );
        assert_eq!(
            line("sweep", 0, 10, "runs", 0.0),
            "sweep: 0/10 runs (0%), 0.0 s elapsed, ETA ?"
        );
        assert_eq!(duration_text(125.0), "2 min 05 s");
        assert_eq!(duration_text(7380.0), "2 h 03 min");
    }
}
