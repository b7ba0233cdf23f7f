//! The reference optimum (docs/model.md section 6): minimise `sum_i f_i(x_i)` subject to
//! `sum_i x_ij = C_j`, `x >= 0`.
//!
//! Three methods, which must agree:
//! - **clarabel**: the problem as a conic program (linear terms into the linear objective,
//!   quadratic terms and the coupled family's `Q_i` into the quadratic objective, every other
//!   power `x^p` as an epigraph variable in a 3-d power cone of exponent `1/p`), solved by an
//!   interior-point method; the prices are the duals of the capacity rows;
//! - **separable**: for separable costs, the exact price search: per resource, the price
//!   `mu_j` at which the agents' demands `x_ij(mu_j)` (the root of `f_ij'(x) = mu_j`, or `0`
//!   where `f_ij'(0) >= mu_j`) add up to `C_j`. It runs in parallel over agents and handles
//!   millions of agents in a fraction of a second;
//! - **dual**: for coupled quadratic and custom costs, the dual decomposition: the
//!   capacity rows are the only coupling between agents, so for given prices every agent
//!   solves its own `m`-variable problem (exactly by an active-set method for quadratics;
//!   by projected Newton steps on its cost and gradient, the Hessian by finite differences
//!   of the gradient, for custom costs), and a safeguarded Newton search on the concave
//!   dual finds the prices, with `O(n)` work per iteration.
//!
//! [`solve`] picks the separable method for separable costs, the dual method (clarabel
//! if its answer does not certify) for coupled quadratics and the dual method for custom
//! costs (which have no conic form);
//! [`kkt_report`] checks any answer against the optimality conditions.
//!
//! ```
//! use aimd_core::{OptimumMethod, Scenario, SolvedBy, optimum};
//!
//! let s = Scenario::paper(1)?;
//! let fast = optimum::solve(&s, OptimumMethod::Auto)?;
//! assert_eq!(fast.method, SolvedBy::Separable);
//! let conic = optimum::solve(&s, OptimumMethod::Clarabel)?;
//! assert!((fast.objective / conic.objective - 1.0).abs() < 1e-8);
//! // Every agent's derivative equals the price where it gets something.
//! assert!(optimum::kkt_report(&s, &fast)?.holds(1e-9));
//! # Ok::<(), aimd_core::AimdError>(())
//! ```

mod conic;
mod dual;
mod dual_custom;
mod fingerprint;
mod kkt;
mod separable;

pub use fingerprint::fingerprint;
pub use kkt::{ACTIVITY_THRESHOLD, KktReport, kkt_report, kkt_report_with};

use crate::cost::{CostModel, SeparablePolynomial};
use crate::error::{AimdError, Result};
use crate::exact::{Shard, combine_exact};
use crate::model::config::OptimumMethod;
use crate::model::scenario::Scenario;
use separable::Span;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The method that actually ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SolvedBy {
    /// The conic program, solved by clarabel.
    Clarabel,
    /// The exact separable price search.
    Separable,
    /// The dual decomposition over agents (coupled quadratic and custom costs).
    Dual,
}

impl SolvedBy {
    /// `clarabel`, `separable` or `dual`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Clarabel => "clarabel",
            Self::Separable => "separable",
            Self::Dual => "dual",
        }
    }
}

/// What the KKT certificate says about an answer (an answer that fails it is an error,
/// never an `Optimum`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OptimumStatus {
    /// Every residual is within [`SolveOptions::kkt_tolerance`].
    Optimal,
    /// Some residual is above [`SolveOptions::kkt_tolerance`] but within
    /// [`SolveOptions::inaccurate_tolerance`]: usable with care (distances to `x*` below
    /// about the residuals are not meaningful).
    Inaccurate,
}

impl OptimumStatus {
    /// `optimal` or `inaccurate`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Optimal => "optimal",
            Self::Inaccurate => "inaccurate",
        }
    }
}

