//! Reading a scenario file, or one from standard input, with errors that name it.

use crate::failure::Failure;
use aimd_core::ScenarioFile;
use aimd_core::bounded;
use std::path::Path;

/// Loads a scenario file (`-`: standard input, an agents CSV then relative to the current
/// directory); errors name the file.
pub(crate) fn load(path: &Path) -> Result<ScenarioFile, Failure> {
    load_span(path, None)
}

/// [`load`], holding the costs of a span of the agents only when `span` is given (the
/// span of the file's `n` agents: `span(n)`).
pub(crate) fn load_span(
    path: &Path,
    span: Option<&dyn Fn(usize) -> std::ops::Range<usize>>,
) -> Result<ScenarioFile, Failure> {
    let parsed = if path.as_os_str() == "-" {
        let mut text = String::new();
        let max = bounded::max_scenario_bytes();
        std::io::Read::read_to_string(&mut bounded::Bounded::new(std::io::stdin(), max, usize::MAX), &mut text)
            .map_err(|e| match bounded::exceeded(&e) {
                Some(why) => Failure::Input(format!("standard input: {why}: expected a scenario file")),
                None => Failure::Input(format!("cannot read the scenario from standard input: {e}")),
            })?;
        ScenarioFile::from_toml_str(&text, Path::new("."), "<stdin>")
    } else {
        ScenarioFile::from_path_span(path, span)
    };
    parsed.map_err(|e| {
        let origin = shown(path);
        let msg = e.to_string();
        let msg = if msg.contains(&origin) {
            msg
        } else {
            format!("{origin}: {msg}")
        };
        if e.is_input_error() {
            Failure::Input(msg)
        } else {
            Failure::Run(msg)
        }
    })
}

/// How a scenario path is shown: `<stdin>` for `-`.
pub(crate) fn shown(path: &Path) -> String {
    if path.as_os_str() == "-" {
        "<stdin>".to_string()
    } else {
        path.display().to_string()
    }
}
