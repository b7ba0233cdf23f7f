//! Files written whole: each to a temporary file beside its final name (`.aimd-XXXXXX.tmp`),
//! renamed into place once complete, so that no file is ever seen half-written under its
//! name.
//!
//! The temporary files being written are registered here, so that a process ending on a
//! signal removes them before it exits ([`remove_all`]); an error while writing removes its
//! own. Only what nothing can catch (SIGKILL, a crash) leaves one behind, and the next run
//! into the directory removes it ([`remove_stale_temporaries`]).

use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard, PoisonError};

/// Prefix and suffix of the temporary files (`.aimd-XXXXXX.tmp`).
const TMP_PREFIX: &str = ".aimd-";
const TMP_SUFFIX: &str = ".tmp";

/// The temporary files that exist now. A file is created and registered, renamed and
/// unregistered, removed and unregistered, each under the lock: whoever holds it sees every
/// temporary file there is, and none appears or is renamed meanwhile.
static IN_FLIGHT: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn in_flight() -> MutexGuard<'static, Vec<PathBuf>> {
    // A panic while the lock was held leaves the list as it was: still right.
    IN_FLIGHT.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Removes every temporary file being written and returns the lock, which the caller holds
/// until the process exits: no temporary file is created or renamed into place after this.
pub fn remove_all() -> MutexGuard<'static, Vec<PathBuf>> {
    let held = in_flight();
    for path in held.iter() {
        let _ = std::fs::remove_file(path);
    }
    held
}

/// A file written whole to a temporary file beside its final path, not yet in place:
/// [`Staged::commit`] renames it there; dropped, it is removed.
pub struct Staged {
    /// Always `Some` until committed or dropped.
    tmp: Option<tempfile::NamedTempFile>,
    path: PathBuf,
}

/// The directory a file is written in (`.` for a bare file name).
fn parent(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Writes the file `path` through `write` to a temporary file beside it, synced to disk but
/// not yet in place. Errors name `path` (a full disk, a file-size limit: [`named`]).
pub fn stage(path: &Path, write: impl FnOnce(&mut dyn Write) -> io::Result<()>) -> io::Result<Staged> {
    let mut builder = tempfile::Builder::new();
    builder.prefix(TMP_PREFIX).suffix(TMP_SUFFIX);
    // tempfile creates 0600 files; results are ordinary files, readable like any other.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o644));
    }
    let mut staged = {
        let mut held = in_flight();
        let tmp = builder
            .tempfile_in(parent(path))
            .map_err(|e| named(path, &without_tmp_path(e)))?;
        held.push(tmp.path().to_path_buf());
        Staged {
            tmp: Some(tmp),
            path: path.to_path_buf(),
        }
    };
    let Some(tmp) = staged.tmp.as_mut() else {
        unreachable!("a staged file holds its temporary file until committed or dropped")
    };
    {
        let mut w = BufWriter::with_capacity(1 << 16, tmp.as_file_mut());
        write(&mut w).and_then(|()| w.flush()).map_err(|e| named(path, &e))?;
    }
    tmp.as_file().sync_all().map_err(|e| named(path, &e))?;
    Ok(staged)
}

impl Staged {
    /// Renames the file into place. The directory is not synced: see [`sync_dir`].
    pub fn commit(mut self) -> io::Result<()> {
        let Some(tmp) = self.tmp.take() else {
            unreachable!("a staged file holds its temporary file until committed or dropped")
        };
        let mut held = in_flight();
        let at = tmp.path().to_path_buf();
        // A failed rename hands the file back; dropping it removes it.
        let renamed = tmp
            .persist(&self.path)
            .map(drop)
            .map_err(|e| named(&self.path, &e.error));
        held.retain(|p| *p != at);
        renamed
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if let Some(tmp) = self.tmp.take() {
            let mut held = in_flight();
            let at = tmp.path().to_path_buf();
            drop(tmp);
            held.retain(|p| *p != at);
        }
    }
}

/// Writes `path` whole ([`stage`], then renamed into place and the directory synced): a crash
/// or kill never leaves a truncated file under the final name.
pub fn write_atomic(path: &Path, write: impl FnOnce(&mut dyn Write) -> io::Result<()>) -> io::Result<()> {
    stage(path, write)?.commit()?;
    sync_dir(parent(path));
    Ok(())
}

