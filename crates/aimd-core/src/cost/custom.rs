//! The open slot: cost families implemented outside the engine (for example in Python).

use super::{Cost, Gradient};

/// A user-supplied cost family, evaluated through the same block traits as the native
/// ones. The engine calls it with large blocks, from one thread at a time.
///
/// ```
/// # use aimd_core::{Columns, ColumnsMut, Cost, CustomCost, Gradient, Result};
/// # use std::ops::Range;
/// /// f_i(x) = sum_j (i + 1) x_j^2
/// struct Weighted { n: usize, m: usize }
/// impl Cost for Weighted {
///     fn cost_block(&self, agents: Range<usize>, x: Columns<'_>, out: &mut [f64]) -> Result<()> {
///         for (r, i) in agents.enumerate() {
///             out[r] = (0..self.m).map(|j| (i + 1) as f64 * x.get(r, j).powi(2)).sum();
///         }
///         Ok(())
///     }
/// }
/// impl Gradient for Weighted {
///     fn gradient_block(&self, agents: Range<usize>, x: Columns<'_>, mut out: ColumnsMut<'_>) -> Result<()> {
///         for (r, i) in agents.enumerate() {
///             for j in 0..self.m { out.set(r, j, 2.0 * (i + 1) as f64 * x.get(r, j)); }
///         }
///         Ok(())
///     }
///     fn gradient_ratio_at_zero(&self, agent: usize, _j: usize, _x: Columns<'_>) -> Option<f64> {
///         Some(2.0 * (agent + 1) as f64)
///     }
/// }
/// impl CustomCost for Weighted {
///     fn n_agents(&self) -> usize { self.n }
///     fn n_resources(&self) -> usize { self.m }
/// }
/// let f = Weighted { n: 2, m: 1 };
/// let mut g = [0.0; 2];
/// f.gradient_block(0..2, Columns::new(&[1.0, 1.0], 2), ColumnsMut::new(&mut g, 2))?;
/// assert_eq!(g, [2.0, 4.0]);
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
pub trait CustomCost: Cost + Gradient + Send + Sync {
    /// Number of agents.
    fn n_agents(&self) -> usize;
    /// Number of resources.
    fn n_resources(&self) -> usize;
}
