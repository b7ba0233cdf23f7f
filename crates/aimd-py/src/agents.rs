//! `aimd.Agents`: the agents sharing the resources, their private costs and their own
//! `alpha`/`beta`.

use crate::args;
use crate::arrays::{self, broadcast_float_array, float_array, index_array, size_of_terms};
use crate::custom::PyCustomCost;
use crate::errors::{PendingError, PyRes, param_err, scenario_err, to_py};
use crate::pickle::{Pickled, item};
use aimd_core::{Agents, Columns, ColumnsMut, Cost, CoupledQuadratic, Gradient, SeparablePolynomial, Term};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use std::sync::Arc;

/// The seed of the random draws when none is given: the same in Python as in a scenario
/// file (`tourist = { count = 60 }`, a run's `seed`, random churn's `seed`).
pub const DEFAULT_SEED: u64 = 0;

/// The agents sharing the resources: their private costs and, optionally, their own
/// ``alpha``/``beta``. Build them with the static constructors.
///
/// Example:
///     >>> agents = aimd.Agents.tourist(60, seed=1)
///     >>> agents.n, agents.m, agents.kind
///     (60, 3, 'separable')
#[pyclass(name = "Agents", module = "aimd", frozen)]
#[derive(Clone)]
pub struct PyAgents {
    pub inner: Agents,
    pub custom: Option<Arc<PyCustomCost>>,
}

impl PyAgents {
    fn plain(inner: Agents) -> Self {
        Self { inner, custom: None }
    }

    fn pending(&self) -> Option<&dyn PendingError> {
        self.custom.as_deref().map(|c| c as &dyn PendingError)
    }

    /// Reads an `(n, m)` point for every agent, column-major.
    fn points(&self, py: Python<'_>, x: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
        let (n, m) = (self.inner.n_agents(), self.inner.n_resources());
        let a = broadcast_float_array(py, x, "x", &[n, m], &["n", "m"], true)?;
        Ok(arrays::to_column_major(&a.data, n, m))
    }
}

#[pymethods]
impl PyAgents {
    /// The paper's "tourist attraction" population (docs/model.md section 5): ``n`` agents with
    /// random separable polynomial costs over RAM, CPU and disk, drawn from ``seed``
    /// (default 0, as ``tourist = { count = n }`` in a scenario file), held in 4 bytes per
    /// agent (a code of its type and coefficients; the numbers are those of the same costs
    /// given as terms, bit for bit). A population that
    /// would not fit ``max_memory`` (bytes, or a size such as ``"512M"``; default: the memory
    /// available on the machine) raises ``ScenarioError`` naming the bytes needed and the limit.
    ///
    /// Example:
    ///     >>> aimd.Agents.tourist(60, seed=1).n
    ///     60
    #[staticmethod]
    #[pyo3(signature = (n, seed = None, *, max_memory = None), text_signature = "(n, seed=0, *, max_memory=None)")]
    fn tourist(
        py: Python<'_>,
        n: &Bound<'_, PyAny>,
        seed: Option<&Bound<'_, PyAny>>,
        max_memory: Option<&Bound<'_, PyAny>>,
    ) -> PyRes<Self> {
        let n = args::usize_arg(py, n, "n", 1)?;
        let seed = seed.map_or(Ok(DEFAULT_SEED), |s| args::u64_arg(py, s, "seed", 0))?;
        let limit = args::max_memory(py, max_memory)?;
        Ok(Self::plain(args::with_limit(limit, || Agents::tourist(n, seed))?))
    }

