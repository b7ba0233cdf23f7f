//! How the control unit sets its event levels, as a setting: fixed thresholds `gamma_j * C_j`
//! (the paper), or an integral controller that holds the long-run average total demand at
//! capacity ([`ControlPolicy`], with its validation). The control unit runs the rule
//! (control/policy.rs).

use crate::error::{AimdError, Result};
use crate::model::tagged::Variants;
use serde::{Deserialize, Serialize};

/// Largest `max_threshold` accepted by [`ControlPolicy::Integral`].
pub const MAX_ADAPTIVE_THRESHOLD: f64 = 2.0;

/// The control unit's threshold policy.
///
/// # The integral controller
///
/// With fixed thresholds the averages of the paper's scenario overshoot capacity: the
/// control unit only reacts to an excess one step late (and the agents' multiplicative
/// decrease is mild under D-AIMD), so the time average of `sum_i x_ij(k)` settles a few
/// percent above `C_j` (and on some draws a resource sits below it). [`ControlPolicy::Integral`]
/// lets the control unit move each threshold `gamma_j` from its own observation of the total
/// demand, nothing else:
///
/// ```text
/// e_j(k)         = (sum_i x_ij(k) - C_j) / C_j                   relative excess, observed
/// S_j(k)         = [ sum_i x_ij(k) > gamma_j(k) C_j ]             the bit, as in the paper
/// gamma_j(k + 1) = clamp(gamma_j(k) - gain * e_j(k), min_threshold, max_threshold)
/// gamma_j(0)     = the resource's threshold, clamped into [min_threshold, max_threshold]
/// ```
///
/// While no bound is active, `gamma_j(K) = gamma_j(0) - gain * sum_{k<K} e_j(k)`, so the
/// average relative excess over the first `K` steps is `(gamma_j(0) - gamma_j(K)) / (gain K)`:
/// it goes to zero like `1 / (gain K)` and the long-run average total demand equals `C_j`.
/// That identity is the whole argument, and every time a bound clamps `gamma_j` it loses the
/// clamped amount for good. The bounds are therefore safety limits, wide by default
/// (`[0.5, 2]`), not an anti-windup: the "windup" during the start-up ramp (demand far below
/// capacity, `gamma_j` rising by `gain * |e_j|` per step, to about 1.1 on the paper's
/// scenario) is exactly the credit for the start-up deficit, which the following overshoot
/// repays, so that the full-history averages `sum_i xbar_ij` (not only the recent demand)
/// reach `C_j`. An upper bound of 1 (never signal later than the paper's unit) cuts that
/// repayment and, on draws whose averages sit below capacity with `gamma = 1`, holds them
/// there (tourist draw 78: RAM 1% below capacity after 20,000 steps, `docs/beyond/controller.md`).
/// The default bound is reached only when the ramp's summed deficit `sum_k |e_j(k)|` exceeds
/// `(2 - gamma_j(0)) / gain` (100 at gain 0.01: a linear ramp from 0 of about 200 steps, the
/// paper's takes about 20); there a smaller gain keeps the identity.
///
/// The controller is serial, deterministic and per resource: it still sends exactly one bit
/// per resource per step, learns nothing about any agent, and leaves runs bit-reproducible.
///
/// # Example
///
/// ```
/// # use aimd_core::ControlPolicy;
/// let p = ControlPolicy::integral(0.01);
/// assert!(p.validate().is_ok());
/// let bad = ControlPolicy::Integral { gain: 0.0, min_threshold: 0.5, max_threshold: 1.0 };
/// assert_eq!(
///     bad.validate().unwrap_err().to_string(),
///     "control.gain = 0 is out of range: expected a finite number in (0, 1]"
/// );
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", tag = "policy", deny_unknown_fields)]
#[non_exhaustive]
pub enum ControlPolicy {
    /// Fixed levels `gamma_j * C_j` from the resources (the paper's control unit).
    #[default]
    #[serde(deserialize_with = "fixed")]
    Fixed,
    /// The integral controller described on [`ControlPolicy`]: each step
    /// `gamma_j <- clamp(gamma_j - gain * (total_j - C_j) / C_j, min_threshold, max_threshold)`.
    Integral {
        /// Integral gain in `(0, 1]`: how far `gamma_j` moves per unit of relative excess per
        /// step. The residual average excess after `K` steps is about
        /// `(gamma_j(0) - gamma_j(K)) / (gain K)`; larger gains settle sooner and make the
        /// threshold follow the demand's sawtooth more closely. `0.01` suits the paper's
        /// scenario (see `docs/beyond/controller.md`).
        gain: f64,
        /// Lowest threshold factor, in `(0, max_threshold]` (default `0.5`).
        #[serde(default = "default_min_threshold")]
        min_threshold: f64,
        /// Highest threshold factor, in `[min_threshold, 2]` (default `2`, the largest
        /// accepted: a safety limit, see [`ControlPolicy`]). The default lets
        /// the unit repay the start-up deficit and hold capacity where the averages sit below
        /// it with `gamma = 1` (some tourist draws, classic AIMD). `1` never signals later than
        /// the paper's control unit, at the price of leaving such deficits unpaid.
        #[serde(default = "default_max_threshold")]
        max_threshold: f64,
    },
}

/// The policies and their parameters, for the message of a key given to `fixed`.
pub(crate) static VARIANTS: Variants = Variants {
    what: "policy",
    all: &[
        ("fixed", &[]),
        ("integral", &["gain", "min_threshold", "max_threshold"]),
    ],
};

fn fixed<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<(), D::Error> {
    VARIANTS.none(d, "fixed")
}

fn default_min_threshold() -> f64 {
    0.5
}

fn default_max_threshold() -> f64 {
    MAX_ADAPTIVE_THRESHOLD
}

impl ControlPolicy {
    /// The integral controller with gain `gain` and the default bounds `[0.5, 2]`.
    pub fn integral(gain: f64) -> Self {
        Self::Integral {
            gain,
            min_threshold: default_min_threshold(),
            max_threshold: default_max_threshold(),
        }
    }

    /// `"fixed"` or `"integral"`: the `policy` key of the TOML/Python form.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Fixed => "fixed",
            Self::Integral { .. } => "integral",
        }
    }

    /// Checks the policy's parameters; errors name them as `control.<field>`.
    pub fn validate(&self) -> Result<()> {
        match *self {
            Self::Fixed => Ok(()),
            Self::Integral {
                gain,
                min_threshold,
                max_threshold,
            } => {
                if !(gain.is_finite() && gain > 0.0 && gain <= 1.0) {
                    return Err(AimdError::parameter("control.gain", gain, "a finite number in (0, 1]"));
                }
                if !(min_threshold > 0.0 && min_threshold <= 1.0) {
                    return Err(AimdError::parameter(
                        "control.min_threshold",
                        min_threshold,
                        "a number in (0, 1]",
                    ));
                }
                if !(max_threshold >= min_threshold && max_threshold <= MAX_ADAPTIVE_THRESHOLD) {
                    return Err(AimdError::parameter(
                        "control.max_threshold",
                        max_threshold,
                        format!(
                            "a number in [min_threshold, {MAX_ADAPTIVE_THRESHOLD}] = [{min_threshold}, {MAX_ADAPTIVE_THRESHOLD}]"
                        ),
                    ));
                }
                Ok(())
            }
        }
    }
}
