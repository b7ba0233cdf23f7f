//! The handling of signals: SIGINT (Ctrl-C), SIGTERM and SIGHUP stop a run at a step
//! boundary, a second one or an ending signal removes the temporary files being written,
//! and a write beyond the file-size limit is an error instead of SIGXFSZ.

#[cfg(unix)]
use signal_hook::consts::{SIGALRM, SIGHUP, SIGINT, SIGQUIT, SIGTERM, SIGUSR1, SIGUSR2, SIGXCPU, SIGXFSZ};
#[cfg(not(unix))]
const SIGINT: i32 = 2;
#[cfg(not(unix))]
const SIGHUP: i32 = 1;
#[cfg(not(unix))]
const SIGTERM: i32 = 15;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

/// Set by the signal handler; every observer stops its run at the next step boundary.
pub fn interrupt_flag() -> Arc<AtomicBool> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    FLAG.get_or_init(|| Arc::new(AtomicBool::new(false))).clone()
}

/// The first signal received (0: none yet).
static SIGNAL: AtomicI32 = AtomicI32::new(0);

/// Who the signal messages name: `aimd-cli`, or `aimd-mpi: rank R of N` in a sharded job.
static PROGRAM: std::sync::OnceLock<String> = std::sync::OnceLock::new();

/// Names the program in the signal messages (once per process, before the handler runs).
pub(crate) fn set_program(name: String) {
    let _ = PROGRAM.set(name);
}

fn program() -> &'static str {
    PROGRAM.get().map_or("aimd-cli", String::as_str)
}

/// The signals that stop a run: SIGINT (Ctrl-C), SIGTERM (`kill`, a batch system's time
/// limit) and SIGHUP (the terminal went away).
#[cfg(unix)]
const STOP_SIGNALS: [i32; 3] = [SIGINT, SIGTERM, SIGHUP];

/// The other signals that end a process unless handled (SIGQUIT, SIGUSR1, SIGUSR2, SIGALRM,
/// and SIGXCPU, a CPU-time limit): they still do, as they would (a core dump for SIGQUIT,
/// where enabled), once the temporary files being written are removed.
#[cfg(unix)]
const ENDING_SIGNALS: [i32; 5] = [SIGQUIT, SIGUSR1, SIGUSR2, SIGALRM, SIGXCPU];

/// The name of a stop signal, for messages.
fn signal_name(signal: i32) -> &'static str {
    match signal {
        SIGINT => "SIGINT (Ctrl-C)",
        SIGTERM => "SIGTERM",
        SIGHUP => "SIGHUP",
        _ => "a signal",
    }
}

/// Makes a write beyond the file-size limit (RLIMIT_FSIZE, `ulimit -f`) an error (EFBIG)
/// that names the file and the limit, instead of the signal SIGXFSZ, which ends a process
/// without a word and leaves its temporary file. Once per process.
pub fn catch_file_size_signal() {
    #[cfg(unix)]
    {
        static ONCE: std::sync::Once = std::sync::Once::new();
        ONCE.call_once(|| {
            // A handler rather than SIG_IGN (which needs unsafe code): either way the write fails.
            if let Err(e) = signal_hook::flag::register(SIGXFSZ, Arc::new(AtomicBool::new(false))) {
                eprintln!(
                    "{}: warning: cannot catch SIGXFSZ ({e}); a write beyond the file-size limit will end the \
                     process",
                    program()
                );
            }
        });
    }
}

/// Installs the handler of SIGINT, SIGTERM and SIGHUP (all handled alike): the first asks
/// the run to stop at a step boundary (results so far are written, marked incomplete, and
/// the exit status is 128 + the signal's number: 130 for SIGINT, 143 for SIGTERM); a second
/// removes the temporary files being written and exits at once with its status, without
/// writing (the earlier results are then as they were, unless the new ones had begun to
/// replace them: then the directory has no `summary.json`). The signals of
/// [`ENDING_SIGNALS`] remove the temporary files too, then end the process as they would.
pub fn install_signal_handler() {
    // Once per process: a second handler thread would see every signal as a second one.
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(install);
}

fn install() {
    #[cfg(unix)]
    {
        let flag = interrupt_flag();
        let handled = STOP_SIGNALS.iter().chain(&ENDING_SIGNALS);
        match signal_hook::iterator::Signals::new(handled) {
            Ok(mut signals) => {
                std::thread::spawn(move || {
                    for signal in signals.forever() {
                        if ENDING_SIGNALS.contains(&signal) {
                            end_as(signal);
                        }
                        let first = SIGNAL.compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst);
                        flag.store(true, Ordering::SeqCst);
                        match first {
                            Ok(_) => eprintln!(
                                "\n{}: {} received: stopping at the next step, writing what was computed \
                                 (again to quit at once)",
                                program(),
                                signal_name(signal)
                            ),
                            Err(_) => {
                                // Held until the process is gone: nothing is written after this.
                                let _held = crate::staged::remove_all();
                                eprintln!(
                                    "\n{}: {} received again, exiting without writing",
                                    program(),
                                    signal_name(signal)
                                );
                                std::process::exit(128 + signal);
                            }
                        }
                    }
                });
            }
            Err(e) => eprintln!(
                "{}: warning: cannot install the signal handler ({e}); Ctrl-C and SIGTERM will not save \
                 partial results",
                program()
            ),
        }
    }
}

/// Removes the temporary files being written and ends the process by `signal`'s default
/// action (its exit status, or 128 + its number should that action not end it).
#[cfg(unix)]
fn end_as(signal: i32) -> ! {
    let _held = crate::staged::remove_all();
    let _ = signal_hook::low_level::emulate_default_handler(signal);
    std::process::exit(128 + signal)
}

/// Whether a stop signal was received.
pub fn interrupted() -> bool {
    interrupt_flag().load(Ordering::SeqCst)
}

/// The exit status after a stop signal: 128 + its number (130 for SIGINT, 143 for SIGTERM).
pub fn interrupted_status() -> u8 {
    match SIGNAL.load(Ordering::SeqCst) {
        0 => 128 + SIGINT as u8,
        s => u8::try_from(128 + s).unwrap_or(130),
    }
}