    /// Separable polynomial costs ``f_i(x) = sum c * x_ij**p`` in long format: term ``k``
    /// adds ``coef[k] * x[agent[k], resource[k]] ** power[k]``. ``coef >= 0``, ``power >= 1``;
    /// every (agent, resource) pair needs a strictly convex term (``coef > 0``, ``power > 1``).
    /// ``n`` and ``m`` default to one more than the largest index (an index too large for the
    /// terms to give every agent a term on every resource raises ``ScenarioError`` naming the
    /// entry that holds it). ``coef`` and ``power`` may be scalars (one value for every term).
    /// Costs for more agents or resources than fit ``max_memory`` (bytes or a size such as
    /// ``"512M"``; default: the memory available on the machine) raise ``ScenarioError``
    /// naming ``n`` (or ``m``, and the entry it was inferred from), the bytes and the limit.
    ///
    /// Example:
    ///     >>> a = aimd.Agents.from_terms([0, 1], [0, 0], [1.0, 3.0], [2.0, 2.0])
    ///     >>> a.n, a.m
    ///     (2, 1)
    #[staticmethod]
    #[pyo3(signature = (agent, resource, coef, power, *, n = None, m = None, max_memory = None))]
    #[allow(clippy::too_many_arguments)]
    fn from_terms(
        py: Python<'_>,
        agent: &Bound<'_, PyAny>,
        resource: &Bound<'_, PyAny>,
        coef: &Bound<'_, PyAny>,
        power: &Bound<'_, PyAny>,
        n: Option<&Bound<'_, PyAny>>,
        m: Option<&Bound<'_, PyAny>>,
        max_memory: Option<&Bound<'_, PyAny>>,
    ) -> PyRes<Self> {
        let n = args::opt_usize_arg(py, n, "n", 0)?;
        let m = args::opt_usize_arg(py, m, "m", 0)?;
        let limit = args::max_memory(py, max_memory)?;
        let agent = index_array(py, agent, "agent")?;
        let resource = index_array(py, resource, "resource")?;
        let k = agent.len();
        let coef = broadcast_float_array(py, coef, "coef", &[k], &["len(agent)"], false)?.data;
        let power = broadcast_float_array(py, power, "power", &[k], &["len(agent)"], false)?.data;
        if resource.len() != k {
            return Err(scenario_err(
                py,
                format!(
                    "resource has {} entries but agent has {k}: the four arrays must have the same length",
                    resource.len()
                ),
            )
            .into());
        }
        for (i, c) in coef.iter().enumerate() {
            if !(c.is_finite() && *c >= 0.0) {
                return Err(param_err(py, &format!("coef[{i}]"), c, "a finite number >= 0").into());
            }
        }
        for (i, p) in power.iter().enumerate() {
            if !(p.is_finite() && *p >= 1.0) {
                return Err(param_err(py, &format!("power[{i}]"), p, "a finite number >= 1").into());
            }
        }
        let n = size_of_terms(py, n, &agent, "n", "agent")?;
        let m = size_of_terms(py, m, &resource, "m", "resource")?;
        let terms: Vec<Term> = (0..k)
            .map(|i| Term {
                agent: agent[i],
                resource: resource[i],
                coef: coef[i],
                power: power[i],
            })
            .collect();
        let c = args::with_limit(limit, || SeparablePolynomial::from_terms(n.value, m.value, &terms)).map_err(|e| {
            // The core names a term's field `terms[k].agent`; here it is the array entry `agent[k]`.
            e.renamed(|name| match name {
                "n" => n.named.clone(),
                "m" => m.named.clone(),
                other => match other.strip_prefix("terms[").and_then(|r| r.split_once("].")) {
                    Some((k, field)) => format!("{field}[{k}]"),
                    None => other.to_string(),
                },
            })
        })?;
        Ok(Self::plain(Agents::separable(c)))
    }