/// Options of the solve (the clarabel ones do not affect the separable method, which always
/// solves to rounding accuracy; the certificate's tolerances apply to every method).
#[derive(Debug, Clone, PartialEq)]
pub struct SolveOptions {
    /// Let clarabel print its iteration log (default: silent).
    pub verbose: bool,
    /// clarabel's absolute and relative duality-gap and feasibility tolerance, in
    /// `[1e-14, 1e-3]` (default `1e-12`, much tighter than clarabel's own `1e-8`: the error
    /// in `x*` goes roughly like the square root of the duality gap, and `1e-12` is what
    /// makes clarabel's `x*` agree with the exact price search to about `1e-6`).
    pub tolerance: f64,
    /// clarabel's iteration limit, `>= 1` (default 500; retries get twice as many).
    pub max_iter: u32,
    /// An answer is `optimal` when every KKT residual ([`KktReport`]) is at most this, in
    /// `[1e-15, 1e-2]` (default `1e-6`).
    pub kkt_tolerance: f64,
    /// An answer whose largest residual is above `kkt_tolerance` but at most this is
    /// returned as `inaccurate`; above it the solve fails. In `[kkt_tolerance, 1]`
    /// (default `1e-3`).
    pub inaccurate_tolerance: f64,
    /// Retry clarabel with other settings when its answer fails the certificate (default
    /// `true`).
    pub retry: bool,
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self {
            verbose: false,
            tolerance: 1e-12,
            max_iter: 500,
            kkt_tolerance: 1e-6,
            inaccurate_tolerance: 1e-3,
            retry: true,
        }
    }
}

impl SolveOptions {
    /// Checks the fields.
    pub fn validate(&self) -> Result<()> {
        if !(1e-14..=1e-3).contains(&self.tolerance) {
            return Err(AimdError::parameter(
                "tolerance",
                self.tolerance,
                "a number in [1e-14, 1e-3]",
            ));
        }
        if self.max_iter == 0 {
            return Err(AimdError::parameter("max_iter", self.max_iter, "an integer >= 1"));
        }
        if !(1e-15..=1e-2).contains(&self.kkt_tolerance) {
            return Err(AimdError::parameter(
                "kkt_tolerance",
                self.kkt_tolerance,
                "a number in [1e-15, 1e-2]",
            ));
        }
        if !(self.kkt_tolerance..=1.0).contains(&self.inaccurate_tolerance) {
            return Err(AimdError::parameter(
                "inaccurate_tolerance",
                self.inaccurate_tolerance,
                format!("a number in [kkt_tolerance = {:e}, 1]", self.kkt_tolerance),
            ));
        }
        Ok(())
    }
}

/// The centralized optimum `x*`, its prices and its certificate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Optimum {
    /// `x*`, column-major `n x m` (resource `j` at `[j*n .. (j+1)*n]`); from
    /// [`solve_shard`] or [`solve_shard_participants`], the shard's agents only
    /// (column-major over them).
    pub x: Vec<f64>,
    /// The price `mu_j` of each resource (KKT multiplier of its capacity constraint).
    pub prices: Vec<f64>,
    /// `sum_i f_i(x*_i)`.
    pub objective: f64,
    /// Which method ran.
    pub method: SolvedBy,
    /// What the certificate says: `optimal` or `inaccurate`.
    pub status: OptimumStatus,
    /// The KKT certificate of `(x, prices)`: the residuals behind `status`.
    pub kkt: KktReport,
    /// [`fingerprint`] of the costs and capacities solved for: a run refuses an optimum
    /// of another scenario. The optimum of some participants only
    /// ([`solve_participants`]) mixes in who they are, so it belongs to no scenario unless
    /// everyone participates.
    pub fingerprint: u64,
    /// Iterations of the solver: clarabel's interior-point iterations (of the attempt
    /// returned), the price search's price iterations summed over resources, or the dual
    /// method's passes over the agents (Newton steps and line-search trials); for custom
    /// costs, the calls of their cost and gradient (each a block of agents).
    pub iterations: u64,
    /// Wall time of the solve (certificate included).
    pub seconds: f64,
    /// A note worth showing: clarabel's statuses when it stopped short or was retried, or
    /// why the answer is `inaccurate`.
    pub warning: Option<String>,
}

impl Optimum {
    /// Whether the certificate calls the answer optimal (`status == Optimal`).
    pub fn success(&self) -> bool {
        self.status == OptimumStatus::Optimal
    }

    /// Whether this optimum was solved for `scenario`'s costs and capacities (for custom
    /// costs, which cannot be fingerprinted: whether it has the scenario's shape).
    pub fn belongs_to(&self, scenario: &Scenario) -> bool {
        let shaped =
            self.x.len() == scenario.n_agents() * scenario.n_resources() && self.prices.len() == scenario.n_resources();
        // Costs written by the user (Python callbacks) cannot be fingerprinted by their
        // data (their fingerprint names the cost object), and an optimum solved for an
        // equivalent native scenario is a documented way to measure them, so only its shape
        // can be checked.
        if matches!(scenario.agents().cost(), CostModel::Custom(_)) {
            return shaped;
        }
        shaped && self.fingerprint == fingerprint(scenario.agents().cost(), &scenario.capacities())
    }

