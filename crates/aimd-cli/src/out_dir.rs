//! Output directories: where a run writes by default, and creating one with an error that
//! says whose fault it is.

use crate::failure::Failure;
use std::path::{Path, PathBuf};

/// Creates an output directory. A path that cannot be a directory (a file is in the way,
/// an empty or invalid name) is bad input (exit status 2); a file system that refuses
/// (read-only, full, no permission) is a failure to write the results (exit status 1).
pub(crate) fn create_out_dir(dir: &Path) -> Result<(), Failure> {
    use std::io::ErrorKind::*;
    std::fs::create_dir_all(dir).map_err(|e| {
        let msg = format!("cannot create output directory {}: {e}", dir.display());
        match e.kind() {
            ReadOnlyFilesystem | StorageFull | QuotaExceeded | PermissionDenied => Failure::Run(msg),
            _ => Failure::Input(msg),
        }
    })
}

/// `out/<the scenario file's stem>`, or `out/stdin` for a scenario on standard input: where
/// a run writes without `--out`.
pub(crate) fn default_out_dir(scenario: &Path) -> PathBuf {
    if scenario.as_os_str() == "-" {
        return Path::new("out").join("stdin");
    }
    let stem = scenario.file_stem().map_or("scenario".into(), |s| s.to_string_lossy());
    Path::new("out").join(stem.as_ref())
}