    /// Separable polynomial costs from a terms CSV with header ``agent,resource,coef,power``
    /// (the CLI's format). Lines are at most 4096 bytes and the file at most an eighth of
    /// ``max_memory`` (bytes or a size such as ``"512M"``; default: the memory available on
    /// the machine), so that a file that never ends (``/dev/zero``) fails fast.
    ///
    /// Example:
    ///     >>> aimd.Agents.from_csv("agents.csv").kind  # doctest: +SKIP
    ///     'separable'
    #[staticmethod]
    #[pyo3(signature = (path, *, max_memory = None))]
    fn from_csv(py: Python<'_>, path: &Bound<'_, PyAny>, max_memory: Option<&Bound<'_, PyAny>>) -> PyRes<Self> {
        let path = args::path(py, path, "path")?;
        let limit = args::max_memory(py, max_memory)?;
        let c = args::with_limit(limit, || aimd_core::read_terms_csv(&path))?;
        Ok(Self::plain(Agents::separable(c)))
    }

    /// Coupled quadratic costs ``f_i(x) = 0.5 x^T Q[i] x + q[i]^T x`` with ``Q`` of shape
    /// ``(n, m, m)`` (each symmetric positive definite) and ``q`` of shape ``(n, m)``, ``q >= 0``
    /// (or anything that broadcasts to it: a scalar, ``(m,)``).
    ///
    /// Example:
    ///     >>> Q = np.array([[[2.0, 0.5], [0.5, 1.0]]] * 3)
    ///     >>> aimd.Agents.quadratic(Q, np.zeros((3, 2))).kind
    ///     'quadratic'
    #[staticmethod]
    #[allow(non_snake_case)]
    #[pyo3(signature = (Q, q))]
    fn quadratic(py: Python<'_>, Q: &Bound<'_, PyAny>, q: &Bound<'_, PyAny>) -> PyRes<Self> {
        let qm = float_array(py, Q, "Q", &[None, None, None], &["n", "m", "m"], true)?;
        let (n, m) = (qm.shape[0], qm.shape[1]);
        if qm.shape[2] != m {
            return Err(scenario_err(
                py,
                format!("Q has shape ({n}, {m}, {}): expected shape (n, m, m)", qm.shape[2]),
            )
            .into());
        }
        let ql = broadcast_float_array(py, q, "q", &[n, m], &["n", "m"], true)?;
        Ok(Self::plain(Agents::quadratic(CoupledQuadratic::new(
            n, m, qm.data, ql.data,
        )?)))
    }

    /// A cost family written in Python (slower than the native families: every block is a
    /// Python call). ``gradient(x, agents)`` gets a ``(rows, m)`` float64 array of points
    /// and the ``slice`` of agent indices they belong to, and returns the ``(rows, m)``
    /// gradients; ``cost(x, agents)`` returns the ``(rows,)`` costs. Index per-agent
    /// parameters with ``agents`` (``coef[agents]``). The engine calls them with the whole
    /// population at once, one call at a time. For an agent whose average is 0 when an event
    /// arrives the engine uses ``lambda = 1``.
    ///
    /// Example:
    ///     >>> w = np.arange(1.0, 4.0)[:, None]               # agent i weighs i + 1
    ///     >>> agents = aimd.Agents.custom(
    ///     ...     3, 2,
    ///     ...     gradient=lambda x, s: 2 * w[s] * x,
    ///     ...     cost=lambda x, s: (w[s] * x**2).sum(axis=1))
    ///     >>> agents.kind
    ///     'custom'
    #[staticmethod]
    #[pyo3(signature = (n, m, *, gradient, cost))]
    fn custom(
        py: Python<'_>,
        n: &Bound<'_, PyAny>,
        m: &Bound<'_, PyAny>,
        gradient: Py<PyAny>,
        cost: Py<PyAny>,
    ) -> PyRes<Self> {
        let n = args::usize_arg(py, n, "n", 1)?;
        let m = args::usize_arg(py, m, "m", 1)?;
        for (name, f) in [("gradient", &gradient), ("cost", &cost)] {
            if !f.bind(py).is_callable() {
                return Err(args::wrong_type(py, name, f.bind(py), "a callable f(x, agents)").into());
            }
        }
        let c = Arc::new(PyCustomCost::new(n, m, gradient, cost));
        let inner = Agents::custom(c.clone())?;
        Ok(Self { inner, custom: Some(c) })
    }