    /// Whether this is a shard's optimum ([`solve_shard`]) for `scenario`: solved for its
    /// costs and capacities, with `x*` of `agents` agents.
    pub fn belongs_to_shard(&self, scenario: &Scenario, agents: usize) -> bool {
        !matches!(scenario.agents().cost(), CostModel::Custom(_))
            && self.x.len() == agents * scenario.n_resources()
            && self.prices.len() == scenario.n_resources()
            && self.fingerprint == fingerprint(scenario.agents().cost(), &scenario.capacities())
    }
}

/// A point proposed by a method, before the certificate.
#[derive(Debug, Clone)]
pub(crate) struct Candidate {
    pub x: Vec<f64>,
    pub prices: Vec<f64>,
    pub iterations: u64,
    pub note: Option<String>,
}

/// A candidate with its objective and certificate.
#[derive(Debug, Clone)]
pub(crate) struct Judged {
    pub candidate: Candidate,
    pub objective: f64,
    pub kkt: KktReport,
}

/// The objective and certificate of `c` in the user's units.
fn judge(cost: &CostModel, caps: &[f64], by: SolvedBy, c: Candidate) -> Result<Judged> {
    judge_span(cost, caps, by, c, &Span::all(cost.n_agents()))
}

/// [`judge`] of the span's part of `x*` (`c.x` holds its agents), every sum and extreme
/// combined with the other shards': the same objective and certificate on every shard, bit
/// for bit those of one process (the same chunks, added exactly).
fn judge_span(cost: &CostModel, caps: &[f64], by: SolvedBy, c: Candidate, span: &Span<'_>) -> Result<Judged> {
    let mut objective = [crate::cost::blocks::social_cost_exact(
        cost,
        &c.x,
        span.agents.clone(),
        kkt::block_size(cost),
    )?];
    let objective = combine_exact(&mut objective, &mut [], span.group)[0];
    if !objective.is_finite() {
        return Err(AimdError::Solver {
            method: by.name(),
            status: "NonFinite".into(),
            detail: format!("the social cost at the computed optimum is {objective}"),
        });
    }
    let kkt = kkt::measure_span(cost, caps, &c.x, &c.prices, objective, ACTIVITY_THRESHOLD, span)?;
    Ok(Judged {
        candidate: c,
        objective,
        kkt,
    })
}

/// Computes the reference optimum of `scenario` with `method`.
///
/// `Auto` uses the separable price search for separable costs and the dual decomposition
/// for coupled quadratics, where an answer of the dual method that is not certified
/// `optimal` is replaced by clarabel's (the warning says so), and for custom costs (the
/// only method for them: it needs just their cost and gradient blocks, convex costs and
/// agents' problems `min_{x >= 0} f_i(x) - mu^T x` that have a minimiser).
/// Every answer carries its KKT certificate ([`Optimum::kkt`]) and the status it earns
/// ([`Optimum::status`]); an answer whose residuals exceed
/// [`SolveOptions::inaccurate_tolerance`] is an error, never an `Optimum`.
///
/// Errors: `Separable` forced on costs that are not separable, `Dual` on separable costs,
/// `Clarabel` on custom costs (they have no conic form), a clarabel failure that no retry
/// repairs, a custom cost or gradient that is not finite at some point `x >= 0` (the error
/// names the agent and the point), and any answer that fails its certificate.
///
/// ```
/// use aimd_core::{Agents, CoupledQuadratic, OptimumMethod, OptimumStatus, Resource, Scenario, SolvedBy, optimum};
///
/// // Two agents, one resource of capacity 3: f_0 = x^2, f_1 = x^2 / 2 + x.
/// let f = CoupledQuadratic::new(2, 1, vec![2.0, 1.0], vec![0.0, 1.0])?;
/// let r = Resource::new("R", 3.0, 0.01, 0.5, 0.1)?;
/// let s = Scenario::new(vec![r], Agents::quadratic(f))?;
/// let opt = optimum::solve(&s, OptimumMethod::Clarabel)?;
/// assert_eq!((opt.method, opt.status), (SolvedBy::Clarabel, OptimumStatus::Optimal));
/// assert!(opt.success() && opt.kkt.holds(1e-6));
/// // 2 x_0 = x_1 + 1 = mu with x_0 + x_1 = 3: x = (4/3, 5/3), mu = 8/3.
/// assert!((opt.x[0] - 4.0 / 3.0).abs() < 1e-7 && (opt.prices[0] - 8.0 / 3.0).abs() < 1e-7);
/// // The default for coupled quadratics is the dual decomposition, exact to rounding.
/// let dual = optimum::solve(&s, OptimumMethod::Auto)?;
/// assert_eq!((dual.method, dual.status), (SolvedBy::Dual, OptimumStatus::Optimal));
/// assert!((dual.x[0] - 4.0 / 3.0).abs() < 1e-14 && (dual.prices[0] - 8.0 / 3.0).abs() < 1e-14);
/// assert!(optimum::solve(&s, OptimumMethod::Separable).is_err());
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
pub fn solve(scenario: &Scenario, method: OptimumMethod) -> Result<Optimum> {
    solve_with(scenario, method, &SolveOptions::default())
}

