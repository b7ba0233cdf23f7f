//! A fingerprint of the costs and capacities an optimum was solved for, so that an
//! optimum handed to another scenario's run is refused instead of silently measuring the
//! run against the wrong `x*`.
//!
//! FNV-1a over 64-bit words: stable across builds and platforms (unlike the standard
//! library's hasher), so a serialized [`Optimum`](super::Optimum) can still be checked, and
//! one multiply per word keeps it at a few milliseconds for a million agents.

use crate::cost::CostModel;
use std::sync::Arc;

const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const PRIME: u64 = 0x0000_0100_0000_01b3;

struct Fnv(u64);

impl Fnv {
    fn word(&mut self, w: u64) {
        self.0 = (self.0 ^ w).wrapping_mul(PRIME);
    }
    fn f64s(&mut self, v: impl ExactSizeIterator<Item = f64>) {
        self.word(v.len() as u64);
        for x in v {
            // +0.0 and -0.0 are the same cost.
            self.word((x + 0.0).to_bits());
        }
    }
}

/// The fingerprint of `cost` with capacities `caps`: equal for equal data. Custom costs
/// are opaque, so theirs identifies the cost object itself (the same object, not merely
/// equal code).
pub fn fingerprint(cost: &CostModel, caps: &[f64]) -> u64 {
    let mut h = Fnv(OFFSET);
    h.word(cost.n_agents() as u64);
    h.f64s(caps.iter().copied());
    match cost {
        CostModel::Separable(c) => {
            h.word(1);
            for j in 0..c.n_resources() {
                for p in c.powers(j) {
                    h.word(p.to_bits());
                    h.f64s(
                        c.coefficients(j, p)
                            .expect("every listed power has coefficients")
                            .iter(),
                    );
                }
                h.word(u64::MAX);
            }
        }
        CostModel::Quadratic(c) => {
            h.word(2);
            for i in 0..c.n_agents() {
                h.f64s(c.q_matrix(i).iter().copied());
            }
            for j in 0..c.n_resources() {
                for i in 0..c.n_agents() {
                    h.word((c.q_linear(i, j) + 0.0).to_bits());
                }
            }
        }
        CostModel::Custom(c) => {
            h.word(3);
            h.word(Arc::as_ptr(c).cast::<()>() as usize as u64);
        }
    }
    h.0
}
