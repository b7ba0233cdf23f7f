//! The control unit and the signal path from it to the agents.
//!
//! This is the seam of the system: the control unit sees only the total demand per
//! resource and emits one bit per resource per step; the [`SignalPath`] carries those bits
//! to the agents, who see nothing else. Delay is modelled here; message loss and agents
//! joining or leaving will be injected here too.

use crate::controller::ControlPolicy;
use crate::resource::Resource;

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

/// State of the integral controller.
#[derive(Debug, Clone)]
struct Integral {
    gain: f64,
    min: f64,
    max: f64,
    capacities: Vec<f64>,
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
        match *policy {
            ControlPolicy::Fixed => {}
            ControlPolicy::Integral {
                gain,
                min_threshold,
                max_threshold,
            } => {
                let capacities: Vec<f64> = resources.iter().map(|r| r.capacity).collect();
                for ((t, level), &c) in unit.thresholds.iter_mut().zip(&mut unit.levels).zip(&capacities) {
                    *t = t.clamp(min_threshold, max_threshold);
                    *level = *t * c;
                }
                unit.integral = Some(Integral {
                    gain,
                    min: min_threshold,
                    max: max_threshold,
                    capacities,
                });
            }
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

impl Integral {
    /// One step of `gamma_j <- clamp(gamma_j - gain * (total_j - C_j) / C_j, min, max)`.
    fn update(&self, total_demand: &[f64], thresholds: &mut [f64], levels: &mut [f64]) {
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

/// Carries the control unit's bits to the agents with a fixed delay of `d` steps: the bits
/// transmitted at step `k` are delivered at step `k + d`; before step `d` agents receive 0.
#[derive(Debug, Clone)]
pub struct SignalPath {
    delay: usize,
    depth: usize,
    m: usize,
    ring: Vec<bool>,
    transmitted: u64,
    silence: Vec<bool>,
}

impl SignalPath {
    /// A path for `m` resources with delay `d`.
    ///
    /// ```
    /// # use aimd_core::SignalPath;
    /// let mut path = SignalPath::new(1, 1);
    /// path.transmit(&[true]);
    /// assert_eq!(path.deliver(), &[false]); // S(0) = 0
    /// path.transmit(&[false]);
    /// assert_eq!(path.deliver(), &[true]); // the bit sent one step earlier
    /// ```
    pub fn new(m: usize, delay: usize) -> Self {
        Self::with_extra_delay(m, delay, 0)
    }

    /// A path that can also deliver bits up to `max_extra` steps later than `delay`, for
    /// agents that hear the broadcast late ([`deliver_late`](Self::deliver_late)).
    pub fn with_extra_delay(m: usize, delay: usize, max_extra: usize) -> Self {
        let depth = delay + max_extra + 1;
        Self {
            delay,
            depth,
            m,
            ring: vec![false; depth * m],
            transmitted: 0,
            silence: vec![false; m],
        }
    }

    /// Sends this step's bits into the path.
    pub fn transmit(&mut self, bits: &[bool]) {
        let slot = (self.transmitted % self.depth as u64) as usize;
        self.ring[slot * self.m..(slot + 1) * self.m].copy_from_slice(bits);
        self.transmitted += 1;
    }

    /// The bits the agents act on now: those transmitted `delay` transmissions ago.
    pub fn deliver(&self) -> &[bool] {
        self.deliver_late(0)
    }

    /// The bits an agent `extra` steps late acts on now: those transmitted `delay + extra`
    /// transmissions ago (0 before any was). `extra` must not exceed the path's `max_extra`.
    pub fn deliver_late(&self, extra: usize) -> &[bool] {
        let k = self.transmitted; // bits of steps 0..k-1 are in; this is step k-1
        let lag = (self.delay + extra) as u64;
        debug_assert!(extra < self.depth - self.delay, "extra delay beyond the path's depth");
        if k < lag + 1 {
            return &self.silence;
        }
        let slot = ((k - 1 - lag) % self.depth as u64) as usize;
        &self.ring[slot * self.m..(slot + 1) * self.m]
    }

    /// The delay `d`.
    pub fn delay(&self) -> usize {
        self.delay
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn late_agents_hear_older_bits() {
        let mut p = SignalPath::with_extra_delay(1, 1, 3);
        let sent: Vec<bool> = (0..30u32).map(|k| k % 5 < 2).collect();
        for (k, &b) in sent.iter().enumerate() {
            p.transmit(&[b]);
            for extra in 0..=3usize {
                let want = k > extra && sent[k - 1 - extra];
                assert_eq!(p.deliver_late(extra), &[want], "step {k}, extra {extra}");
            }
        }
    }

    #[test]
    fn delays_are_exact() {
        for d in 0..5usize {
            let mut p = SignalPath::new(2, d);
            let sent: Vec<[bool; 2]> = (0..20u32).map(|k| [k % 3 == 0, k % 2 == 1]).collect();
            for (k, bits) in sent.iter().enumerate() {
                p.transmit(bits);
                let want = if k >= d { sent[k - d] } else { [false, false] };
                assert_eq!(p.deliver(), &want, "d = {d}, step {k}");
            }
        }
    }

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
