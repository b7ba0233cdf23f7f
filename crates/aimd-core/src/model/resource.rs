//! A shared resource and the parameters the control unit broadcasts for it.

use crate::error::{Result, check};
use serde::{Deserialize, Serialize};

/// Longest resource or run name, in characters.
pub const MAX_NAME_CHARS: usize = 100;

/// One divisible resource `j` (RAM, CPU, disk, ...), with the AIMD parameters that the
/// control unit broadcasts once at start (docs/model.md section 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Resource {
    /// Display name, used in output files (1 to [`MAX_NAME_CHARS`] characters).
    pub name: String,
    /// Capacity `C_j > 0`.
    pub capacity: f64,
    /// Additive increase `alpha_j > 0`.
    pub alpha: f64,
    /// Multiplicative decrease `beta_j` in `[0, 1)`.
    pub beta: f64,
    /// Normalisation `Gamma_j > 0` of the scaling factor `lambda`.
    pub gamma_norm: f64,
    /// Threshold factor `gamma_j` in `(0, 1]`: an event is sent when total demand exceeds
    /// `gamma_j * C_j`.
    pub threshold: f64,
}

impl Resource {
    /// Builds a validated resource with threshold `gamma_j = 1`.
    ///
    /// ```
    /// # use aimd_core::Resource;
    /// let ram = Resource::new("RAM", 32.0, 0.025, 0.7, 1.0 / 90.0)?;
    /// assert_eq!(ram.threshold, 1.0);
    /// assert!(Resource::new("RAM", 32.0, 0.025, 1.0, 1.0 / 90.0).is_err()); // beta must be < 1
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn new(name: impl Into<String>, capacity: f64, alpha: f64, beta: f64, gamma_norm: f64) -> Result<Self> {
        let r = Self {
            name: name.into(),
            capacity,
            alpha,
            beta,
            gamma_norm,
            threshold: 1.0,
        };
        r.validate().map_err(|e| e.within("resource"))?;
        Ok(r)
    }

    /// Returns the resource with threshold factor `gamma_j` set (validated).
    pub fn with_threshold(mut self, threshold: f64) -> Result<Self> {
        self.threshold = check::threshold("resource.threshold", threshold)?;
        Ok(self)
    }

    /// Checks every field against the ranges of docs/model.md section 2; errors name the
    /// bare field (`beta = 1.5 ...`): whoever holds the resource adds its place with
    /// [`AimdError::within`](crate::AimdError::within) (e.g. `resources[1]`).
    pub fn validate(&self) -> Result<()> {
        // Names are repeated on every output row: the same limit as run names.
        if self.name.trim().is_empty() || self.name.chars().count() > MAX_NAME_CHARS {
            return Err(crate::AimdError::parameter(
                "name",
                format!("{:?}", self.name),
                format!("a non-empty name of at most {MAX_NAME_CHARS} characters"),
            ));
        }
        check::positive("capacity", self.capacity)?;
        check::positive("alpha", self.alpha)?;
        check::beta("beta", self.beta)?;
        check::positive("gamma_norm", self.gamma_norm)?;
        check::threshold("threshold", self.threshold)?;
        Ok(())
    }

    /// The total demand above which the control unit sends a capacity event.
    pub fn event_level(&self) -> f64 {
        self.threshold * self.capacity
    }

    /// The three resources of the paper's experiment (docs/model.md section 5): RAM (GB),
    /// CPU (GHz), disk (units of 10 GB), with `gamma = 1`.
    pub fn paper() -> Vec<Resource> {
        let g = 1.0 / 90.0;
        vec![
            Resource::new("RAM", 32.0, 0.025, 0.7, g).expect("paper parameters are valid"),
            Resource::new("CPU", 20.0, 0.02, 0.85, g).expect("paper parameters are valid"),
            Resource::new("disk", 25.0, 0.0225, 0.75, g).expect("paper parameters are valid"),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_have_the_run_names_length_limit_and_errors_quote_a_prefix() {
        assert!(Resource::new("é".repeat(MAX_NAME_CHARS), 1.0, 0.1, 0.5, 0.1).is_ok());
        let e = Resource::new("r".repeat(MAX_NAME_CHARS + 1), 1.0, 0.1, 0.5, 0.1)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("resource.name = \"rrr") && e.contains("at most 100 characters"),
            "{e}"
        );
        let e = Resource::new("r".repeat(1 << 20), 1.0, 0.1, 0.5, 0.1)
            .unwrap_err()
            .to_string();
        assert!(e.len() < 200 && e.contains("(1048578 bytes)"), "{e}");
    }
}