/// [`solve`] with options.
pub fn solve_with(scenario: &Scenario, method: OptimumMethod, options: &SolveOptions) -> Result<Optimum> {
    options.validate()?;
    let start = Instant::now();
    let cost = scenario.agents().cost();
    if !cost.holds_all() {
        return Err(spanned(cost));
    }
    let caps = scenario.capacities();
    let mut by_clarabel = |c: Candidate| judge(cost, &caps, SolvedBy::Clarabel, c);
    let print = fingerprint(cost, &caps);
    let (judged, by) = match (method, cost) {
        (OptimumMethod::Auto | OptimumMethod::Separable, CostModel::Separable(c)) => {
            let (x, prices, iterations) = separable::solve(c, &caps, &Span::all(c.n_agents()))?;
            let candidate = Candidate {
                x,
                prices,
                iterations,
                note: None,
            };
            (judge(cost, &caps, SolvedBy::Separable, candidate)?, SolvedBy::Separable)
        }
        (OptimumMethod::Dual, CostModel::Quadratic(c)) => (
            judge(cost, &caps, SolvedBy::Dual, dual::solve_quadratic(c, &caps)?)?,
            SolvedBy::Dual,
        ),
        (OptimumMethod::Auto | OptimumMethod::Dual, CostModel::Custom(c)) => (
            judge(cost, &caps, SolvedBy::Dual, dual_custom::solve(c.as_ref(), &caps)?)?,
            SolvedBy::Dual,
        ),
        (OptimumMethod::Auto, CostModel::Quadratic(c)) => auto_quadratic(c, cost, &caps, options)?,
        (OptimumMethod::Clarabel, CostModel::Quadratic(c)) => (
            conic::solve_quadratic(c, &caps, options, &mut by_clarabel)?,
            SolvedBy::Clarabel,
        ),
        (OptimumMethod::Clarabel, CostModel::Separable(c)) => (
            conic::solve_separable(c, &caps, options, &mut by_clarabel)?,
            SolvedBy::Clarabel,
        ),
        (method, other) => return Err(refusal(method, other)),
    };
    finish(judged, by, options, print, start)
}

/// `Auto` on coupled quadratics: the dual method when it certifies, clarabel otherwise
/// (its note saying why).
fn auto_quadratic(
    c: &crate::cost::CoupledQuadratic,
    cost: &CostModel,
    caps: &[f64],
    options: &SolveOptions,
) -> Result<(Judged, SolvedBy)> {
    let why = match dual::solve_quadratic(c, caps) {
        Ok(candidate) => match judge(cost, caps, SolvedBy::Dual, candidate) {
            Ok(j) if j.kkt.holds(options.kkt_tolerance) => return Ok((j, SolvedBy::Dual)),
            Ok(j) => format!("its residuals are {}", j.kkt.summary()),
            Err(e) => e.to_string(),
        },
        Err(e) => e.to_string(),
    };
    let mut by_clarabel = |c: Candidate| judge(cost, caps, SolvedBy::Clarabel, c);
    let mut j = conic::solve_quadratic(c, caps, options, &mut by_clarabel)?;
    let note = format!("the dual method's answer was not certified ({why}), so clarabel solved it");
    j.candidate.note = Some(match j.candidate.note.take() {
        Some(n) => format!("{note}; {n}"),
        None => note,
    });
    Ok((j, SolvedBy::Clarabel))
}

