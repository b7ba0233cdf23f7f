//! The integral rule of [`ControlPolicy::Integral`] as the control unit runs it; the policy
//! itself, its parameters and their validation, is a setting (model/control.rs).

use crate::model::control::ControlPolicy;
use crate::model::resource::Resource;

/// The integral rule of [`ControlPolicy::Integral`], as the control unit runs it: the
/// policy's parameters and the capacities it divides the excess by.
#[derive(Debug, Clone)]
pub(super) struct Integral {
    gain: f64,
    min: f64,
    max: f64,
    capacities: Vec<f64>,
}

impl Integral {
    /// The rule of `policy` for these resources, `None` under [`ControlPolicy::Fixed`].
    pub(super) fn new(policy: &ControlPolicy, resources: &[Resource]) -> Option<Self> {
        match *policy {
            ControlPolicy::Fixed => None,
            ControlPolicy::Integral {
                gain,
                min_threshold,
                max_threshold,
            } => Some(Self {
                gain,
                min: min_threshold,
                max: max_threshold,
                capacities: resources.iter().map(|r| r.capacity).collect(),
            }),
        }
    }

    /// `gamma_j(0)`: the resources' thresholds clamped into `[min_threshold, max_threshold]`,
    /// and the event levels `gamma_j(0) * C_j`.
    pub(super) fn start(&self, thresholds: &mut [f64], levels: &mut [f64]) {
        for ((t, level), &c) in thresholds.iter_mut().zip(levels.iter_mut()).zip(&self.capacities) {
            *t = t.clamp(self.min, self.max);
            *level = *t * c;
        }
    }

    /// One step of `gamma_j <- clamp(gamma_j - gain * (total_j - C_j) / C_j, min, max)`.
    pub(super) fn update(&self, total_demand: &[f64], thresholds: &mut [f64], levels: &mut [f64]) {
        for (((t, level), &total), &c) in thresholds
            .iter_mut()
            .zip(levels.iter_mut())
            .zip(total_demand)
            .zip(&self.capacities)
        {
            let excess = (total - c) / c;
            *t = (*t - self.gain * excess).clamp(self.min, self.max);
            *level = *t * c;
        }
    }
}
