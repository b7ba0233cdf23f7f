//! Progress bar and Ctrl-C handling, as an [`Observer`] of the run.

use aimd_core::Observer;
use indicatif::{HumanCount, ProgressBar, ProgressDrawTarget, ProgressState, ProgressStyle};
use std::io::IsTerminal;
use std::ops::ControlFlow;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Set by the Ctrl-C handler; every observer stops its run at the next step boundary.
pub fn interrupt_flag() -> Arc<AtomicBool> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    FLAG.get_or_init(|| Arc::new(AtomicBool::new(false))).clone()
}

/// Installs the Ctrl-C handler: the first press asks the run to stop at a step boundary
/// (results so far are written, marked incomplete); a second press exits at once with 130.
pub fn install_ctrlc() {
    let flag = interrupt_flag();
    let result = ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::SeqCst) {
            eprintln!("\naimd-cli: interrupted again, exiting without writing");
            std::process::exit(130);
        }
        eprintln!(
            "\naimd-cli: interrupted: stopping at the next step, writing what was computed (Ctrl-C again to quit now)"
        );
    });
    if let Err(e) = result {
        eprintln!("aimd-cli: warning: cannot install the Ctrl-C handler ({e}); Ctrl-C will not save partial results");
    }
}

/// Whether Ctrl-C was pressed.
pub fn interrupted() -> bool {
    interrupt_flag().load(Ordering::SeqCst)
}

/// Watches one run: checks the interrupt flag every step and, when enabled, shows a
/// progress bar on stderr once the run looks like it will take more than about a second.
/// The bar exists (hidden) from the first step so that its rate and ETA cover the whole run.
pub struct Progress {
    flag: Arc<AtomicBool>,
    label: String,
    enabled: bool,
    shown: bool,
    start: Instant,
    bar: Option<ProgressBar>,
}

impl Progress {
    /// `show`: whether a bar may be drawn at all (see [`Progress::allowed`]).
    pub fn new(label: &str, show: bool) -> Self {
        Self {
            flag: interrupt_flag(),
            label: label.to_string(),
            enabled: show,
            shown: false,
            start: Instant::now(),
            bar: None,
        }
    }

    /// Whether progress may be shown: not quiet and stderr is a terminal.
    pub fn allowed(quiet: bool) -> bool {
        !quiet && std::io::stderr().is_terminal()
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
    fn on_step(&mut self, step: u64, steps: u64) -> ControlFlow<()> {
        if self.flag.load(Ordering::Relaxed) {
            return ControlFlow::Break(());
        }
        if self.enabled && step % 16 == 0 {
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
