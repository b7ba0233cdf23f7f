//! Cost functions: one small trait per capability, evaluated over blocks of agents.
//!
//! The engine never calls a cost per agent: it hands a block of agents (slices of their
//! points, one per resource) to [`Cost::cost_block`] or [`Gradient::gradient_block`] and
//! gets a block of values back. Built-in families are static types dispatched once per
//! block through [`CostModel`]; a user-defined family (e.g. written in Python) plugs in
//! behind the same traits as [`CostModel::Custom`].

pub(crate) mod blocks;
mod custom;
mod polynomial;
pub(crate) mod powers;
mod quadratic;
mod terms_csv;
mod tourist;

pub use custom::CustomCost;
pub use polynomial::{Coefficients, MAX_POWERS_PER_RESOURCE, SeparablePolynomial, Term};
pub use quadratic::CoupledQuadratic;
pub use terms_csv::{read_terms_csv, read_terms_csv_span, write_terms_csv};
pub(crate) use terms_csv::{read_terms_csv_over, read_terms_csv_span_over};
pub use tourist::{Tourist, TouristType};

use crate::columns::{Columns, ColumnsMut};
use crate::error::Result;
use std::ops::Range;
use std::sync::Arc;

/// Evaluates the private costs `f_i(x_i)` of a block of agents.
///
/// ```
/// # use aimd_core::{Columns, Cost, SeparablePolynomial, Term};
/// // Two agents, one resource: f_0(x) = x^2, f_1(x) = 3 x^2.
/// let f = SeparablePolynomial::from_terms(2, 1, &[
///     Term { agent: 0, resource: 0, coef: 1.0, power: 2.0 },
///     Term { agent: 1, resource: 0, coef: 3.0, power: 2.0 },
/// ])?;
/// let x = [2.0, 1.0];
/// let mut out = [0.0; 2];
/// f.cost_block(0..2, Columns::new(&x, 2), &mut out)?;
/// assert_eq!(out, [4.0, 3.0]);
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
pub trait Cost {
    /// Writes `f_i(x_i)` for every agent `i` in `agents` into `out` (`out.len() ==
    /// agents.len()`); `x` holds their points, one column per resource.
    fn cost_block(&self, agents: Range<usize>, x: Columns<'_>, out: &mut [f64]) -> Result<()>;
}

/// Evaluates the gradients `grad f_i(x_i)` of a block of agents.
///
/// ```
/// # use aimd_core::{Columns, ColumnsMut, Gradient, SeparablePolynomial, Term};
/// // One agent, two resources: f(x) = x_0^2 + x_1^3.
/// let f = SeparablePolynomial::from_terms(1, 2, &[
///     Term { agent: 0, resource: 0, coef: 1.0, power: 2.0 },
///     Term { agent: 0, resource: 1, coef: 1.0, power: 3.0 },
/// ])?;
/// let x = [3.0, 2.0];
/// let mut g = [0.0; 2];
/// f.gradient_block(0..1, Columns::new(&x, 1), ColumnsMut::new(&mut g, 1))?;
/// assert_eq!(g, [6.0, 12.0]);
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
pub trait Gradient {
    /// Writes `d f_i / d x_ij` at `x_i` for every agent in `agents` and every resource `j`
    /// into column `j` of `out`.
    fn gradient_block(&self, agents: Range<usize>, x: Columns<'_>, out: ColumnsMut<'_>) -> Result<()>;

