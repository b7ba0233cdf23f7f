//! Faults while a run writes its results: signals (SIGINT, SIGTERM, SIGHUP, a second one of
//! them, the other signals that end a process, SIGKILL), a rerun into the same directory, a
//! full and a read-only file system, a file-size limit. The promise checked throughout: a
//! results directory never mixes two runs (`summary.json` describes exactly the files beside
//! it; a directory without one holds no complete result), a write that fails or is cut short
//! leaves the earlier complete results as they were, no `.aimd-*.tmp` file stays behind
//! (except after SIGKILL: the next run removes it), and the exit status says what happened.

#![cfg(unix)]

mod cli_common;

use cli_common::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The paper's three resources with `count` tourist agents and `defaults` (one run, `det`).
fn scenario(dir: &Path, file: &str, count: usize, defaults: &str) -> PathBuf {
    let text = format!(
        "[[resources]]\nname = \"RAM\"\ncapacity = 32\nalpha = 0.025\nbeta = 0.7\ngamma_norm = 0.011111111111111112\n\
         [[resources]]\nname = \"CPU\"\ncapacity = 20\nalpha = 0.02\nbeta = 0.85\ngamma_norm = 0.011111111111111112\n\
         [[resources]]\nname = \"disk\"\ncapacity = 25\nalpha = 0.0225\nbeta = 0.75\ngamma_norm = 0.011111111111111112\n\
         [agents]\ntourist = {{ count = {count}, seed = 1 }}\n\
         [defaults]\noptimum = false\n{defaults}\n\
         [[runs]]\nname = \"det\"\n"
    );
    let path = dir.join(file);
    std::fs::write(&path, text).unwrap();
    path
}

/// A complete run that is quick to make: 30 agents, 20 steps, agent 0 traced.
fn small(dir: &Path) -> PathBuf {
    scenario(dir, "small.toml", 30, "steps = 20\nrecord_every = 5\ntrace = [0]")
}

/// A run whose tables take a while to write (about 40 MB of traces): 60 agents, every one
/// traced over 3000 steps.
fn heavy(dir: &Path) -> PathBuf {
    let all: Vec<String> = (0..60).map(|i| i.to_string()).collect();
    scenario(
        dir,
        "heavy.toml",
        60,
        &format!("steps = 3000\nrecord_every = 100\ntrace = [{}]", all.join(", ")),
    )
}

/// A run that goes on until it is stopped: 60 agents, a billion steps, sparse records.
fn endless(dir: &Path) -> PathBuf {
    scenario(dir, "endless.toml", 60, "steps = 1000000000\nrecord_every = 1000000")
}

fn spawn(scenario: &Path, out: &Path) -> Child {
    Command::new(bin())
        .args(["run", "-q"])
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([&format!("-{sig}"), &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{sig} failed");
}

/// Waits for `child` (at most 60 s) and returns its status and stderr.
fn wait(mut child: Child) -> (ExitStatus, String) {
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("aimd-cli did not exit within 60 s");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        std::io::Read::read_to_string(&mut e, &mut err).unwrap();
    }
    (status, err)
}

/// Polls `what` every millisecond for at most 60 s.
fn until(mut what: impl FnMut() -> bool, why: &str) {
    let start = Instant::now();
    while !what() {
        assert!(start.elapsed() < Duration::from_secs(60), "timed out waiting for {why}");
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn temporaries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().to_string())
                .filter(|n| n.starts_with(".aimd-") && n.ends_with(".tmp"))
                .collect()
        })
        .unwrap_or_default()
}

/// The directory integrity promise for one run's directory: with a `summary.json`, every
/// table is there and of the run it describes (its agents, its last step, its traces), and
/// no temporary file is beside them; without one, nothing claims to be complete. Returns
/// whether a summary was there.
fn assert_consistent(dir: &Path) -> bool {
    let summarised = assert_tables_consistent(dir);
    assert!(
        !summarised || temporaries(dir).is_empty(),
        "temporary files beside a summary: {:?}",
        temporaries(dir)
    );
    summarised
}

/// [`assert_consistent`] but for temporary files (which only SIGKILL leaves).
fn assert_tables_consistent(dir: &Path) -> bool {
    if !dir.join("summary.json").exists() {
        return false;
    }
    let s = summary(dir);
    let n = s["agents"].as_u64().unwrap() as usize;
    let m = s["resources"].as_array().unwrap().len();
    let agents = Csv::read(&dir.join("agents.csv"));
    assert_eq!(
        agents.rows.len(),
        n * m,
        "agents.csv is not of the run summary.json describes"
    );
    let t = Csv::read(&dir.join("timeseries.csv"));
    assert_eq!(
        t.s(t.rows.len() - 1, "step"),
        s["steps"].as_u64().unwrap().to_string(),
        "timeseries.csv is not of the run summary.json describes"
    );
    let traced = s["config"]["trace"].as_array().unwrap().len();
    let traces = dir.join("traces.csv");
    assert_eq!(
        traces.exists(),
        traced > 0,
        "traces.csv beside a summary that says otherwise"
    );
    if traced > 0 {
        let tr = Csv::read(&traces);
        let steps = s["steps"].as_u64().unwrap() as usize;
        assert_eq!(tr.rows.len(), traced * (steps + 1) * m, "traces.csv is not of this run");
    }
    true
}

