//! The integral rule of [`ControlPolicy::Integral`] as the control unit runs it; the policy
//! itself, its parameters and their validation, is a setting (model/control.rs).

use crate::model::control::ControlPolicy;

/// The integral rule of [`ControlPolicy::Integral`], as the control unit runs it: the
/// policy's parameters. The capacities it divides the excess by are those in force at the
/// observed step, given with each update: when the capacity moves, the controller still
/// integrates the relative excess `(total_j(k) - C_j(k)) / C_j(k)` into the dimensionless
/// factor `gamma_j`, and the event level `gamma_j * C_j(k+1)` follows the capacity at once.
#[derive(Debug, Clone)]
pub(super) struct Integral {
    gain: f64,
    min: f64,
    max: f64,
}

impl Integral {
    /// The rule of `policy` for these resources, `None` under [`ControlPolicy::Fixed`].
    pub(super) fn new(policy: &ControlPolicy) -> Option<Self> {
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
            }),
        }
    }

    /// `gamma_j(0)`: the resources' thresholds clamped into `[min_threshold, max_threshold]`,
    /// and the event levels `gamma_j(0) * C_j`.
    pub(super) fn start(&self, capacities: &[f64], thresholds: &mut [f64], levels: &mut [f64]) {
        for ((t, level), &c) in thresholds.iter_mut().zip(levels.iter_mut()).zip(capacities) {
            *t = t.clamp(self.min, self.max);
            *level = *t * c;
        }
    }

    /// One step of `gamma_j <- clamp(gamma_j - gain * (total_j - C_j) / C_j, min, max)`.
    pub(super) fn update(&self, total_demand: &[f64], capacities: &[f64], thresholds: &mut [f64], levels: &mut [f64]) {
        for (((t, level), &total), &c) in thresholds
            .iter_mut()
            .zip(levels.iter_mut())
            .zip(total_demand)
            .zip(capacities)
        {
            let excess = (total - c) / c;
            *t = (*t - self.gain * excess).clamp(self.min, self.max);
            *level = *t * c;
        }
    }
}