    /// `lim_{x_ij -> 0+} (d f_i / d x_ij) / x_ij` with the agent's other coordinates at
    /// `x_i`, where that limit is finite (docs/model.md section 2, the `xbar = 0` rule), `None`
    /// where it is infinite or unknown (the engine then uses `lambda = 1`).
    fn gradient_ratio_at_zero(&self, agent: usize, resource: usize, x: Columns<'_>) -> Option<f64>;
}

/// Costs that are a sum over resources of one-dimensional pieces, `f_i(x) = sum_j
/// f_ij(x_ij)`: the gradient along resource `j` depends on `x_ij` alone, so it can be
/// computed one column at a time (the engine's fused fast path) and the optimum has an
/// exact price-search method.
///
/// ```
/// # use aimd_core::{SeparableCost, SeparablePolynomial, Term};
/// let f = SeparablePolynomial::from_terms(1, 1, &[
///     Term { agent: 0, resource: 0, coef: 2.0, power: 3.0 },
/// ])?;
/// assert_eq!(f.piece_derivative(0, 0, 1.0), 6.0);   // 2 * 3 * x^2
/// assert_eq!(f.piece_second_derivative(0, 0, 1.0), 12.0);
/// let mut g = [0.0; 2];
/// f.partial_column(0, 0..1, &[2.0], &mut g[..1]);
/// assert_eq!(g[0], 24.0);
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
pub trait SeparableCost {
    /// Writes `f_ij'(x[i - agents.start])` for resource `j` into `out`.
    fn partial_column(&self, resource: usize, agents: Range<usize>, x: &[f64], out: &mut [f64]);
    /// `f_ij(x)`.
    fn piece_cost(&self, agent: usize, resource: usize, x: f64) -> f64;
    /// `f_ij'(x)`.
    fn piece_derivative(&self, agent: usize, resource: usize, x: f64) -> f64;
    /// `f_ij''(x)`.
    fn piece_second_derivative(&self, agent: usize, resource: usize, x: f64) -> f64;
    /// `lim_{x -> 0+} f_ij'(x) / x` where finite.
    fn piece_ratio_at_zero(&self, agent: usize, resource: usize) -> Option<f64>;
}

/// The closed set of cost families the engine knows, plus one open slot for user code.
///
/// Dispatch happens once per block of agents, never per agent.
#[derive(Clone)]
#[non_exhaustive]
pub enum CostModel {
    /// Separable polynomials `sum c x^p` (the paper's costs, CSV input, tourist agents).
    Separable(Arc<SeparablePolynomial>),
    /// Coupled quadratics `0.5 x^T Q_i x + q_i^T x`.
    Quadratic(Arc<CoupledQuadratic>),
    /// A user-supplied family (slower: evaluated in one sequential block per call).
    Custom(Arc<dyn CustomCost>),
}

impl std::fmt::Debug for CostModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "CostModel::{}({} agents, {} resources)",
            self.kind(),
            self.n_agents(),
            self.n_resources()
        )
    }
}

impl CostModel {
    /// Number of agents `n`.
    pub fn n_agents(&self) -> usize {
        match self {
            Self::Separable(c) => c.n_agents(),
            Self::Quadratic(c) => c.n_agents(),
            Self::Custom(c) => c.n_agents(),
        }
    }

    /// Number of resources `m`.
    pub fn n_resources(&self) -> usize {
        match self {
            Self::Separable(c) => c.n_resources(),
            Self::Quadratic(c) => c.n_resources(),
            Self::Custom(c) => c.n_resources(),
        }
    }

    /// `separable`, `quadratic` or `custom`.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Separable(_) => "separable",
            Self::Quadratic(_) => "quadratic",
            Self::Custom(_) => "custom",
        }
    }

    /// The separable polynomial family, when that is what this is.
    pub fn as_separable(&self) -> Option<&SeparablePolynomial> {
        match self {
            Self::Separable(c) => Some(c),
            _ => None,
        }
    }

    /// The global agents whose costs are held: all `0..n`, or a span of them (one rank's
    /// agents in a sharded run, [`SeparablePolynomial::span`]).
    pub fn stored(&self) -> std::ops::Range<usize> {
        match self {
            Self::Separable(c) => c.stored(),
            _ => 0..self.n_agents(),
        }
    }

    /// Whether every agent's costs are held (not a span).
    pub fn holds_all(&self) -> bool {
        self.stored() == (0..self.n_agents())
    }

    /// Refuses `agents` (a shard, field `shard.agents`) unless their costs are all held here.
    pub(crate) fn check_holds(&self, agents: &std::ops::Range<usize>) -> crate::Result<()> {
        let held = self.stored();
        if agents.start < held.start || agents.end > held.end {
            return Err(crate::AimdError::input(
                "shard.agents",
                format!(
                    "{}..{} are not among the agents whose costs are held here, {}..{} (a span)",
                    agents.start, agents.end, held.start, held.end
                ),
            ));
        }
        Ok(())
    }

    /// Whether blocks may be evaluated on several threads at once (user code may not).
    pub fn is_thread_safe(&self) -> bool {
        !matches!(self, Self::Custom(_))
    }
}

impl Cost for CostModel {
    fn cost_block(&self, agents: Range<usize>, x: Columns<'_>, out: &mut [f64]) -> Result<()> {
        match self {
            Self::Separable(c) => c.cost_block(agents, x, out),
            Self::Quadratic(c) => c.cost_block(agents, x, out),
            Self::Custom(c) => c.cost_block(agents, x, out),
        }
    }
}

impl Gradient for CostModel {
    fn gradient_block(&self, agents: Range<usize>, x: Columns<'_>, out: ColumnsMut<'_>) -> Result<()> {
        match self {
            Self::Separable(c) => c.gradient_block(agents, x, out),
            Self::Quadratic(c) => c.gradient_block(agents, x, out),
            Self::Custom(c) => c.gradient_block(agents, x, out),
        }
    }

    fn gradient_ratio_at_zero(&self, agent: usize, resource: usize, x: Columns<'_>) -> Option<f64> {
        match self {
            Self::Separable(c) => c.gradient_ratio_at_zero(agent, resource, x),
            Self::Quadratic(c) => c.gradient_ratio_at_zero(agent, resource, x),
            Self::Custom(c) => c.gradient_ratio_at_zero(agent, resource, x),
        }
    }
}
