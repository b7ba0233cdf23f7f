//! The one error type of the engine.

use std::path::PathBuf;

/// Result alias used throughout the engine.
pub type Result<T, E = AimdError> = std::result::Result<T, E>;

/// Everything that can go wrong, from a bad parameter to a solver failure.
///
/// Messages are written for the person who made the input: they name the parameter or
/// file, the offending value and what was expected.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AimdError {
    /// A scalar parameter outside its allowed range.
    #[error("{name} = {value} is out of range: expected {expected}")]
    InvalidParameter {
        /// Parameter path, e.g. `resources[1].beta`.
        name: String,
        /// The value as given.
        value: String,
        /// The allowed range, in words.
        expected: String,
    },
    /// Input that is malformed as a whole (shapes, missing agents, inconsistent sizes).
    #[error("{context}: {message}")]
    InvalidInput {
        /// What was being read or built.
        context: String,
        /// What is wrong with it.
        message: String,
    },
    /// A file could not be read or written.
    #[error("cannot access {}: {source}", path.display())]
    Io {
        /// The path that was tried.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// A line of an input file could not be parsed.
    #[error("{}:{line}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: u64,
        /// What is wrong on that line.
        message: String,
    },
    /// A demand, average, gradient or cost became NaN or infinite during a run.
    #[error(
        "non-finite {quantity} ({value}) at step {step}, agent {agent}, resource {resource}: \
         the run was stopped (try a smaller alpha or Gamma, or check the cost functions)"
    )]
    NonFinite {
        /// `demand`, `average`, `gradient` or `cost`.
        quantity: &'static str,
        /// The offending value.
        value: f64,
        /// Step at which it appeared.
        step: u64,
        /// Agent index (0-based).
        agent: usize,
        /// Resource index (0-based).
        resource: usize,
    },
    /// The reference optimum could not be computed.
    #[error("optimum ({method}) failed: {status}: {detail}")]
    Solver {
        /// `clarabel` or `separable`.
        method: &'static str,
        /// The solver's status (e.g. `PrimalInfeasible`, `MaxIterations`).
        status: String,
        /// Why it matters and what to try.
        detail: String,
    },
    /// An input asks for more memory than the limit allows (see [`MemoryLimit`](crate::MemoryLimit)).
    #[error(
        "{name} = {value} needs about {} ({needed} bytes) of memory, more than the limit of {} ({limit} bytes, \
         {origin}): use a smaller value, or raise the limit (aimd-cli --max-memory, Python max_memory=)",
        human(*needed),
        human(u128::from(*limit))
    )]
    Memory {
        /// The key (parameter path) whose value sets the size, e.g. `agents.tourist.count`.
        name: String,
        /// Its value.
        value: String,
        /// Estimated bytes needed.
        needed: u128,
        /// The limit in bytes.
        limit: u64,
        /// Where the limit came from.
        origin: &'static str,
    },
    /// A user-supplied (custom) cost function failed.
    #[error("custom cost function failed: {0}")]
    Callback(String),
}

impl AimdError {
    /// Shorthand for [`AimdError::InvalidParameter`]: the one place a value is formatted
    /// into an error, so it is quoted by a short prefix at most (a 10 MB string in a file
    /// is named, not echoed).
    pub fn parameter(name: impl Into<String>, value: impl std::fmt::Display, expected: impl Into<String>) -> Self {
        Self::InvalidParameter {
            name: bounded(name.into(), MAX_QUOTED_NAME),
            value: bounded(value.to_string(), MAX_QUOTED_VALUE),
            expected: expected.into(),
        }
    }

    /// Shorthand for [`AimdError::InvalidInput`]; lines of the message longer than a
    /// screen line (a parser quoting a huge input line) are cut to a prefix.
    pub fn input(context: impl Into<String>, message: impl Into<String>) -> Self {
        let message = message.into();
        let message = if message.lines().any(|l| l.len() > MAX_QUOTED_LINE) {
            message
                .lines()
                .map(|l| bounded(l.to_string(), MAX_QUOTED_LINE))
                .collect::<Vec<_>>()
                .join("\n")
        } else {
            message
        };
        Self::InvalidInput {
            context: bounded(context.into(), MAX_QUOTED_LINE),
            message,
        }
    }

    /// Shorthand for [`AimdError::Parse`]; the message (which may quote the line's fields)
    /// is cut to a prefix when long.
    pub fn parse(path: impl Into<PathBuf>, line: u64, message: impl Into<String>) -> Self {
        Self::Parse {
            path: path.into(),
            line,
            message: bounded(message.into(), MAX_QUOTED_LINE),
        }
    }

    /// Renames the key of a parameter or memory error (other errors pass through): front
    /// ends and the scenario file give the core's plain names their full key paths.
    pub fn renamed(self, f: impl Fn(&str) -> String) -> Self {
        match self {
            Self::InvalidParameter { name, value, expected } => Self::InvalidParameter {
                name: f(&name),
                value,
                expected,
            },
            Self::Memory {
                name,
                value,
                needed,
                limit,
                origin,
            } => Self::Memory {
                name: f(&name),
                value,
                needed,
                limit,
                origin,
            },
            other => other,
        }
    }

