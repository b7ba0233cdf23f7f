//! The hostile-input corpus (`tests/hostile/*.toml`, format in its README): every file gives
//! its expected exit status from `validate` and `run` alike, within a time limit, without a
//! panic, with a short message naming the key and nothing left on disk when it fails, and
//! NaN-free output when it succeeds.

mod cli_common;

use cli_common::*;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Longest stderr accepted: a message names a value by a short prefix, never echoes it.
const MAX_STDERR: usize = 4096;
/// No file may hang; the legal ones are a few hundred steps of a few agents.
const TIME_LIMIT: Duration = Duration::from_secs(120);

/// What a corpus file's header asks for.
#[derive(Debug)]
struct Expectation {
    code: i32,
    names: Vec<String>,
    commands: Vec<String>,
    args: Vec<String>,
    pending: Option<String>,
}

fn header(path: &Path) -> Expectation {
    // Lossy: one file of the corpus is deliberately not UTF-8 (its header is).
    let text = String::from_utf8_lossy(&std::fs::read(path).unwrap()).into_owned();
    let mut e = Expectation {
        code: -1,
        names: Vec::new(),
        commands: vec!["validate".into(), "run".into()],
        args: Vec::new(),
        pending: None,
    };
    for line in text.lines().take_while(|l| l.starts_with('#')) {
        let Some((key, value)) = line.trim_start_matches('#').trim().split_once(':') else {
            continue;
        };
        let value = value.trim();
        match key {
            "expect" => {
                e.code = value
                    .parse()
                    .unwrap_or_else(|_| panic!("{}: expect: {value}", path.display()))
            }
            "names" => e.names.push(value.to_string()),
            "commands" => e.commands = value.split(',').map(|c| c.trim().to_string()).collect(),
            "args" => e.args = value.split_whitespace().map(String::from).collect(),
            "pending" => e.pending = Some(value.to_string()),
            _ => {}
        }
    }
    assert!(e.code >= 0, "{}: no `# expect:` line", path.display());
    assert!(
        e.code == 0 || !e.names.is_empty(),
        "{}: a failing file must say which key its message names",
        path.display()
    );
    e
}

fn corpus() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(repo("tests/hostile"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    files
}

/// Every output file under `dir`: CSV cells are never NaN or infinite (an unknown value is
/// an empty cell), JSON files parse (serde_json cannot write NaN).
fn assert_finite_outputs(dir: &Path, what: &str) {
    let files = walk(dir);
    assert!(!files.is_empty(), "{what}: no output files");
    for file in files {
        let text = std::fs::read_to_string(&file).unwrap_or_default();
        match file.extension().and_then(|x| x.to_str()) {
            Some("csv") => {
                for cell in text.split([',', '\n']) {
                    let cell = cell.trim().trim_matches('"').to_ascii_lowercase();
                    assert!(
                        !matches!(cell.as_str(), "nan" | "inf" | "-inf" | "infinity" | "-infinity"),
                        "{what}: {} has a cell {cell}",
                        file.display()
                    );
                }
            }
            Some("json") => {
                serde_json::from_str::<serde_json::Value>(&text)
                    .unwrap_or_else(|e| panic!("{what}: {}: {e}", file.display()));
            }
            _ => {}
        }
    }
}

/// Every file and directory under `dir`.
fn walk_all(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk_all(&p));
        }
        out.push(p);
    }
    out
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

/// Runs `command` on one corpus file and returns what went wrong, if anything.
fn check(path: &Path, command: &str, e: &Expectation) -> Result<(), String> {
    let name = path.file_name().unwrap().to_string_lossy();
    let what = format!("{name} ({command})");
    // An empty working directory: whatever the command leaves behind is in it.
    let cwd = tempfile::tempdir().unwrap();
    let out = cwd.path().join("results");
    let mut cmd = cli();
    cmd.current_dir(cwd.path()).arg(command).arg(path).timeout(TIME_LIMIT);
    if command == "run" {
        cmd.arg("--out").arg(&out).arg("--quiet").args(&e.args);
    }
    let output = cmd.output().map_err(|err| format!("{what}: {err}"))?;
    let stderr = String::from_utf8_lossy(&output.stderr);
    let fail = |why: String| Err(format!("{what}: {why}\n    stderr: {}", stderr.trim_end()));
    if output.status.code() != Some(e.code) {
        return fail(format!("exit status {:?}, expected {}", output.status, e.code));
    }
    if stderr.contains("panicked") {
        return fail("panicked".into());
    }
    if stderr.len() > MAX_STDERR {
        return Err(format!("{what}: {} bytes on stderr", stderr.len()));
    }
    if let Some(key) = e.names.iter().find(|k| !stderr.contains(k.as_str())) {
        return fail(format!("the message does not name {key:?}"));
    }
    if e.code == 0 && command == "run" {
        let checked = std::panic::catch_unwind(|| assert_finite_outputs(&out, &what));
        if checked.is_err() {
            return Err(format!("{what}: non-finite output (see the panic above)"));
        }
    } else if e.code == 2 {
        // A rejected file leaves no output directory, no temporary file, nothing. (What a
        // run that fails later, exit 1, leaves is the fault tests' subject.)
        let left = walk_all(cwd.path());
        if !left.is_empty() {
            return fail(format!("left behind {left:?}"));
        }
    }
    Ok(())
}

#[test]
fn every_hostile_file_fails_cleanly_or_runs_clean() {
    let files = corpus();
    assert!(files.len() >= 130, "the corpus lost files: {files:?}");
    let mut pending = Vec::new();
    let mut failures = Vec::new();
    for path in &files {
        let e = header(path);
        if let Some(why) = &e.pending {
            pending.push(format!("{}: {why}", path.file_name().unwrap().to_string_lossy()));
            continue;
        }
        for command in &e.commands {
            if let Err(f) = check(path, command, &e) {
                failures.push(f);
            }
        }
    }
    if !pending.is_empty() {
        eprintln!("pending (not run yet):\n  {}", pending.join("\n  "));
    }
    assert!(
        failures.is_empty(),
        "{} of {} files failed:\n  {}",
        failures.len(),
        files.len(),
        failures.join("\n  ")
    );
}