/// SIGTERM (and SIGHUP) are handled like SIGINT: the run stops at a step boundary, what was
/// computed is written with `"complete": false`, and the exit status is 128 + the signal.
#[test]
fn sigterm_and_sighup_write_partial_results_like_sigint() {
    let work = tempfile::tempdir().unwrap();
    let s = endless(work.path());
    for (sig, code) in [("TERM", 143), ("HUP", 129), ("INT", 130)] {
        let out = work.path().join(format!("out-{sig}"));
        let child = spawn(&s, &out);
        // The directory is made after the handler is installed, just before the run starts.
        until(|| out.join("det").is_dir(), "the run to start");
        std::thread::sleep(Duration::from_millis(200));
        signal(&child, sig);
        let (status, err) = wait(child);
        assert_eq!(status.code(), Some(code), "SIG{sig}: {err}");
        assert!(err.contains(&format!("SIG{sig}")), "{err}");
        let dir = out.join("det");
        assert!(assert_consistent(&dir), "SIG{sig}: no summary.json");
        let sum = summary(&dir);
        assert_eq!(sum["complete"], false);
        let steps = sum["steps"].as_u64().unwrap();
        assert!((1..1_000_000_000).contains(&steps), "{steps}");
        assert_clean_outputs(&out);
    }
}

/// A complete run, then a rerun into the same directory killed (SIGKILL, which nothing can
/// catch) while it writes: the earlier results are as they were, beside the temporary file
/// the killed run left, which the next run into the directory removes.
#[test]
fn a_rerun_killed_while_writing_leaves_the_earlier_results_and_its_temporary_file() {
    let work = tempfile::tempdir().unwrap();
    let out = work.path().join("out");
    let dir = out.join("det");
    earlier_results(work.path(), &out);
    let child = spawn(&heavy(work.path()), &out);
    until(|| !temporaries(&dir).is_empty(), "the rerun to start writing");
    signal(&child, "KILL");
    let (status, _) = wait(child);
    assert_eq!(status.code(), None, "killed");
    assert!(assert_tables_consistent(&dir), "the earlier results are gone");
    assert_eq!(summary(&dir)["agents"], 30, "not the earlier results");
    assert!(
        !temporaries(&dir).is_empty(),
        "SIGKILL left no temporary file to remove"
    );
    // A fake leftover too: whatever its origin, the next run into the directory removes it.
    std::fs::write(dir.join(".aimd-leftover.tmp"), "x").unwrap();
    cli()
        .args(["run", "-q"])
        .arg(heavy(work.path()))
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    assert!(assert_consistent(&dir));
    assert!(temporaries(&dir).is_empty(), "{:?}", temporaries(&dir));
    assert_eq!(summary(&dir)["agents"], 60);
}

/// A complete run of 30 agents into `out` (its directory `out/det`): the earlier results a
/// fault must leave as they were.
fn earlier_results(work: &Path, out: &Path) {
    cli()
        .args(["run", "-q"])
        .arg(small(work))
        .arg("--out")
        .arg(out)
        .assert()
        .success();
    assert!(assert_consistent(&out.join("det")));
}

/// The earlier results of [`earlier_results`] are in `dir`, whole, and nothing else is.
#[track_caller]
fn assert_earlier_results(dir: &Path, what: &str) {
    assert!(assert_consistent(dir), "{what}: the earlier results are gone");
    assert_eq!(summary(dir)["agents"], 30, "{what}: not the earlier results");
    assert!(temporaries(dir).is_empty(), "{what}: {:?}", temporaries(dir));
}

/// A second signal while the results are being written exits at once (128 + the signal)
/// without finishing them, and leaves neither a temporary file nor a changed directory: the
/// earlier results are as they were (the new ones had not begun to replace them).
#[test]
fn a_second_signal_while_writing_exits_at_once_and_leaves_the_earlier_results() {
    let work = tempfile::tempdir().unwrap();
    let out = work.path().join("out");
    let dir = out.join("det");
    earlier_results(work.path(), &out);
    let child = spawn(&heavy(work.path()), &out);
    until(|| !temporaries(&dir).is_empty(), "the rerun to start writing");
    signal(&child, "TERM");
    std::thread::sleep(Duration::from_millis(20));
    signal(&child, "TERM");
    let (status, err) = wait(child);
    assert_eq!(status.code(), Some(143), "{err}");
    assert!(err.contains("SIGTERM received again, exiting without writing"), "{err}");
    assert_earlier_results(&dir, "SIGTERM twice");
}

