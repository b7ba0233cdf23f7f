//! The control unit of Algorithm 1: it sees only the total demand per resource and emits
//! one bit per resource per step; its [`ControlPolicy`] decides the event levels.

use super::policy::Integral;
use crate::model::control::ControlPolicy;
use crate::model::resource::Resource;

/// Algorithm 1 of the paper: `S_j = 1` when the total demand exceeds `gamma_j * C_j`.
///
/// The thresholds `gamma_j` are fixed (the paper) or moved by an integral controller after
/// every observation ([`ControlPolicy::Integral`], see [`with_policy`](Self::with_policy)).
#[derive(Debug, Clone)]
pub struct ControlUnit {
    levels: Vec<f64>,
    bits: Vec<bool>,
    bits_sent: Vec<u64>,
    /// The current threshold factors `gamma_j` (`levels[j] = thresholds[j] * C_j`).
    thresholds: Vec<f64>,
    /// Present only under [`ControlPolicy::Integral`]: the fixed policy pays nothing.
    integral: Option<Integral>,
}

impl ControlUnit {
    /// A control unit for these resources, with no bits sent yet.
    ///
    /// ```
    /// # use aimd_core::{ControlUnit, Resource};
    /// let mut cu = ControlUnit::new(&Resource::paper());
    /// assert_eq!(cu.observe(&[33.0, 19.0, 25.0]), &[true, false, false]); // 25 is not > 25
    /// assert_eq!(cu.bits_sent(), &[1, 0, 0]);
    /// ```
    pub fn new(resources: &[Resource]) -> Self {
        Self {
            levels: resources.iter().map(Resource::event_level).collect(),
            bits: vec![false; resources.len()],
            bits_sent: vec![0; resources.len()],
            thresholds: resources.iter().map(|r| r.threshold).collect(),
            integral: None,
        }
    }

    /// A control unit for these resources under `policy` (assumed validated, see
    /// [`ControlPolicy::validate`]). [`ControlPolicy::Fixed`] is exactly [`new`](Self::new);
    /// under [`ControlPolicy::Integral`] each threshold starts from the resource's threshold
    /// clamped into `[min_threshold, max_threshold]` and moves after every observation.
    ///
    /// ```
    /// # use aimd_core::{ControlPolicy, ControlUnit, Resource};
    /// let r = Resource::new("r", 10.0, 1.0, 0.5, 1.0)?;
    /// let mut cu = ControlUnit::with_policy(&[r], &ControlPolicy::integral(0.1));
    /// assert_eq!(cu.observe(&[12.0]), &[true]); // 12 > 1.0 * 10, then gamma -= 0.1 * 0.2
    /// assert!((cu.thresholds()[0] - 0.98).abs() < 1e-15);
    /// assert_eq!(cu.observe(&[9.9]), &[true]); // 9.9 > 9.8
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn with_policy(resources: &[Resource], policy: &ControlPolicy) -> Self {
        let mut unit = Self::new(resources);
        if let Some(rule) = Integral::new(policy, resources) {
            rule.start(&mut unit.thresholds, &mut unit.levels);
            unit.integral = Some(rule);
        }
        unit
    }

    /// Observes the total demand of every resource and returns the bits it broadcasts.
    pub fn observe(&mut self, total_demand: &[f64]) -> &[bool] {
        for ((bit, sent), (&total, &level)) in self
            .bits
            .iter_mut()
            .zip(self.bits_sent.iter_mut())
            .zip(total_demand.iter().zip(&self.levels))
        {
            *bit = total > level;
            *sent += u64::from(*bit);
        }
        if let Some(ctl) = &self.integral {
            ctl.update(total_demand, &mut self.thresholds, &mut self.levels);
        }
        &self.bits
    }

    /// The current threshold factors `gamma_j`: those that will decide the next bits
    /// (fixed, or as last moved by the integral controller).
    pub fn thresholds(&self) -> &[f64] {
        &self.thresholds
    }

    /// One-bits broadcast so far per resource: the communication cost.
    pub fn bits_sent(&self) -> &[u64] {
        &self.bits_sent
    }

    /// The event levels `gamma_j * C_j` that will decide the next bits.
    pub fn levels(&self) -> &[f64] {
        &self.levels
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threshold_scales_level() {
        let r = Resource::new("r", 10.0, 1.0, 0.5, 1.0)
            .unwrap()
            .with_threshold(0.9)
            .unwrap();
        let mut cu = ControlUnit::new(&[r]);
        assert_eq!(cu.observe(&[9.5]), &[true]);
        assert_eq!(cu.observe(&[9.0]), &[false]);
        assert_eq!(cu.bits_sent(), &[1]);
    }
}
