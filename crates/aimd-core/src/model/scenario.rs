//! What is simulated: the resources and the agents sharing them.

use crate::cost::{CostModel, CoupledQuadratic, CustomCost, SeparablePolynomial, Tourist};
use crate::error::{AimdError, Result, check};
use crate::model::resource::Resource;
use std::sync::Arc;

/// The agents: their private costs and, optionally, their own AIMD parameters.
#[derive(Debug, Clone)]
pub struct Agents {
    cost: CostModel,
    alpha: Option<Arc<Vec<f64>>>,
    beta: Option<Arc<Vec<f64>>>,
}

impl Agents {
    /// Agents with the given costs, using the resources' common `alpha_j`, `beta_j`.
    pub fn new(cost: CostModel) -> Self {
        Self {
            cost,
            alpha: None,
            beta: None,
        }
    }

    /// The paper's tourist population of `n` agents drawn from `seed`.
    ///
    /// ```
    /// # use aimd_core::Agents;
    /// let agents = Agents::tourist(60, 1)?;
    /// assert_eq!((agents.n_agents(), agents.n_resources()), (60, 3));
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn tourist(n: usize, seed: u64) -> Result<Self> {
        // Streamed from the draws: the population is never held as types and coefficients
        // besides its 4-byte codes (the same costs as `Tourist::generate(n, seed)?.costs()`).
        Self::tourist_span(n, seed, 0..n)
    }

    /// The tourist population of `n` agents drawn from `seed` holding the costs of the
    /// global agents `agents` only ([`Tourist::costs_span`]): one rank of a sharded run.
    pub fn tourist_span(n: usize, seed: u64, agents: std::ops::Range<usize>) -> Result<Self> {
        Ok(Self::separable(Tourist::costs_span(n, seed, agents)?))
    }

    /// Agents with separable polynomial costs.
    pub fn separable(costs: SeparablePolynomial) -> Self {
        Self::new(CostModel::Separable(Arc::new(costs)))
    }

    /// Agents with coupled quadratic costs.
    pub fn quadratic(costs: CoupledQuadratic) -> Self {
        Self::new(CostModel::Quadratic(Arc::new(costs)))
    }

    /// Agents with a user-supplied cost family.
    pub fn custom(costs: Arc<dyn CustomCost>) -> Result<Self> {
        if costs.n_agents() == 0 || costs.n_resources() == 0 {
            return Err(AimdError::input(
                "custom costs",
                format!(
                    "need n >= 1 and m >= 1, got n = {}, m = {}",
                    costs.n_agents(),
                    costs.n_resources()
                ),
            ));
        }
        Ok(Self::new(CostModel::Custom(costs)))
    }

    /// Gives every agent its own additive increase: `alpha[i*m + j]` for agent `i`,
    /// resource `j` (all `> 0`).
    pub fn with_alpha(mut self, alpha: Vec<f64>) -> Result<Self> {
        self.alpha = Some(Arc::new(self.per_agent("alpha", alpha, check::positive)?));
        Ok(self)
    }

    /// Gives every agent its own multiplicative decrease: `beta[i*m + j]` in `[0, 1)`.
    pub fn with_beta(mut self, beta: Vec<f64>) -> Result<Self> {
        self.beta = Some(Arc::new(self.per_agent("beta", beta, check::beta)?));
        Ok(self)
    }

    /// Validates agent-major values and stores them column-major (`[j*n + i]`).
    fn per_agent(&self, what: &str, v: Vec<f64>, ok: impl Fn(String, f64) -> Result<f64>) -> Result<Vec<f64>> {
        let (n, m) = (self.n_agents(), self.n_resources());
        if v.len() != n * m {
            return Err(AimdError::input(
                format!("per-agent {what}"),
                format!("{} values given, expected n*m = {}", v.len(), n * m),
            ));
        }
        let mut out = vec![0.0; n * m];
        for i in 0..n {
            for j in 0..m {
                out[j * n + i] = ok(format!("agents[{i}].{what}[{j}]"), v[i * m + j])?;
            }
        }
        Ok(out)
    }

    /// The given agents only, renumbered `0..agents.len()` in the order given, with their
    /// own `alpha`/`beta` when set. Custom costs cannot be restricted (the engine does not
    /// know their structure).
    ///
    /// ```
    /// # use aimd_core::Agents;
    /// let a = Agents::tourist(60, 1)?.with_alpha(vec![0.01; 180])?;
    /// let b = a.subset(&[59, 0])?;
    /// assert_eq!((b.n_agents(), b.alpha().unwrap().len()), (2, 6));
    /// assert!(a.subset(&[60]).is_err());
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn subset(&self, agents: &[usize]) -> Result<Self> {
        if agents.is_empty() {
            return Err(AimdError::input(
                "agents",
                "no agents given: expected at least one agent index",
            ));
        }
        let cost = match &self.cost {
            CostModel::Separable(c) => CostModel::Separable(Arc::new(c.subset(agents)?)),
            CostModel::Quadratic(c) => CostModel::Quadratic(Arc::new(c.subset(agents)?)),
            CostModel::Custom(_) => {
                return Err(AimdError::input(
                    "agents",
                    "custom costs cannot be restricted to a subset of the agents (the engine does not know their structure)",
                ));
            }
        };
        let (n, m) = (self.n_agents(), self.n_resources());
        // Column-major `[j*n + i]` in, `[j*k + new]` out; indices were checked by the costs.
        let pick = |v: &Option<Arc<Vec<f64>>>| {
            v.as_ref()
                .map(|v| Arc::new((0..m).flat_map(|j| agents.iter().map(move |&i| v[j * n + i])).collect()))
        };
        Ok(Self {
            alpha: pick(&self.alpha),
            beta: pick(&self.beta),
            cost,
        })
    }