/// A run of 200,000 agents that goes on until it is stopped: its final state (44 MB of
/// `agents.csv`) takes a second or so to write, time to send a second signal meanwhile.
fn large_endless(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(endless(dir)).unwrap();
    let path = dir.join("large.toml");
    std::fs::write(&path, text.replace("count = 60", "count = 200000")).unwrap();
    path
}

/// `aimd-cli run` (not quiet) with its stderr read line by line as it comes.
struct Watched {
    child: Child,
    lines: std::sync::mpsc::Receiver<String>,
    seen: String,
}

impl Watched {
    fn spawn(scenario: &Path, out: &Path) -> Self {
        let mut child = Command::new(bin())
            .arg("run")
            .arg(scenario)
            .arg("--out")
            .arg(out)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = child.stderr.take().unwrap();
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in std::io::BufRead::lines(std::io::BufReader::new(stderr)) {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Self {
            child,
            lines,
            seen: String::new(),
        }
    }

    /// Waits (at most 60 s) for a line of stderr containing `text`.
    fn until_said(&mut self, text: &str) {
        let start = Instant::now();
        while !self.seen.contains(text) {
            let left = Duration::from_secs(60).saturating_sub(start.elapsed());
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    self.seen.push_str(&line);
                    self.seen.push('\n');
                }
                Err(_) => panic!("aimd-cli never said {text:?}; it said:\n{}", self.seen),
            }
        }
    }

    /// Waits (at most 60 s) for the exit; returns the status and everything said on stderr.
    fn wait(self) -> (ExitStatus, String) {
        let Watched { child, lines, mut seen } = self;
        let (status, _) = wait(child);
        // The reader ends with the stderr it reads.
        while let Ok(line) = lines.recv_timeout(Duration::from_secs(5)) {
            seen.push_str(&line);
            seen.push('\n');
        }
        (status, seen)
    }
}

/// A signal during the run and a second one while the partial results are being written
/// (every pair of SIGINT, SIGTERM and SIGHUP): the exit status is the second's, and neither a
/// temporary file nor a change to the earlier results stays behind.
#[test]
fn a_signal_then_another_during_the_partial_write_leave_no_temporary_file() {
    let work = tempfile::tempdir().unwrap();
    let scenario = large_endless(work.path());
    for (first, second, code) in [("INT", "TERM", 143), ("TERM", "HUP", 129), ("HUP", "INT", 130)] {
        let out = work.path().join(format!("out-{first}-{second}"));
        let dir = out.join("det");
        earlier_results(work.path(), &out);
        let mut run = Watched::spawn(&scenario, &out);
        // Said once the handler is installed, just before the run starts.
        run.until_said("run(s) ->");
        std::thread::sleep(Duration::from_millis(300));
        signal(&run.child, first);
        run.until_said("stopping at the next step");
        until(|| !temporaries(&dir).is_empty(), "the partial results to be written");
        signal(&run.child, second);
        let (status, err) = run.wait();
        assert_eq!(status.code(), Some(code), "SIG{first} then SIG{second}: {err}");
        assert!(err.contains("received again, exiting without writing"), "{err}");
        assert_earlier_results(&dir, &format!("SIG{first} then SIG{second}"));
        assert_clean_outputs(&out);
    }
}

/// The other signals that end a process (here SIGUSR1 and SIGALRM, while the results are
/// written) still end it as they would, but only once the temporary files are removed.
#[test]
fn other_ending_signals_remove_the_temporary_files_first() {
    use std::os::unix::process::ExitStatusExt;
    let work = tempfile::tempdir().unwrap();
    for (sig, number) in [("USR1", 10), ("ALRM", 14)] {
        let out = work.path().join(format!("out-{sig}"));
        let dir = out.join("det");
        earlier_results(work.path(), &out);
        let child = spawn(&heavy(work.path()), &out);
        until(|| !temporaries(&dir).is_empty(), "the rerun to start writing");
        signal(&child, sig);
        let (status, err) = wait(child);
        assert_eq!(status.signal(), Some(number), "SIG{sig}: {status:?} {err}");
        assert_earlier_results(&dir, &format!("SIG{sig}"));
    }
}