/// Why `method` cannot solve `cost` (the combinations [`solve_with`] does not handle).
fn refusal(method: OptimumMethod, cost: &CostModel) -> AimdError {
    match (method, cost) {
        (OptimumMethod::Clarabel, CostModel::Custom(_)) => AimdError::input(
            "optimum",
            "custom cost functions have no conic form, so clarabel cannot solve them: use the method \
             \"dual\" (or \"auto\"), which needs only their costs and gradients",
        ),
        (OptimumMethod::Separable, other) => {
            let others = if matches!(other, CostModel::Custom(_)) {
                "\"auto\" or \"dual\""
            } else {
                "\"auto\", \"clarabel\" or \"dual\""
            };
            AimdError::parameter(
                "optimum method",
                "separable",
                format!(
                    "{others} for {} costs (the separable price search needs costs that are a sum of \
                     one-variable pieces)",
                    other.kind()
                ),
            )
        }
        (_, other) => AimdError::parameter(
            "optimum method",
            "dual",
            format!(
                "\"auto\", \"clarabel\" or \"separable\" for {} costs (the dual decomposition is \
                 implemented for coupled quadratic and custom costs; separable costs have the exact \
                 separable price search)",
                other.kind()
            ),
        ),
    }
}

/// [`solve`] as one shard of a sharded run (`aimd-mpi`): the same optimum, bit for bit, with
/// `x` holding only `x*` of the shard's agents (column-major over `shard.agents`). Every
/// shard of the run calls it together with the same scenario and method.
///
/// The separable price search is solved distributed: every pass over the agents runs on
/// each shard's own agents, and the exact partial sums, extremes and failure flags are
/// combined through `shard.group`, so no shard holds more than its own demands and all find
/// the same prices, objective and certificate as one process. The other methods (clarabel,
/// the dual decomposition) are solved whole on every shard (deterministic, so the same bits
/// everywhere), and each keeps its own part of `x*`. Failures are the same on every shard.
///
/// ```
/// # use aimd_core::{OptimumMethod, Scenario, Shard, ThreadGroup, optimum, shard_ranges};
/// let s = Scenario::paper_scaled(5_000, 1)?;
/// let whole = optimum::solve(&s, OptimumMethod::Separable)?;
/// let group = ThreadGroup::new(2);
/// let parts: Vec<_> = std::thread::scope(|t| {
///     let hs: Vec<_> = shard_ranges(5_000, 2)
///         .into_iter()
///         .map(|agents| {
///             let shard = Shard { agents, group: group.clone() };
///             let s = &s;
///             t.spawn(move || optimum::solve_shard(s, OptimumMethod::Separable, &shard))
///         })
///         .collect();
///     hs.into_iter().map(|h| h.join().unwrap()).collect()
/// });
/// let (a, b) = (parts[0].as_ref().unwrap(), parts[1].as_ref().unwrap());
/// assert_eq!((a.prices.clone(), a.objective, a.kkt.clone()), (whole.prices.clone(), whole.objective, whole.kkt.clone()));
/// assert_eq!(a.x.len() + b.x.len(), whole.x.len());
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
pub fn solve_shard(scenario: &Scenario, method: OptimumMethod, shard: &Shard) -> Result<Optimum> {
    solve_in(scenario, method, shard.agents.clone(), &*shard.group)
}

/// [`solve_shard`] of the shard `agents` combined through `group`.
pub(crate) fn solve_in(
    scenario: &Scenario,
    method: OptimumMethod,
    agents: std::ops::Range<usize>,
    group: &dyn crate::exact::Combine,
) -> Result<Optimum> {
    let options = SolveOptions::default();
    let start = Instant::now();
    let cost = scenario.agents().cost();
    let caps = scenario.capacities();
    cost.check_holds(&agents)?;
    match (method, cost) {
        (OptimumMethod::Auto | OptimumMethod::Separable, CostModel::Separable(c)) => {
            let span = Span::shard(scenario.n_agents(), agents, group);
            search_span(cost, c, &caps, &span, fingerprint(cost, &caps), start)
        }
        _ => {
            let mut o = solve_with(scenario, method, &options)?;
            let n = scenario.n_agents();
            o.x =
                o.x.chunks(n.max(1))
                    .flat_map(|col| &col[agents.clone()])
                    .copied()
                    .collect();
            Ok(o)
        }
    }
}

