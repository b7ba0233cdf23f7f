//! A sweep as a setting: the values a sweep gives its settings and the `[sweep]` table of a
//! scenario file ([`SweepSpec`]). Building and running the sweep is run/sweep.rs.

use serde::{Deserialize, Serialize};

/// Largest number of runs in one sweep.
pub const MAX_RUNS: usize = 10_000_000;

/// One value of a swept setting, as written in a grid or a list of points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum SweepValue {
    /// An integer (seeds, steps, delays; also accepted where a number is expected).
    Int(i64),
    /// A number (thresholds, `alpha`, `beta`, loss rates).
    Float(f64),
    /// A name (the algorithm).
    Text(String),
}

impl std::fmt::Display for SweepValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Int(v) => write!(f, "{v}"),
            Self::Float(v) => write!(f, "{v}"),
            Self::Text(v) => write!(f, "{v:?}"),
        }
    }
}

/// A scenario file's `[sweep]` table: a grid (every combination, first key slowest) or a
/// list of points, and optionally seeds (innermost).
#[derive(Debug, Clone, PartialEq)]
pub struct SweepSpec {
    /// The swept settings and their values, in file order (`grid = { threshold = [..] }`),
    /// or the settings of the points.
    pub columns: Vec<String>,
    /// Grid: `values[c]` is column `c`'s list. Points: `values[p]` is point `p`'s row.
    pub values: Vec<Vec<SweepValue>>,
    /// Whether `values` are points rather than a grid.
    pub is_points: bool,
    /// `seeds = N` (seeds 0..N) or `seeds = [..]`.
    pub seeds: Option<Vec<u64>>,
}
