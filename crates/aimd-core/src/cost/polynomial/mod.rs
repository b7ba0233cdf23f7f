//! Separable polynomial costs `f_i(x) = sum_j sum_t c_ijt x_ij^p_t` with `c >= 0`, real
//! `p >= 1`, stored per resource as a few "power slots" shared by all agents.
//!
//! Layout: for resource `j` the distinct powers that appear anywhere in that resource are
//! the slots; slot `s` stores one coefficient per agent, contiguous (`coef[s*n + i]`, zero
//! where the agent has no such term). The gradient of a block is then one vectorisable
//! loop per slot, with the exponent fixed for the whole loop.
//!
//! A family may instead hold one compact code per agent (the tourist population,
//! [`Tourist::costs`](crate::Tourist::costs)): every slot then looks its agent's coefficient
//! up in a small table by a field of that code, the very `f64` it would have stored, so the
//! two storages compute bit for bit the same (4 bytes per agent instead of 8 per slot).

mod family;
mod reading;
mod storage;
#[cfg(test)]
mod tests;

pub use family::SeparablePolynomial;
pub(crate) use storage::{CodeField, DENSE_FUSED_MAX_AGENTS, check_span};
pub use storage::{Coefficients, MAX_POWERS_PER_RESOURCE, Term};