/// The optimum of the agents that participate (`active[i]`, one entry per agent of the
/// scenario), as an `n x m` `x*` with `0` for the absent agents: what a run whose agents come
/// and go approaches. Every method sees only the participants.
///
/// The separable price search runs over all `n` agents with the absent ones masked: they
/// have `x* = 0` and take no part in any sum, extreme or sample (the first price comes from
/// a stride sample of the participants in global order), while the chunks whose partial sums
/// are added exactly are those of the global numbering, so a sharded run
/// ([`solve_shard_participants`]) finds the same bits. The result agrees with solving the
/// participants' own scenario ([`Scenario::subset`]) to rounding (its chunks are chunks of
/// the participants, so sums are grouped differently past 2,048 agents); for up to 2,048
/// agents it is that solve, bit for bit. The other methods solve the participants' scenario.
///
/// Errors: a mask of another length, nobody participating, and those of [`solve`].
///
/// ```
/// # use aimd_core::{OptimumMethod, Scenario, optimum};
/// let s = Scenario::paper(1)?;
/// let active: Vec<bool> = (0..60).map(|i| i % 4 != 0).collect();
/// let o = optimum::solve_participants(&s, OptimumMethod::Auto, &active)?;
/// let who: Vec<usize> = (0..60).filter(|&i| active[i]).collect();
/// let sub = optimum::solve(&s.subset(&who)?, OptimumMethod::Auto)?;
/// assert_eq!((o.prices.clone(), o.objective), (sub.prices.clone(), sub.objective));
/// assert_eq!((o.x[0], o.x[1]), (0.0, sub.x[0])); // agent 0 is absent, agent 1 the first present
/// assert!(!o.belongs_to(&s)); // not the optimum of every agent
/// # Ok::<(), aimd_core::AimdError>(())
/// ```
pub fn solve_participants(scenario: &Scenario, method: OptimumMethod, active: &[bool]) -> Result<Optimum> {
    let options = SolveOptions::default();
    let start = Instant::now();
    let cost = scenario.agents().cost();
    let (n, m) = (scenario.n_agents(), scenario.n_resources());
    let (span, print) = Span::masked(n, 0..n, None, active)?;
    if span.participants == 0 {
        return Err(nobody());
    }
    let caps = scenario.capacities();
    let whole = fingerprint(cost, &caps);
    let print = participants_fingerprint(whole, print, span.participants == n);
    match (method, cost) {
        (OptimumMethod::Auto | OptimumMethod::Separable, CostModel::Separable(c)) => {
            if !cost.holds_all() {
                return Err(spanned(cost));
            }
            search_span(cost, c, &caps, &span, print, start)
        }
        _ => {
            let who: Vec<usize> = (0..n).filter(|&i| active[i]).collect();
            let sub = solve_with(&scenario.subset(&who)?, method, &options)?;
            let k = who.len();
            let mut x = vec![0.0; n * m];
            for j in 0..m {
                for (r, &i) in who.iter().enumerate() {
                    x[j * n + i] = sub.x[j * k + r];
                }
            }
            Ok(Optimum {
                x,
                fingerprint: print,
                ..sub
            })
        }
    }
}

/// [`solve_participants`] as one shard of a sharded run, for the separable price search
/// (`Auto` or `Separable` on separable costs; the other methods solve the participants'
/// scenario whole, [`solve_participants`]): `active` says who of the shard's agents
/// participates, and `x` holds `x*` of the shard's agents only. Every shard of the run calls
/// it together; the prices, objective and certificate are bit for bit those of
/// [`solve_participants`] in one process, on any number of shards, and a shard needs only its
/// own agents' costs.
///
/// Errors: another method or cost, a mask that is not one entry per agent of the shard,
/// nobody participating (on every shard), and those of [`solve_shard`].
pub fn solve_shard_participants(
    scenario: &Scenario,
    method: OptimumMethod,
    shard: &Shard,
    active: &[bool],
) -> Result<Optimum> {
    participants_in(scenario, method, shard.agents.clone(), &*shard.group, active)
}