    /// The same agents with their own additive increase: ``alpha`` of shape ``(n, m)``, all
    /// ``> 0``, or anything that broadcasts to it (numpy's rules): a scalar for every agent
    /// and resource, an ``(m,)`` array of per-resource values, an ``(n, 1)`` column of
    /// per-agent values.
    ///
    /// Example:
    ///     >>> a = aimd.Agents.tourist(4).with_alpha(np.full((4, 3), 0.01))
    ///     >>> aimd.Agents.tourist(4).with_alpha(0.01).alpha.shape
    ///     (4, 3)
    #[pyo3(signature = (alpha))]
    fn with_alpha(&self, py: Python<'_>, alpha: &Bound<'_, PyAny>) -> PyRes<Self> {
        let (n, m) = (self.inner.n_agents(), self.inner.n_resources());
        let a = broadcast_float_array(py, alpha, "alpha", &[n, m], &["n", "m"], true)?;
        for (k, v) in a.data.iter().enumerate() {
            if *v <= 0.0 {
                return Err(param_err(py, &format!("alpha[{}, {}]", k / m, k % m), v, "a finite number > 0").into());
            }
        }
        let inner = self.inner.clone().with_alpha(a.data)?;
        Ok(Self {
            inner,
            custom: self.custom.clone(),
        })
    }

    /// The same agents with their own multiplicative decrease: ``beta`` of shape ``(n, m)`` in
    /// ``[0, 1)``, or anything that broadcasts to it (a scalar, ``(m,)``, ``(n, 1)``).
    ///
    /// Example:
    ///     >>> a = aimd.Agents.tourist(4).with_beta(np.full((4, 3), 0.5))
    ///     >>> aimd.Agents.tourist(4).with_beta([0.5, 0.6, 0.7]).beta[2].tolist()
    ///     [0.5, 0.6, 0.7]
    #[pyo3(signature = (beta))]
    fn with_beta(&self, py: Python<'_>, beta: &Bound<'_, PyAny>) -> PyRes<Self> {
        let (n, m) = (self.inner.n_agents(), self.inner.n_resources());
        let b = broadcast_float_array(py, beta, "beta", &[n, m], &["n", "m"], true)?;
        for (k, v) in b.data.iter().enumerate() {
            if !(0.0..1.0).contains(v) {
                return Err(param_err(py, &format!("beta[{}, {}]", k / m, k % m), v, "a number in [0, 1)").into());
            }
        }
        let inner = self.inner.clone().with_beta(b.data)?;
        Ok(Self {
            inner,
            custom: self.custom.clone(),
        })
    }

    /// Number of agents ``n``.
    #[getter]
    fn n(&self) -> usize {
        self.inner.n_agents()
    }

    /// Number of resources ``m`` the costs are defined over.
    #[getter]
    fn m(&self) -> usize {
        self.inner.n_resources()
    }