    /// The cost model.
    pub fn cost(&self) -> &CostModel {
        &self.cost
    }

    /// Number of agents `n`.
    pub fn n_agents(&self) -> usize {
        self.cost.n_agents()
    }

    /// Number of resources `m` the costs are defined over.
    pub fn n_resources(&self) -> usize {
        self.cost.n_resources()
    }

    /// Per-agent additive increase, column-major, if set.
    pub fn alpha(&self) -> Option<&[f64]> {
        self.alpha.as_deref().map(Vec::as_slice)
    }

    /// Per-agent multiplicative decrease, column-major, if set.
    pub fn beta(&self) -> Option<&[f64]> {
        self.beta.as_deref().map(Vec::as_slice)
    }
}

/// Resources plus the agents that share them: everything a run needs besides its
/// [`RunConfig`](crate::RunConfig).
#[derive(Debug, Clone)]
pub struct Scenario {
    resources: Vec<Resource>,
    agents: Agents,
}

impl Scenario {
    /// Checks the resources and that the agents' costs cover exactly these resources.
    ///
    /// ```
    /// # use aimd_core::{Agents, Resource, Scenario};
    /// let s = Scenario::new(Resource::paper(), Agents::tourist(60, 1)?)?;
    /// assert_eq!(s.n_resources(), 3);
    /// let two = Resource::paper()[..2].to_vec();
    /// assert!(Scenario::new(two, Agents::tourist(60, 1)?).is_err());
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn new(resources: Vec<Resource>, agents: Agents) -> Result<Self> {
        if resources.is_empty() {
            return Err(AimdError::input("scenario", "no resources"));
        }
        for (j, r) in resources.iter().enumerate() {
            r.validate().map_err(|e| e.within(format_args!("resources[{j}]")))?;
            if resources[..j].iter().any(|o| o.name == r.name) {
                return Err(AimdError::parameter(
                    format!("resources[{j}].name"),
                    format!("{:?}", r.name),
                    "a name not used by another resource",
                ));
            }
        }
        if agents.n_resources() != resources.len() {
            return Err(AimdError::input(
                "scenario",
                format!(
                    "the agents' costs are defined over {} resources but {} resources are given",
                    agents.n_resources(),
                    resources.len()
                ),
            ));
        }
        Ok(Self { resources, agents })
    }

    /// The paper's experiment: 60 tourist agents from `seed` over RAM, CPU and disk.
    pub fn paper(seed: u64) -> Result<Self> {
        Self::new(Resource::paper(), Agents::tourist(60, seed)?)
    }

    /// The paper's resources and tourist population at any size: `n` agents from `seed`,
    /// capacities scaled by `n / 60` so that each agent's share matches the paper's.
    ///
    /// ```
    /// # use aimd_core::Scenario;
    /// let s = Scenario::paper_scaled(6_000, 1)?;
    /// assert_eq!(s.capacities(), vec![3200.0, 2000.0, 2500.0]);
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn paper_scaled(n: usize, seed: u64) -> Result<Self> {
        let scale = n as f64 / 60.0;
        let resources = Resource::paper()
            .into_iter()
            .map(|mut r| {
                r.capacity *= scale;
                r
            })
            .collect();
        Self::new(resources, Agents::tourist(n, seed)?)
    }

    /// The same resources shared by the given agents only (renumbered in the order given):
    /// the problem whose optimum the participating agents should approach. Custom costs
    /// cannot be restricted (the engine does not know their structure).
    pub fn subset(&self, agents: &[usize]) -> Result<Self> {
        if agents.is_empty() {
            return Err(AimdError::input("scenario subset", "no agents participate"));
        }
        if matches!(self.agents.cost(), CostModel::Custom(_)) {
            return Err(AimdError::input(
                "scenario subset",
                "custom costs cannot be restricted to the participating agents; switch the optimum off",
            ));
        }
        Self::new(self.resources.clone(), self.agents.subset(agents)?)
    }

    /// The resources.
    pub fn resources(&self) -> &[Resource] {
        &self.resources
    }

    /// The agents.
    pub fn agents(&self) -> &Agents {
        &self.agents
    }

    /// Number of agents `n`.
    pub fn n_agents(&self) -> usize {
        self.agents.n_agents()
    }

    /// Number of resources `m`.
    pub fn n_resources(&self) -> usize {
        self.resources.len()
    }

    /// The capacities `C_j`.
    pub fn capacities(&self) -> Vec<f64> {
        self.resources.iter().map(|r| r.capacity).collect()
    }

    /// The same agents and resources with capacities `capacities` (one per resource,
    /// each finite and `> 0`): the problem whose optimum a moving capacity's `x*(k)` is.
    /// The costs are shared, not copied.
    ///
    /// ```
    /// # use aimd_core::Scenario;
    /// let s = Scenario::paper(1)?.with_capacities(&[16.0, 10.0, 12.5])?;
    /// assert_eq!(s.capacities(), vec![16.0, 10.0, 12.5]);
    /// assert!(Scenario::paper(1)?.with_capacities(&[16.0, 10.0]).is_err());
    /// # Ok::<(), aimd_core::AimdError>(())
    /// ```
    pub fn with_capacities(&self, capacities: &[f64]) -> Result<Self> {
        if capacities.len() != self.resources.len() {
            return Err(AimdError::input(
                "capacities",
                format!(
                    "{} values given, expected one per resource ({})",
                    capacities.len(),
                    self.resources.len()
                ),
            ));
        }
        let mut resources = self.resources.clone();
        for (j, (r, &c)) in resources.iter_mut().zip(capacities).enumerate() {
            r.capacity = check::positive(format!("capacities[{j}]"), c)?;
        }
        Ok(Self {
            resources,
            agents: self.agents.clone(),
        })
    }
}