/// [`solve_shard_participants`] of the shard `agents` combined through `group`.
pub(crate) fn participants_in(
    scenario: &Scenario,
    method: OptimumMethod,
    agents: std::ops::Range<usize>,
    group: &dyn crate::exact::Combine,
    active: &[bool],
) -> Result<Optimum> {
    let start = Instant::now();
    let cost = scenario.agents().cost();
    let c = match (method, cost) {
        (OptimumMethod::Auto | OptimumMethod::Separable, CostModel::Separable(c)) => c,
        (method, _) => {
            return Err(AimdError::parameter(
                "optimum method",
                format!("{method:?} on {} costs", cost.kind()),
                "the separable price search (\"auto\" or \"separable\" on separable costs); the other methods \
                 solve the participants whole (optimum::solve_participants)",
            ));
        }
    };
    cost.check_holds(&agents)?;
    let n = scenario.n_agents();
    let (span, print) = Span::masked(n, agents, Some(group), active)?;
    if span.participants == 0 {
        return Err(nobody());
    }
    let caps = scenario.capacities();
    let print = participants_fingerprint(fingerprint(cost, &caps), print, span.participants == n);
    search_span(cost, c, &caps, &span, print, start)
}

/// The separable price search over the agents of `span`, certified over the same agents, as
/// an [`Optimum`] with the fingerprint `print` (default options): the one tail of every
/// sharded or masked solve.
fn search_span(
    cost: &CostModel,
    c: &SeparablePolynomial,
    caps: &[f64],
    span: &Span<'_>,
    print: u64,
    start: Instant,
) -> Result<Optimum> {
    let (x, prices, iterations) = separable::solve(c, caps, span)?;
    let candidate = Candidate {
        x,
        prices,
        iterations,
        note: None,
    };
    let judged = judge_span(cost, caps, SolvedBy::Separable, candidate, span)?;
    finish(judged, SolvedBy::Separable, &SolveOptions::default(), print, start)
}

/// The error of an optimum of the participants when nobody participates.
fn nobody() -> AimdError {
    AimdError::parameter(
        "active",
        "no agent participating",
        "at least one participating agent (there is no optimum of nobody)",
    )
}

/// The fingerprint of an optimum of some participants: the costs' `whole` one when everyone
/// participates, else mixed with `who` (a fingerprint of who participates).
fn participants_fingerprint(whole: u64, who: u64, everyone: bool) -> u64 {
    if everyone {
        whole
    } else {
        (whole ^ who).wrapping_mul(0x0000_0100_0000_01b3) ^ 0x5a5a_5a5a_5a5a_5a5a
    }
}

/// The error of a solve that needs every agent's costs on costs that hold a span of them.
fn spanned(cost: &CostModel) -> AimdError {
    let held = cost.stored();
    AimdError::input(
        "optimum",
        format!(
            "the costs held here are those of agents {}..{} of {} only (one rank of a sharded run): only the \
             separable price search can be solved from them, distributed (optimum::solve_shard)",
            held.start,
            held.end,
            cost.n_agents()
        ),
    )
}

/// Turns a judged answer into an `Optimum` with the status its certificate earns, or the
/// error it deserves.
fn finish(j: Judged, by: SolvedBy, options: &SolveOptions, fingerprint: u64, start: Instant) -> Result<Optimum> {
    let worst = j.kkt.max_violation();
    let status = if worst <= options.kkt_tolerance {
        OptimumStatus::Optimal
    } else if worst <= options.inaccurate_tolerance {
        OptimumStatus::Inaccurate
    } else {
        return Err(AimdError::Solver {
            method: by.name(),
            status: "Uncertified".into(),
            detail: format!(
                "the answer fails its KKT certificate: residuals {} exceed the tolerance {:e}{}",
                j.kkt.summary(),
                options.inaccurate_tolerance,
                j.candidate.note.map(|n| format!(" ({n})")).unwrap_or_default()
            ),
        });
    };
    let mut warning = j.candidate.note;
    if status == OptimumStatus::Inaccurate {
        let why = format!(
            "inaccurate optimum: the largest KKT residual is {worst:.1e}, above the tolerance {:e} ({}); \
             distances to x* below about {worst:.0e} are not meaningful",
            options.kkt_tolerance,
            j.kkt.summary()
        );
        warning = Some(match warning {
            Some(w) => format!("{why}; {w}"),
            None => why,
        });
    }
    Ok(Optimum {
        x: j.candidate.x,
        prices: j.candidate.prices,
        objective: j.objective,
        method: by,
        status,
        kkt: j.kkt,
        fingerprint,
        iterations: j.candidate.iterations,
        seconds: start.elapsed().as_secs_f64(),
        warning,
    })
}
