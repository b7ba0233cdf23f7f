//! The control unit of Algorithm 1: it sees only the total demand per resource and emits
//! one bit per resource per step; its [`ControlPolicy`] decides the event levels.

use super::policy::Integral;
use crate::model::capacity::{CapacitySchedule, Cursor};
use crate::model::control::ControlPolicy;
use crate::model::resource::Resource;
use std::sync::Arc;

/// Algorithm 1 of the paper: `S_j = 1` when the total demand exceeds `gamma_j * C_j`.
///
/// The thresholds `gamma_j` are fixed (the paper) or moved by an integral controller after
/// every observation ([`ControlPolicy::Integral`], see [`with_policy`](Self::with_policy)).
/// The capacities are the resources' `C_j`, or move with the step: the `k`-th observation
/// (of `x(k)`) compares with `gamma_j * C_j(k)` ([`with_capacity`](Self::with_capacity),
/// docs/model.md section 2.3), or with what [`set_capacity`](Self::set_capacity) last set.
#[derive(Debug, Clone)]
pub struct ControlUnit {
    levels: Vec<f64>,
    bits: Vec<bool>,
    bits_sent: Vec<u64>,
    /// The current threshold factors `gamma_j` (`levels[j] = thresholds[j] * C_j`).
    thresholds: Vec<f64>,
    /// Present only under [`ControlPolicy::Integral`]: the fixed policy pays nothing.
    integral: Option<Integral>,
    /// The capacities the last observation compared with (`C_j(k)`).
    capacities: Vec<f64>,
    /// Present only when the capacities move: constant ones pay nothing per step.
    schedule: Option<Cursor>,
    /// Observations so far: the next one is of `x(observed)`.
    observed: u64,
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
            capacities: resources.iter().map(|r| r.capacity).collect(),
            schedule: None,
            observed: 0,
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
        if let Some(rule) = Integral::new(policy) {
            rule.start(&unit.capacities, &mut unit.thresholds, &mut unit.levels);
            unit.integral = Some(rule);
        }
        unit
    }

    /// The same unit with capacities that move with the step: the observation of `x(k)`
    /// compares with `gamma_j * C_j(k)` of `schedule`. A constant schedule changes nothing
    /// (the unit keeps its levels and reads no schedule).
    ///
    /// ```
    /// # use aimd_core::{CapacitySchedule, ControlUnit, Knot, Resource};
    /// # use std::sync::Arc;
    /// let r = Resource::new("r", 10.0, 1.0, 0.5, 1.0)?;
    /// let drop = CapacitySchedule::from_knots(vec![vec![Knot { step: 1, value: 7.0, ramp: false }]], None)?;
    /// let mut cu = ControlUnit::new(&[r]).with_capacity(Arc::new(drop));
    /// assert_eq!(cu.observe(&[8.0]), &[false]); // x(0): 8 is not > C(0) = 10
    /// assert_eq!(cu.observe(&[8.0]), &[true]); // x(1): 8 > C(1) = 7
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn with_capacity(mut self, schedule: Arc<CapacitySchedule>) -> Self {
        if !schedule.is_constant() {
            self.schedule = Some(Cursor::new(schedule, self.capacities.clone()));
        }
        self
    }

    /// Sets the capacities the next observations compare with (a live control unit's
    /// measured headroom), `capacities` finite and `> 0`, one per resource; it replaces a
    /// schedule. Returns `false`, changing nothing, for values that are not.
    pub fn set_capacity(&mut self, capacities: &[f64]) -> bool {
        if capacities.len() != self.capacities.len() || !capacities.iter().all(|c| c.is_finite() && *c > 0.0) {
            return false;
        }
        self.schedule = None;
        self.capacities.copy_from_slice(capacities);
        self.rescale_levels();
        true
    }

    /// The event levels `gamma_j * C_j` of the current thresholds and capacities.
    fn rescale_levels(&mut self) {
        for ((l, &t), &c) in self.levels.iter_mut().zip(&self.thresholds).zip(&self.capacities) {
            *l = t * c;
        }
    }

    /// The capacities the last observation compared with (before any: the resources' `C_j`,
    /// or the last [`set_capacity`](Self::set_capacity)).
    pub fn capacities(&self) -> &[f64] {
        &self.capacities
    }

    /// Observes the total demand of every resource and returns the bits it broadcasts.
    pub fn observe(&mut self, total_demand: &[f64]) -> &[bool] {
        // Levels are `gamma_j * C_j`: they change with the capacities, or with gamma_j,
        // which only the integral rule moves (and then sets the level itself).
        if let Some(cursor) = self.schedule.as_mut()
            && cursor.fill(self.observed, &mut self.capacities)
        {
            self.rescale_levels();
        }
        self.observed += 1;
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
            ctl.update(total_demand, &self.capacities, &mut self.thresholds, &mut self.levels);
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
