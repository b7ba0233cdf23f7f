//! The control unit and the signal path from it to the agents.
//!
//! This is the seam of the system: the control unit sees only the total demand per
//! resource and emits one bit per resource per step; the [`SignalPath`] carries those bits
//! to the agents, who see nothing else. Delay is modelled here; message loss and agents
//! joining or leaving will be injected here too.

use crate::resource::Resource;

/// Algorithm 1 of the paper: `S_j = 1` when the total demand exceeds `gamma_j * C_j`.
#[derive(Debug, Clone)]
pub struct ControlUnit {
    levels: Vec<f64>,
    bits: Vec<bool>,
    bits_sent: Vec<u64>,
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
        }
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
        &self.bits
    }

    /// One-bits broadcast so far per resource: the communication cost.
    pub fn bits_sent(&self) -> &[u64] {
        &self.bits_sent
    }

    /// The event levels `gamma_j * C_j`.
    pub fn levels(&self) -> &[f64] {
        &self.levels
    }
}

/// Carries the control unit's bits to the agents with a fixed delay of `d` steps: the bits
/// transmitted at step `k` are delivered at step `k + d`; before step `d` agents receive 0.
#[derive(Debug, Clone)]
pub struct SignalPath {
    delay: usize,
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
        Self {
            delay,
            m,
            ring: vec![false; (delay + 1) * m],
            transmitted: 0,
            silence: vec![false; m],
        }
    }

    /// Sends this step's bits into the path.
    pub fn transmit(&mut self, bits: &[bool]) {
        let slot = (self.transmitted % (self.delay as u64 + 1)) as usize;
        self.ring[slot * self.m..(slot + 1) * self.m].copy_from_slice(bits);
        self.transmitted += 1;
    }

    /// The bits the agents act on now: those transmitted `delay` transmissions ago.
    pub fn deliver(&self) -> &[bool] {
        let k = self.transmitted; // bits of steps 0..k-1 are in; this is step k-1
        if k < self.delay as u64 + 1 {
            return &self.silence;
        }
        let slot = ((k - 1 - self.delay as u64) % (self.delay as u64 + 1)) as usize;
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