/// `command` run under a file-size limit of `bytes` (RLIMIT_FSIZE, set in the child by
/// util-linux's `prlimit`, as `ulimit -f` sets it in a shell).
fn limited(bytes: u64) -> Command {
    let mut c = Command::new("prlimit");
    c.arg(format!("--fsize={bytes}")).arg("--").arg(bin());
    c
}

/// Under a file-size limit a write fails like one to a full disk: exit status 1, a message
/// naming the file and the limit, no temporary file, the earlier results as they were (and
/// in a fresh directory, nothing). Not the signal SIGXFSZ, which ends a process unannounced.
#[test]
fn a_file_size_limit_is_an_error_that_names_the_file_and_the_limit() {
    let work = tempfile::tempdir().unwrap();
    let out = work.path().join("out");
    earlier_results(work.path(), &out);
    let heavy = heavy(work.path());
    for target in [&out, &work.path().join("fresh")] {
        let o = limited(200_000)
            .args(["run", "-q"])
            .arg(&heavy)
            .arg("--out")
            .arg(target)
            .output()
            .expect("prlimit (util-linux) runs the command under a file-size limit");
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert_eq!(
            o.status.code(),
            Some(1),
            "into {}: {:?} {err}",
            target.display(),
            o.status
        );
        let file = target.join("det").join("traces.csv");
        assert!(
            err.contains(&format!(
                "error: cannot write the results of run \"det\": {}: File too large (os error 27): the file size \
                 limit (RLIMIT_FSIZE, set by `ulimit -f`) of 200000 bytes is reached",
                file.display()
            )),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
        if *target == out {
            assert_earlier_results(&out.join("det"), "a file-size limit");
        } else {
            let left: Vec<_> = std::fs::read_dir(target.join("det")).unwrap().collect();
            assert!(left.is_empty(), "a fresh directory holds {left:?}");
        }
    }
    // A sweep's table the same.
    let sweep = work.path().join("sweep.toml");
    let text = std::fs::read_to_string(work.path().join("small.toml")).unwrap();
    let text = text.replace("[[runs]]\nname = \"det\"\n", "[sweep]\nseeds = 200\n");
    std::fs::write(
        &sweep,
        text.replace(
            "steps = 20\nrecord_every = 5\ntrace = [0]",
            "steps = 300\nrecord_every = 1",
        ),
    )
    .unwrap();
    let dir = work.path().join("sweep");
    let o = limited(200_000)
        .args(["run", "-q"])
        .arg(&sweep)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!(
            "cannot write the sweep: {}: File too large (os error 27): the file size limit",
            dir.join("sweep.csv").display()
        )),
        "{err}"
    );
    let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    assert!(left.is_empty(), "{left:?}");
}

/// Removes the mount when the test ends, also when it fails.
struct Mount(PathBuf);

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}

/// A full file system (a 1 MiB tmpfs) and then a read-only one: exit status 1 with a clear
/// error naming the file, the earlier results as they were, no temporary file left. Needs
/// root to mount; skipped with a message otherwise.
#[test]
fn a_full_or_read_only_file_system_fails_with_exit_1_and_no_mixed_directory() {
    if !is_root() {
        eprintln!("SKIPPED: mounting a small tmpfs needs root (the full-disk case is not tested)");
        return;
    }
    let work = tempfile::tempdir().unwrap();
    let mnt = work.path().join("mnt");
    std::fs::create_dir(&mnt).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=1m", "tmpfs"])
        .arg(&mnt)
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("SKIPPED: cannot mount a tmpfs here (no CAP_SYS_ADMIN?); the full-disk case is not tested");
        return;
    }
    let _guard = Mount(mnt.clone());
    let out = mnt.join("out");
    let dir = out.join("det");
    earlier_results(work.path(), &out);
    let a = cli()
        .args(["run", "-q"])
        .arg(heavy(work.path()))
        .arg("--out")
        .arg(&out)
        .assert()
        .code(1);
    let err = String::from_utf8_lossy(&a.get_output().stderr).to_string();
    assert!(
        err.contains(&format!(
            "cannot write the results of run \"det\": {}: No space left on device",
            dir.join("traces.csv").display()
        )),
        "{err}"
    );
    assert_earlier_results(&dir, "a full file system");

    // The same file system read-only: into the existing directory, and into a new one.
    let ro = Command::new("mount")
        .args(["-o", "remount,ro"])
        .arg(&mnt)
        .status()
        .unwrap();
    assert!(ro.success());
    for target in [out.clone(), mnt.join("fresh")] {
        let a = cli()
            .args(["run", "-q"])
            .arg(small(work.path()))
            .arg("--out")
            .arg(&target)
            .assert()
            .code(1);
        let err = String::from_utf8_lossy(&a.get_output().stderr).to_string();
        assert!(err.contains("Read-only file system"), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}