/// Replaces the results in `dir` by `tables` and then `summary`, all staged (complete on
/// disk) beforehand, so that an error while writing them left the earlier results as they
/// were. The earlier summary `summary_name` goes first (the directory synced, so that it
/// never again stands beside files it does not describe), then each of `stale` (tables of
/// the earlier results that the new ones do not replace) that exists; the new tables are
/// renamed into place and the new summary last: a summary in a results directory always
/// describes exactly the files beside it, and a directory without one holds no complete
/// result.
pub fn replace_results(
    dir: &Path,
    summary_name: &str,
    stale: &[String],
    tables: Vec<Staged>,
    summary: Staged,
) -> io::Result<()> {
    let remove = |name: &str| {
        let path = dir.join(name);
        match std::fs::remove_file(&path) {
            Ok(()) => Ok(true),
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(false),
            Err(e) => Err(io::Error::new(
                e.kind(),
                format!("cannot remove {}: {e}", path.display()),
            )),
        }
    };
    if remove(summary_name)? {
        sync_dir(dir);
    }
    for name in stale {
        remove(name)?;
    }
    for table in tables {
        table.commit()?;
    }
    summary.commit()?;
    sync_dir(dir);
    Ok(())
}

/// Makes the directory's entries durable (a rename or removal survives a crash); best
/// effort, as not every platform can open a directory.
pub fn sync_dir(dir: &Path) {
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
}

/// Removes the temporary files (`.aimd-*.tmp`) that a run killed while writing left in
/// `dir`; returns how many. Best effort: a directory that cannot be read or a file that
/// cannot be removed is left to the write that follows, which reports its own error.
pub fn remove_stale_temporaries(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    entries
        .flatten()
        .filter(|e| {
            let name = e.file_name();
            let name = name.to_string_lossy();
            name.starts_with(TMP_PREFIX) && name.ends_with(TMP_SUFFIX) && e.file_type().is_ok_and(|t| t.is_file())
        })
        .filter(|e| std::fs::remove_file(e.path()).is_ok())
        .count()
}

/// `e`, met while writing `path`, as an error that names the file (its kind kept): `path:
/// the operating system's reason`, and for a write beyond the file-size limit (RLIMIT_FSIZE,
/// which the command line makes an error rather than the signal SIGXFSZ) that limit.
pub fn named(path: &Path, e: &io::Error) -> io::Error {
    let os = os_error(e);
    // The operating system's words alone: not the temporary file's name, which tempfile adds.
    let words = os.map_or_else(|| e.to_string(), |code| io::Error::from_raw_os_error(code).to_string());
    let reason = match os.and_then(file_size_limit) {
        Some(Some(limit)) => format!(
            "{words}: the file size limit (RLIMIT_FSIZE, set by `ulimit -f`) of {limit} bytes is reached; raise \
             it (`ulimit -f unlimited`) or make the results smaller (trace fewer agents, record less often)"
        ),
        Some(None) => format!("{words}: larger than the file system allows"),
        None => words,
    };
    let kind = os.map_or(e.kind(), |code| io::Error::from_raw_os_error(code).kind());
    io::Error::new(kind, format!("{}: {reason}", path.display()))
}

/// tempfile's error on creating a temporary file, less the temporary file's name that it
/// appends (` at path "dir/.aimd-XXXXXX.tmp"`): the message names the file meant instead.
fn without_tmp_path(e: io::Error) -> io::Error {
    if e.raw_os_error().is_some() {
        return e;
    }
    let text = e.to_string();
    match text.rsplit_once(" at path ") {
        Some((words, _)) => io::Error::new(e.kind(), words.to_string()),
        None => e,
    }
}