    /// The same error one level down a path: a parameter `beta` found within
    /// `resources[1]` becomes `resources[1].beta` (an index path `[3]` becomes
    /// `resources[3]`; a memory error's key likewise), an input error's context gains the
    /// prefix. Other errors are
    /// returned unchanged. Checks name their own fields; whoever holds the field's place in
    /// a larger structure adds it, so no caller rewrites a message.
    ///
    /// ```
    /// # use aimd_core::AimdError;
    /// let e = AimdError::parameter("beta", 1.5, "a number in [0, 1)").within("resources[1]");
    /// assert_eq!(e.to_string(), "resources[1].beta = 1.5 is out of range: expected a number in [0, 1)");
    /// let e = AimdError::parameter("[3]", -1, "an index").within("trace").within("runs[0]");
    /// assert_eq!(e.to_string(), "runs[0].trace[3] = -1 is out of range: expected an index");
    /// ```
    pub fn within(self, prefix: impl std::fmt::Display) -> Self {
        match self {
            Self::InvalidInput { context, message } => Self::InvalidInput {
                context: format!("{prefix}: {context}"),
                message,
            },
            keyed => keyed.renamed(|name| {
                if name.starts_with('[') || name.is_empty() {
                    format!("{prefix}{name}")
                } else {
                    format!("{prefix}.{name}")
                }
            }),
        }
    }

    /// The parameter path of an [`AimdError::InvalidParameter`] (`None` for other errors).
    pub fn parameter_name(&self) -> Option<&str> {
        match self {
            Self::InvalidParameter { name, .. } => Some(name),
            _ => None,
        }
    }

    /// True for errors caused by the input (parameters, files), as opposed to failures
    /// during a computation. Front ends map these to "bad input" exit codes / exceptions.
    pub fn is_input_error(&self) -> bool {
        matches!(
            self,
            Self::InvalidParameter { .. }
                | Self::InvalidInput { .. }
                | Self::Io { .. }
                | Self::Parse { .. }
                | Self::Memory { .. }
        )
    }
}

/// Longest value quoted in an error, in bytes; longer ones are cut to a prefix.
const MAX_QUOTED_VALUE: usize = 64;
/// Longest parameter name (key path) quoted in an error.
const MAX_QUOTED_NAME: usize = 200;
/// Longest line of an input error's message.
const MAX_QUOTED_LINE: usize = 200;

/// `text` itself if it has at most `max` bytes, else its first `max` bytes or fewer (on a
/// character boundary) followed by `...` and the full length.
fn bounded(text: String, max: usize) -> String {
    if text.len() <= max {
        return text;
    }
    let mut end = max;
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}... ({} bytes)", &text[..end], text.len())
}

/// Checks `lo < value < hi` style ranges and builds the error message in one place.
pub(crate) mod check {
    use super::{AimdError, Result};

    pub fn positive(name: impl Into<String>, v: f64) -> Result<f64> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(AimdError::parameter(name, v, "a finite number > 0"))
        }
    }

    pub fn beta(name: impl Into<String>, v: f64) -> Result<f64> {
        if (0.0..1.0).contains(&v) {
            Ok(v)
        } else {
            Err(AimdError::parameter(name, v, "a number in [0, 1)"))
        }
    }

    pub fn threshold(name: impl Into<String>, v: f64) -> Result<f64> {
        if v > 0.0 && v <= 1.0 {
            Ok(v)
        } else {
            Err(AimdError::parameter(name, v, "a number in (0, 1]"))
        }
    }
}

/// `1.5 GiB`-style text for a byte count.
pub fn human(bytes: u128) -> String {
    const UNITS: [&str; 7] = ["bytes", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut v = bytes as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{bytes} bytes")
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}

#[cfg(test)]
mod tests {
    use super::AimdError;

    #[test]
    fn errors_quote_a_short_prefix_of_long_values() {
        let huge = format!("{:?}", "x".repeat(10 << 20));
        let e = AimdError::parameter("algorithm", &huge, "one of ...").to_string();
        assert!(e.len() < 200, "{} bytes", e.len());
        assert!(
            e.starts_with("algorithm = \"xxxx") && e.contains("... (10485762 bytes)"),
            "{e}"
        );
        let short = AimdError::parameter("beta", 1.5, "a number in [0, 1)").to_string();
        assert_eq!(short, "beta = 1.5 is out of range: expected a number in [0, 1)");
        // Multi-byte characters are cut on a boundary.
        let e = AimdError::parameter("name", "é".repeat(100), "short").to_string();
        assert!(e.contains("... (200 bytes)"), "{e}");
        let e = AimdError::input("x.toml", format!("line 1\n1 | {}\n  | ^", "y".repeat(1 << 20))).to_string();
        assert!(
            e.len() < 400 && e.contains("line 1\n1 | yyy") && e.ends_with("\n  | ^"),
            "{e}"
        );
    }
}
