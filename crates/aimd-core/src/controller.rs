//! How the control unit sets its event levels: fixed thresholds `gamma_j * C_j` (the paper),
//! or an adaptive rule (issue 8: an integral controller that holds capacity).

use crate::error::Result;
use serde::{Deserialize, Serialize};

/// The control unit's threshold policy.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum ControlPolicy {
    /// Fixed levels `gamma_j * C_j` from the resources (the paper's control unit).
    #[default]
    Fixed,
}

impl ControlPolicy {
    /// Checks the policy's parameters.
    pub fn validate(&self) -> Result<()> {
        Ok(())
    }
}