/// The operating system's error code of `e`, or of the error it wraps (a CSV writer's error
/// holds the failed write's).
fn os_error(e: &io::Error) -> Option<i32> {
    let mut cause: Option<&(dyn std::error::Error + 'static)> = Some(e);
    while let Some(c) = cause {
        if let Some(io) = c.downcast_ref::<io::Error>() {
            if let Some(code) = io.raw_os_error() {
                return Some(code);
            }
            cause = io.get_ref().map(|inner| inner as &(dyn std::error::Error + 'static));
        } else if let Some(csv::ErrorKind::Io(io)) = c.downcast_ref::<csv::Error>().map(csv::Error::kind) {
            cause = Some(io);
        } else {
            cause = c.source();
        }
    }
    None
}

/// For a write that failed with `code` EFBIG (the file would be too large): the file-size
/// limit of this process in bytes, if it has one.
#[cfg(unix)]
fn file_size_limit(code: i32) -> Option<Option<u64>> {
    use rustix::process::{Resource, getrlimit};
    (code == rustix::io::Errno::FBIG.raw_os_error()).then(|| getrlimit(Resource::Fsize).current)
}

#[cfg(not(unix))]
fn file_size_limit(_: i32) -> Option<Option<u64>> {
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn atomic_write_leaves_no_partial_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.csv");
        let err = write_atomic(&path, |w| {
            w.write_all(b"half")?;
            Err(io::Error::other("boom"))
        })
        .unwrap_err();
        assert_eq!(err.to_string(), format!("{}: boom", path.display()));
        assert!(!path.exists());
        assert!(names(dir.path()).is_empty(), "temporary file left behind");
        assert!(in_flight().iter().all(|p| !p.starts_with(dir.path())));
        write_atomic(&path, |w| w.write_all(b"whole")).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "whole");
    }

    /// A staged file is registered from its creation until it is renamed or dropped (what
    /// [`remove_all`] removes: the signal tests of the command line call it for real).
    #[test]
    fn staged_files_are_registered_until_renamed_or_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let registered = || in_flight().iter().filter(|p| p.starts_with(dir.path())).count();
        let a = stage(&dir.path().join("a.csv"), |w| w.write_all(b"a")).unwrap();
        let b = stage(&dir.path().join("b.csv"), |w| w.write_all(b"b")).unwrap();
        assert_eq!((registered(), names(dir.path()).len()), (2, 2));
        a.commit().unwrap();
        assert_eq!(registered(), 1);
        let now = names(dir.path());
        assert!(
            now.len() == 2 && now[1] == "a.csv" && now[0].starts_with(TMP_PREFIX),
            "{now:?}"
        );
        drop(b);
        assert_eq!((registered(), names(dir.path())), (0, vec!["a.csv".to_string()]));
    }

    /// Replacing results: an error while staging leaves the earlier results whole; once all
    /// are staged, the new ones replace them, stale tables removed, the summary last.
    #[test]
    fn results_are_replaced_only_once_all_are_staged() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        for (name, text) in [("summary.json", "old"), ("agents.csv", "old"), ("traces.csv", "old")] {
            std::fs::write(d.join(name), text).unwrap();
        }
        let agents = stage(&d.join("agents.csv"), |w| w.write_all(b"new")).unwrap();
        let failed = stage(&d.join("timeseries.csv"), |w| {
            w.write_all(b"ne")?;
            Err(io::Error::from_raw_os_error(28))
        });
        assert!(failed.is_err());
        drop(agents);
        assert_eq!(names(d), vec!["agents.csv", "summary.json", "traces.csv"]);
        assert_eq!(std::fs::read_to_string(d.join("agents.csv")).unwrap(), "old");
        let agents = stage(&d.join("agents.csv"), |w| w.write_all(b"new")).unwrap();
        let summary = stage(&d.join("summary.json"), |w| w.write_all(b"new")).unwrap();
        replace_results(d, "summary.json", &["traces.csv".to_string()], vec![agents], summary).unwrap();
        assert_eq!(names(d), vec!["agents.csv", "summary.json"]);
        for name in ["agents.csv", "summary.json"] {
            assert_eq!(std::fs::read_to_string(d.join(name)).unwrap(), "new");
        }
    }

    #[test]
    fn errors_name_the_file_and_a_file_size_limit() {
        let path = Path::new("out/run/traces.csv");
        // tempfile names its temporary file in its errors; the message names the file meant.
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("missing").join("x.csv");
        let e = stage(&missing, |w| w.write_all(b"x")).err().unwrap().to_string();
        assert_eq!(
            e,
            format!("{}: No such file or directory (os error 2)", missing.display())
        );
        let full = named(path, &io::Error::from_raw_os_error(28)).to_string();
        assert!(
            full.starts_with("out/run/traces.csv: No space left on device"),
            "{full}"
        );
        #[cfg(unix)]
        {
            // As the CSV writer reports it: its own error around the failed write's.
            let efbig = io::Error::from_raw_os_error(rustix::io::Errno::FBIG.raw_os_error());
            let efbig = io::Error::from(csv::Error::from(efbig));
            assert_eq!(efbig.raw_os_error(), None);
            let e = named(path, &efbig);
            assert_eq!(e.kind(), io::ErrorKind::FileTooLarge);
            let e = e.to_string();
            assert!(e.starts_with("out/run/traces.csv: File too large"), "{e}");
            match rustix::process::getrlimit(rustix::process::Resource::Fsize).current {
                Some(limit) => assert!(
                    e.contains(&format!(
                        "the file size limit (RLIMIT_FSIZE, set by `ulimit -f`) of {limit} bytes"
                    )),
                    "{e}"
                ),
                None => assert!(e.ends_with("larger than the file system allows"), "{e}"),
            }
        }
    }
}
