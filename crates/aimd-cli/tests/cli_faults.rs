//! Faults while a run writes its results: signals (SIGINT, SIGTERM, SIGHUP, SIGKILL), a rerun
//! into the same directory, a full and a read-only file system. The promise checked
//! throughout: a results directory never mixes two runs (`summary.json` describes exactly
//! the files beside it; a directory without one holds no complete result), leftover
//! `.aimd-*.tmp` files are removed by the next run, and the exit status says what happened.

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

fn inode(path: &Path) -> Option<u64> {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata(path).ok().map(|m| m.ino())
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
/// table is there and of the run it describes (its agents, its last step, its traces);
/// without one, nothing claims to be complete. Returns whether a summary was there.
fn assert_consistent(dir: &Path) -> bool {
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
    assert!(
        temporaries(dir).is_empty(),
        "temporary files beside a summary: {:?}",
        temporaries(dir)
    );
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

/// A complete run, then a rerun into the same directory killed (SIGKILL) as soon as it
/// starts replacing the files: the old summary never stands beside new tables, and the next
/// run removes the temporary files the killed one left.
#[test]
fn a_rerun_killed_while_writing_never_leaves_a_mixed_directory() {
    let work = tempfile::tempdir().unwrap();
    let out = work.path().join("out");
    let dir = out.join("det");
    cli()
        .args(["run", "-q"])
        .arg(small(work.path()))
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    assert!(assert_consistent(&dir));
    let old = inode(&dir.join("agents.csv"));
    let child = spawn(&heavy(work.path()), &out);
    until(
        || !dir.join("summary.json").exists() || inode(&dir.join("agents.csv")) != old,
        "the rerun to start writing",
    );
    signal(&child, "KILL");
    let (status, _) = wait(child);
    assert_eq!(status.code(), None, "killed");
    assert!(
        !assert_consistent(&dir),
        "a summary survived the kill of the run replacing it"
    );
    // A fake leftover too: whatever its origin, the next run into the directory removes it.
    std::fs::write(dir.join(".aimd-leftover.tmp"), "x").unwrap();
    cli()
        .args(["run", "-q"])
        .arg(small(work.path()))
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    assert!(assert_consistent(&dir));
    assert!(temporaries(&dir).is_empty(), "{:?}", temporaries(&dir));
    assert_eq!(summary(&dir)["agents"], 30);
}

/// A second signal while the results are being written exits at once (128 + the signal)
/// without finishing them; the directory is then left without a summary, or (when the
/// write had finished) with a complete one.
#[test]
fn a_second_signal_while_writing_exits_at_once_and_leaves_no_mixed_directory() {
    let work = tempfile::tempdir().unwrap();
    let out = work.path().join("out");
    let dir = out.join("det");
    cli()
        .args(["run", "-q"])
        .arg(small(work.path()))
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let child = spawn(&heavy(work.path()), &out);
    until(|| !dir.join("summary.json").exists(), "the rerun to start writing");
    signal(&child, "TERM");
    std::thread::sleep(Duration::from_millis(20));
    signal(&child, "TERM");
    let (status, err) = wait(child);
    assert_eq!(status.code(), Some(143), "{err}");
    if assert_consistent(&dir) {
        assert_eq!(summary(&dir)["agents"], 60, "the old run's summary is back");
    }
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
/// error, no summary beside the remains, no temporary file left. Needs root to mount;
/// skipped with a message otherwise.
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
    cli()
        .args(["run", "-q"])
        .arg(small(work.path()))
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    assert!(assert_consistent(&dir));
    let a = cli()
        .args(["run", "-q"])
        .arg(heavy(work.path()))
        .arg("--out")
        .arg(&out)
        .assert()
        .code(1);
    let err = String::from_utf8_lossy(&a.get_output().stderr).to_string();
    assert!(
        err.contains("cannot write the results of run \"det\"") && err.contains("No space left on device"),
        "{err}"
    );
    assert!(!assert_consistent(&dir), "the old summary stands beside a failed rerun");
    assert!(temporaries(&dir).is_empty(), "{:?}", temporaries(&dir));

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
