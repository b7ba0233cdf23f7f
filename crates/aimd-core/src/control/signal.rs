//! The path from the control unit to the agents: a fixed delay of `d` steps (and up to
//! `max_extra` more for agents that hear the broadcast late, see [`crate::Channel`]).

/// Carries the control unit's bits to the agents with a fixed delay of `d` steps: the bits
/// transmitted at step `k` are delivered at step `k + d`; before step `d` agents receive 0.
#[derive(Debug, Clone)]
pub struct SignalPath {
    delay: usize,
    depth: usize,
    m: usize,
    ring: Vec<bool>,
    transmitted: u64,
    /// `transmitted % depth`, kept as the count moves: the slot the next bits go to (no
    /// division per step).
    next: usize,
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
            next: 0,
            silence: vec![false; m],
        }
    }

    /// Sends this step's bits into the path.
    pub fn transmit(&mut self, bits: &[bool]) {
        let slot = self.next;
        self.ring[slot * self.m..(slot + 1) * self.m].copy_from_slice(bits);
        self.transmitted += 1;
        self.next = if slot + 1 == self.depth { 0 } else { slot + 1 };
    }

    /// The slot `(next + shift) % depth` for `shift < depth`: one conditional subtraction.
    #[inline]
    fn slot(&self, shift: usize) -> usize {
        let s = self.next + shift;
        if s >= self.depth { s - self.depth } else { s }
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
        let slot = if lag < self.depth as u64 {
            // Transmission k - 1 - lag: `1 + lag <= depth` back from the next slot.
            self.slot(self.depth - 1 - lag as usize)
        } else {
            // Beyond the documented range: the slot that transmission went to, long overwritten.
            ((k - 1 - lag) % self.depth as u64) as usize
        };
        &self.ring[slot * self.m..(slot + 1) * self.m]
    }

    /// The bits [`deliver`](Self::deliver) will give `i` steps from now, asked before this
    /// step's transmission: with `i < delay` they were transmitted already (the bits of the
    /// next `delay` steps are known, which lets the engine advance a block of them in one
    /// pass over memory).
    pub(crate) fn ahead(&self, i: usize) -> &[bool] {
        debug_assert!(i < self.delay, "the bits {i} steps ahead are not sent yet");
        let at = self.transmitted + i as u64; // the transmission count when they are delivered
        let lag = self.delay as u64;
        if at < lag {
            return &self.silence;
        }
        // Transmission `at - lag`: `delay - i <= depth` back from the next slot.
        let slot = self.slot(self.depth - (self.delay - i));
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

    /// What `ahead(i)` promises before a step is what `deliver` gives `i` steps later.
    #[test]
    fn bits_ahead_are_the_bits_delivered_later() {
        for d in 1..6usize {
            let mut p = SignalPath::with_extra_delay(2, d, 2);
            let sent: Vec<[bool; 2]> = (0..40u32).map(|k| [k % 3 == 0, k % 5 < 2]).collect();
            let mut promised: Vec<Vec<[bool; 2]>> = vec![Vec::new(); 60];
            for (k, bits) in sent.iter().enumerate() {
                for i in 0..d {
                    let a = p.ahead(i);
                    promised[k + i].push([a[0], a[1]]);
                }
                p.transmit(bits);
                let got = [p.deliver()[0], p.deliver()[1]];
                assert!(!promised[k].is_empty());
                for want in &promised[k] {
                    assert_eq!(&got, want, "d = {d}, step {k}");
                }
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
}