    /// ``"separable"``, ``"quadratic"`` or ``"custom"``.
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.cost().kind()
    }

    /// Per-agent ``alpha`` as an ``(n, m)`` array, or ``None`` when the resources' values apply.
    #[getter]
    fn alpha(&self, py: Python<'_>) -> PyResult<Option<Py<PyAny>>> {
        let (n, m) = (self.inner.n_agents(), self.inner.n_resources());
        self.inner
            .alpha()
            .map(|a| arrays::column_major(py, a.to_vec(), n, m))
            .transpose()
    }

    /// Per-agent ``beta`` as an ``(n, m)`` array, or ``None``.
    #[getter]
    fn beta(&self, py: Python<'_>) -> PyResult<Option<Py<PyAny>>> {
        let (n, m) = (self.inner.n_agents(), self.inner.n_resources());
        self.inner
            .beta()
            .map(|a| arrays::column_major(py, a.to_vec(), n, m))
            .transpose()
    }

    /// The terms of separable costs as a dict of arrays ``agent, resource, coef, power``
    /// (the ``from_terms`` format). Raises ``ScenarioError`` for other cost families.
    ///
    /// Example:
    ///     >>> t = aimd.Agents.tourist(2).terms()
    ///     >>> sorted(t)
    ///     ['agent', 'coef', 'power', 'resource']
    fn terms<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let Some(sep) = self.inner.cost().as_separable() else {
            return Err(scenario_err(
                py,
                format!(
                    "terms(): the agents' costs are {}, not separable polynomials",
                    self.kind()
                ),
            ));
        };
        let terms = sep.terms();
        let d = PyDict::new(py);
        let ints = |f: fn(&Term) -> usize| -> Vec<u64> { terms.iter().map(|t| f(t) as u64).collect() };
        d.set_item("agent", arrays::counts(py, &ints(|t| t.agent))?)?;
        d.set_item("resource", arrays::counts(py, &ints(|t| t.resource))?)?;
        d.set_item("coef", arrays::vector(py, terms.iter().map(|t| t.coef).collect())?)?;
        d.set_item("power", arrays::vector(py, terms.iter().map(|t| t.power).collect())?)?;
        Ok(d)
    }

    /// The costs ``f_i(x_i)`` at an ``(n, m)`` point (or an ``(m,)`` point for every agent),
    /// shape ``(n,)``.
    ///
    /// Example:
    ///     >>> aimd.Agents.from_terms([0], [0], [3.0], [2.0]).cost([[2.0]])
    ///     array([12.])
    fn cost(&self, py: Python<'_>, x: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
        let n = self.inner.n_agents();
        let xs = self.points(py, x)?;
        let mut out = vec![0.0; n];
        self.inner
            .cost()
            .cost_block(0..n, Columns::new(&xs, n), &mut out)
            .map_err(|e| to_py(py, e, self.pending()))?;
        arrays::vector(py, out)
    }

    /// The gradients ``grad f_i(x_i)`` at an ``(n, m)`` point (or an ``(m,)`` point for
    /// every agent), shape ``(n, m)``.
    ///
    /// Example:
    ///     >>> aimd.Agents.from_terms([0], [0], [3.0], [2.0]).gradient([[2.0]])
    ///     array([[12.]])
    fn gradient(&self, py: Python<'_>, x: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
        let (n, m) = (self.inner.n_agents(), self.inner.n_resources());
        let xs = self.points(py, x)?;
        let mut out = vec![0.0; n * m];
        self.inner
            .cost()
            .gradient_block(0..n, Columns::new(&xs, n), ColumnsMut::new(&mut out, n))
            .map_err(|e| to_py(py, e, self.pending()))?;
        arrays::column_major(py, out, n, m)
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        self.reduce(py)
    }

    fn __repr__(&self) -> String {
        format!(
            "Agents(n={}, m={}, kind='{}')",
            self.inner.n_agents(),
            self.inner.n_resources(),
            self.inner.cost().kind()
        )
    }
}

impl Pickled for PyAgents {
    const KIND: &'static str = "Agents";

