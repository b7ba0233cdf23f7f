//! A transport that loses frames on purpose, for the tests: each frame sent and each frame
//! received is dropped with a fixed probability, from a seeded generator (the same losses
//! for the same seed and traffic).

use super::{Batch, Transport};
use std::io;
use std::time::Instant;

/// Wraps a transport and drops a fraction of its frames.
pub struct Lossy {
    inner: Box<dyn Transport>,
    /// Probability of dropping a frame, in `[0, 1]`.
    rate: f64,
    state: u64,
    kept: Batch,
    dropped: u64,
    /// Whether frames sent are dropped too (else only frames received).
    sending: bool,
}

impl std::fmt::Debug for Lossy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Lossy")
            .field("rate", &self.rate)
            .field("dropped", &self.dropped)
            .finish()
    }
}

impl Lossy {
    /// Drops each frame of `inner` (sent or received) with probability `rate`.
    pub fn new(inner: Box<dyn Transport>, rate: f64, seed: u64) -> Self {
        Self {
            inner,
            rate: rate.clamp(0.0, 1.0),
            state: seed,
            kept: Batch::new(),
            dropped: 0,
            sending: true,
        }
    }

    /// Drops frames received only (an agent that misses bits but whose reports arrive).
    pub fn receiving_only(mut self) -> Self {
        self.sending = false;
        self
    }

    /// Frames dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// A uniform draw in `[0, 1)` (splitmix64).
    fn uniform(&mut self) -> f64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn lose(&mut self) -> bool {
        let lost = self.uniform() < self.rate;
        self.dropped += u64::from(lost);
        lost
    }
}

impl Transport for Lossy {
    fn endpoints(&self) -> usize {
        self.inner.endpoints()
    }

    fn describe(&self) -> String {
        format!("{} losing {} of its frames", self.inner.describe(), self.rate)
    }

    fn broadcasts(&self) -> bool {
        self.inner.broadcasts()
    }

    fn link_up_since(&self) -> Option<Instant> {
        self.inner.link_up_since()
    }

    fn send(&mut self, out: &Batch) -> io::Result<()> {
        self.kept.clear();
        for item in out.items() {
            if !self.sending || !self.lose() {
                self.kept.push(item.endpoint, item.peer, out.bytes(item));
            }
        }
        let kept = std::mem::take(&mut self.kept);
        let r = self.inner.send(&kept);
        self.kept = kept;
        r
    }

    fn recv(&mut self, into: &mut Batch, deadline: Instant) -> io::Result<()> {
        let before = into.items().len();
        loop {
            self.inner.recv(into, deadline)?;
            let mut i = 0;
            let mut drops = vec![false; into.items().len()];
            for d in drops.iter_mut().skip(before) {
                *d = self.lose();
            }
            into.retain(|_| {
                i += 1;
                !drops[i - 1]
            });
            if into.items().len() > before || Instant::now() >= deadline {
                return Ok(());
            }
        }
    }
}
