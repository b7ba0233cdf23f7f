//! Which running average the agents keep: the paper's full-history mean, or one that
//! forgets (a sliding window, or an exponentially weighted mean).
//!
//! The average is what `lambda` and the derivative consensus use. A full-history average
//! remembers conditions from long ago; after agents arrive or leave, averages that forget
//! let the survivors adapt to the new population.

use crate::error::{AimdError, Result};
use crate::model::tagged::Variants;
use serde::{Deserialize, Serialize};

/// The agents' running average of their own demand.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
#[non_exhaustive]
pub enum Averaging {
    /// `xbar(k) = (1/(k+1)) sum_{l<=k} x(l)` (docs/model.md section 2; over the agent's own life
    /// when it joined late).
    #[default]
    #[serde(deserialize_with = "full")]
    Full,
    /// The mean of the last `steps` demands (of all of them while fewer exist).
    Window {
        /// Window length `W >= 1`.
        steps: usize,
    },
    /// `xbar <- xbar + w (x - xbar)` with `w = max(weight, 1/(age+2))`: the full mean until
    /// `1/weight` samples exist, exponential forgetting after.
    Exponential {
        /// Weight `w` in `(0, 1]` of the newest demand.
        weight: f64,
    },
}

/// The kinds of average and their parameters, for the message of a key given to `full`.
pub(crate) static VARIANTS: Variants = Variants {
    what: "averaging kind",
    all: &[("full", &[]), ("window", &["steps"]), ("exponential", &["weight"])],
};

fn full<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<(), D::Error> {
    VARIANTS.none(d, "full")
}

/// Largest sliding window accepted, and largest memory it may take.
pub const MAX_WINDOW: usize = 1_000_000;
const MAX_WINDOW_BYTES: usize = 4 << 30;

impl Averaging {
    /// Checks the parameters; `cells` is `n * m` (the window keeps `W` values per cell).
    pub fn validate(&self, cells: usize) -> Result<()> {
        match *self {
            Averaging::Full => Ok(()),
            Averaging::Window { steps } => {
                if steps == 0 || steps > MAX_WINDOW {
                    return Err(AimdError::parameter(
                        "averaging.steps",
                        steps,
                        format!("an integer in 1..={MAX_WINDOW}"),
                    ));
                }
                let bytes = cells.saturating_mul(steps).saturating_mul(8);
                if bytes > MAX_WINDOW_BYTES {
                    return Err(AimdError::parameter(
                        "averaging.steps",
                        steps,
                        format!(
                            "a window whose history fits in 4 GiB ({} values per agent and resource would need {} GiB)",
                            steps,
                            bytes >> 30
                        ),
                    ));
                }
                Ok(())
            }
            Averaging::Exponential { weight } => {
                if weight > 0.0 && weight <= 1.0 {
                    Ok(())
                } else {
                    Err(AimdError::parameter("averaging.weight", weight, "a number in (0, 1]"))
                }
            }
        }
    }
}