    /// `n`, `m`, `kind`, per-agent `alpha` and `beta` (agent-major, or `None`) and the costs:
    /// the terms of separable ones, `Q` and `q` of coupled quadratics, the two functions of
    /// custom ones.
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (n, m) = (self.inner.n_agents(), self.inner.n_resources());
        let d = PyDict::new(py);
        d.set_item("n", n)?;
        d.set_item("m", m)?;
        let per_agent = |v: Option<&[f64]>| v.map(|v| arrays::vector(py, arrays::to_row_major(v, n, m))).transpose();
        d.set_item("alpha", per_agent(self.inner.alpha())?)?;
        d.set_item("beta", per_agent(self.inner.beta())?)?;
        match self.inner.cost() {
            aimd_core::CostModel::Separable(sep) => {
                d.set_item("kind", "separable")?;
                let terms = sep.terms();
                let ints = |f: fn(&Term) -> usize| -> Vec<u64> { terms.iter().map(|t| f(t) as u64).collect() };
                d.set_item("agent", arrays::counts(py, &ints(|t| t.agent))?)?;
                d.set_item("resource", arrays::counts(py, &ints(|t| t.resource))?)?;
                d.set_item("coef", arrays::vector(py, terms.iter().map(|t| t.coef).collect())?)?;
                d.set_item("power", arrays::vector(py, terms.iter().map(|t| t.power).collect())?)?;
            }
            aimd_core::CostModel::Quadratic(q) => {
                d.set_item("kind", "quadratic")?;
                let mats: Vec<f64> = (0..n).flat_map(|i| q.q_matrix(i).to_vec()).collect();
                let lin: Vec<f64> = (0..n)
                    .flat_map(|i| (0..m).map(move |j| (i, j)))
                    .map(|(i, j)| q.q_linear(i, j))
                    .collect();
                d.set_item("Q", arrays::vector(py, mats)?)?;
                d.set_item("q", arrays::vector(py, lin)?)?;
            }
            _ => {
                let c = self
                    .custom
                    .as_ref()
                    .ok_or_else(|| scenario_err(py, "these agents' costs cannot be pickled"))?;
                d.set_item("kind", "custom")?;
                d.set_item("gradient", c.gradient().clone_ref(py))?;
                d.set_item("cost", c.cost().clone_ref(py))?;
            }
        }
        Ok(d)
    }

    fn from_state(py: Python<'_>, d: &Bound<'_, PyDict>) -> PyRes<Self> {
        let n: usize = item(d, "n")?.extract()?;
        let m: usize = item(d, "m")?.extract()?;
        let kind: String = item(d, "kind")?.extract()?;
        let (mut inner, custom) = match kind.as_str() {
            "separable" => {
                let agent = index_array(py, &item(d, "agent")?, "agent")?;
                let resource = index_array(py, &item(d, "resource")?, "resource")?;
                let k = agent.len();
                let coef = float_array(py, &item(d, "coef")?, "coef", &[Some(k)], &["k"], false)?.data;
                let power = float_array(py, &item(d, "power")?, "power", &[Some(k)], &["k"], false)?.data;
                let terms: Vec<Term> = (0..k)
                    .map(|t| Term {
                        agent: agent[t],
                        resource: resource[t],
                        coef: coef[t],
                        power: power[t],
                    })
                    .collect();
                let c = SeparablePolynomial::from_terms(n, m, &terms)?;
                (Agents::separable(c), None)
            }
            "quadratic" => {
                let mats = float_array(py, &item(d, "Q")?, "Q", &[Some(n * m * m)], &["n*m*m"], true)?.data;
                let lin = float_array(py, &item(d, "q")?, "q", &[Some(n * m)], &["n*m"], true)?.data;
                let c = CoupledQuadratic::new(n, m, mats, lin)?;
                (Agents::quadratic(c), None)
            }
            "custom" => {
                let c = Arc::new(PyCustomCost::new(
                    n,
                    m,
                    item(d, "gradient")?.unbind(),
                    item(d, "cost")?.unbind(),
                ));
                (Agents::custom(c.clone())?, Some(c))
            }
            other => {
                return Err(scenario_err(py, format!("pickled state: unknown agents kind {other:?}")).into());
            }
        };
        for (key, with) in [
            ("alpha", Agents::with_alpha as fn(Agents, Vec<f64>) -> _),
            ("beta", Agents::with_beta),
        ] {
            let v = item(d, key)?;
            if !v.is_none() {
                let v = float_array(py, &v, key, &[Some(n * m)], &["n*m"], true)?.data;
                inner = with(inner, v)?;
            }
        }
        Ok(Self { inner, custom })
    }
}
