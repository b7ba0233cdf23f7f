"""Resources, agents and scenarios: constructors, accessors, validation."""

from __future__ import annotations

import numpy as np
import pytest

import aimd
from conftest import quartic_terms


def test_resource_fields_and_repr():
    r = aimd.Resource("RAM", 32.0, 0.025, 0.7, 1 / 90, threshold=0.9)
    assert (r.name, r.capacity, r.alpha, r.beta, r.gamma_norm, r.threshold) == (
        "RAM", 32.0, 0.025, 0.7, 1 / 90, 0.9,
    )
    assert repr(r).startswith("Resource('RAM', capacity=32.0")
    assert aimd.Resource("RAM", 32.0, 0.025, 0.7, 1 / 90).threshold == 1.0
    assert r == aimd.Resource("RAM", 32.0, 0.025, 0.7, 1 / 90, 0.9)
    assert [x.name for x in aimd.Resource.paper()] == ["RAM", "CPU", "disk"]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"capacity": -1.0}, "capacity = -1 is out of range: expected a finite number > 0"),
        ({"alpha": 0.0}, "alpha = 0 is out of range"),
        ({"beta": 1.0}, "beta = 1 is out of range: expected a number in [0, 1)"),
        ({"gamma_norm": float("nan")}, "gamma_norm = NaN is out of range"),
        ({"threshold": 1.5}, "threshold = 1.5 is out of range: expected a number in (0, 1]"),
        ({"name": " "}, "name"),
    ],
)
def test_resource_validation(kwargs, message):
    args = {"name": "R", "capacity": 1.0, "alpha": 0.1, "beta": 0.5, "gamma_norm": 0.1}
    args.update(kwargs)
    with pytest.raises(aimd.ScenarioError) as e:
        aimd.Resource(**args)
    assert message in str(e.value)
    assert isinstance(e.value, ValueError) and isinstance(e.value, aimd.AimdError)


def test_tourist_agents():
    a = aimd.Agents.tourist(60, seed=1)
    assert (a.n, a.m, a.kind) == (60, 3, "separable")
    assert a.alpha is None and a.beta is None
    t = a.terms()
    assert set(t) == {"agent", "resource", "coef", "power"}
    assert t["agent"].dtype == np.int64 and t["coef"].dtype == np.float64
    assert set(np.unique(t["agent"])) == set(range(60))
    # The same draw as the paper scenario.
    x = np.full((60, 3), 0.5)
    np.testing.assert_array_equal(a.cost(x), aimd.Scenario.paper(1).agents.cost(x))
    assert not np.array_equal(a.cost(x), aimd.Agents.tourist(60, seed=2).cost(x))
    with pytest.raises(aimd.ScenarioError, match="n = 0"):
        aimd.Agents.tourist(0)


def test_from_terms_evaluates_costs_and_gradients():
    n, m = 5, 2
    a, b, terms = quartic_terms(n, m, seed=4)
    agents = aimd.Agents.from_terms(*terms)
    assert (agents.n, agents.m) == (n, m)
    x = np.random.default_rng(0).uniform(0.1, 2.0, size=(n, m))
    np.testing.assert_allclose(agents.cost(x), (a * x**2 + b * x**4).sum(axis=1), rtol=1e-14)
    np.testing.assert_allclose(agents.gradient(x), 2 * a * x + 4 * b * x**3, rtol=1e-14)
    # Terms read back, and explicit n, m.
    back = agents.terms()
    again = aimd.Agents.from_terms(back["agent"], back["resource"], back["coef"], back["power"], n=n, m=m)
    np.testing.assert_array_equal(again.cost(x), agents.cost(x))


@pytest.mark.parametrize(
    "change, message",
    [
        ({"coef": [1.0, -2.0]}, "coef[1] = -2 is out of range: expected a finite number >= 0"),
        ({"coef": [1.0, float("nan")]}, "coef[1] = NaN is out of range"),
        ({"power": [2.0, 0.5]}, "power[1] = 0.5 is out of range: expected a finite number >= 1"),
        ({"agent": [0.0, 1.0]}, "agent has dtype float64: expected an array of integers"),
        ({"agent": [0, -1]}, "agent[1] = -1 is out of range"),
        ({"resource": [0]}, "resource has 1 entries but agent has 2"),
        ({"coef": [1.0, 2.0, 3.0]}, "coef has shape (3,): expected a scalar or an array that broadcasts to shape (len(agent),) = (2,)"),
        ({"coef": ["a", "b"]}, "coef has dtype <U1: expected an array of real numbers"),
        ({"agent": [[0, 1]]}, "agent has shape (1, 2): expected a 1-d array"),
        ({"power": [2.0, 1.0]}, "agent 1"),  # agent 1 has only a linear term
    ],
)
def test_from_terms_validation(change, message):
    args = {"agent": [0, 1], "resource": [0, 0], "coef": [1.0, 2.0], "power": [2.0, 2.0]}
    args.update(change)
    with pytest.raises(aimd.ScenarioError) as e:
        aimd.Agents.from_terms(**args)
    assert message in str(e.value)


def test_from_csv(tmp_path):
    n, m = 4, 2
    a, b, (agent, resource, coef, power) = quartic_terms(n, m, seed=2)
    path = tmp_path / "agents.csv"
    rows = ["agent,resource,coef,power"] + [
        f"{i},{j},{float(c)!r},{float(p)!r}" for i, j, c, p in zip(agent, resource, coef, power)
    ]
    path.write_text("\n".join(rows) + "\n")
    from_csv = aimd.Agents.from_csv(path)
    from_terms = aimd.Agents.from_terms(agent, resource, coef, power)
    x = np.full((n, m), 0.7)
    np.testing.assert_array_equal(from_csv.gradient(x), from_terms.gradient(x))
    bad = tmp_path / "bad.csv"
    bad.write_text("agent,resource,coef,power\n0,0,-1.0,2\n")
    with pytest.raises(aimd.ScenarioError, match=r"bad.csv:2:.*coef"):
        aimd.Agents.from_csv(bad)
    with pytest.raises(aimd.ScenarioError, match="cannot access"):
        aimd.Agents.from_csv(tmp_path / "missing.csv")


def test_quadratic_agents():
    Q = np.array([[[2.0, 0.5], [0.5, 1.0]], [[1.0, 0.0], [0.0, 3.0]]])
    q = np.array([[0.0, 1.0], [1.0, 0.0]])
    agents = aimd.Agents.quadratic(Q, q)
    assert (agents.n, agents.m, agents.kind) == (2, 2, "quadratic")
    x = np.array([[1.0, 2.0], [0.5, 1.5]])
    want = np.einsum("nij,nj->ni", Q, x) + q
    np.testing.assert_allclose(agents.gradient(x), want, rtol=1e-15)
    np.testing.assert_allclose(
        agents.cost(x), 0.5 * np.einsum("ni,nij,nj->n", x, Q, x) + (q * x).sum(axis=1), rtol=1e-15
    )


@pytest.mark.parametrize(
    "Q, q, message",
    [
        (np.ones((2, 2, 3)), np.zeros((2, 2)), "Q has shape (2, 2, 3): expected shape (n, m, m)"),
        (np.ones((2, 2)), np.zeros((2, 2)), "Q has shape (2, 2): expected shape (n, m, m)"),
        (np.eye(2)[None].repeat(2, 0), np.zeros((2, 3)), "q has shape (2, 3): expected a scalar or an array that broadcasts to shape (n, m) = (2, 2)"),
        (np.eye(2)[None].repeat(2, 0), -np.ones((2, 2)), "q[0][0] = -1 is out of range"),
        (np.full((1, 1, 1), np.nan), np.zeros((1, 1)), "Q[0, 0, 0] = NaN is out of range: expected a finite"),
        (np.array([[[1.0, 2.0], [2.0, 1.0]]]), np.zeros((1, 2)), "not positive definite"),
        (np.array([[[1.0, 0.5], [0.0, 1.0]]]), np.zeros((1, 2)), "not symmetric"),
    ],
)
def test_quadratic_validation(Q, q, message):
    with pytest.raises(aimd.ScenarioError) as e:
        aimd.Agents.quadratic(Q, q)
    assert message in str(e.value)


def test_per_agent_alpha_beta():
    agents = aimd.Agents.tourist(3)
    alpha = np.arange(1, 10, dtype=float).reshape(3, 3) / 100
    with_a = agents.with_alpha(alpha)
    np.testing.assert_array_equal(with_a.alpha, alpha)
    assert agents.alpha is None  # the original is unchanged
    beta = np.full((3, 3), 0.5)
    np.testing.assert_array_equal(with_a.with_beta(beta).beta, beta)
    with pytest.raises(aimd.ScenarioError, match=r"alpha\[1, 2\] = 0 is out of range"):
        agents.with_alpha(np.where(np.arange(9).reshape(3, 3) == 5, 0.0, 0.1))
    with pytest.raises(aimd.ScenarioError, match=r"beta\[0, 0\] = 1 is out of range"):
        agents.with_beta(np.ones((3, 3)))
    with pytest.raises(aimd.ScenarioError, match=r"alpha has shape \(2,\): expected a scalar or an array that broadcasts to shape \(n, m\) = \(3, 3\)"):
        agents.with_alpha(np.ones(2))


def test_custom_agents_validation():
    g = lambda x, s: x  # noqa: E731
    assert aimd.Agents.custom(2, 3, gradient=g, cost=g).kind == "custom"
    with pytest.raises(aimd.ScenarioTypeError, match="gradient = 1.0 \\(float\\) has the wrong type: expected a callable"):
        aimd.Agents.custom(2, 3, gradient=1.0, cost=g)
    with pytest.raises(aimd.ScenarioError, match="m = 0"):
        aimd.Agents.custom(2, 0, gradient=g, cost=g)


def test_scenario_in_code(small_resources):
    _, _, terms = quartic_terms(4, 2, seed=1)
    s = aimd.Scenario(small_resources, aimd.Agents.from_terms(*terms))
    assert (s.n_agents, s.n_resources) == (4, 2)
    np.testing.assert_array_equal(s.capacities, [10.0, 6.0])
    assert [r.name for r in s.resources] == ["A", "B"]
    assert s.runs == {}
    assert s.agents.n == 4
    with pytest.raises(aimd.ScenarioError, match="defined over 2 resources but 3 resources are given"):
        aimd.Scenario(small_resources + [aimd.Resource("C", 1.0, 0.1, 0.5, 0.1)], aimd.Agents.from_terms(*terms))
    with pytest.raises(aimd.ScenarioError, match=r"resources\[1\].name"):
        aimd.Scenario([small_resources[0], small_resources[0]], aimd.Agents.from_terms(*terms))
    with pytest.raises(aimd.ScenarioError, match="no resources"):
        aimd.Scenario([], aimd.Agents.from_terms(*terms))


def test_scenario_from_toml(repo, tmp_path):
    s = aimd.Scenario.from_toml(repo / "scenarios" / "paper.toml")
    assert s.n_agents == 60 and [r.name for r in s.resources] == ["RAM", "CPU", "disk"]
    assert list(s.runs) == ["d-aimd", "s-aimd"]
    d = s.runs["d-aimd"]
    assert (d.name, d.algorithm, d.steps, d.record_every, d.trace, d.optimum) == (
        "d-aimd", "deterministic", 30000, 10, [42], "auto",
    )
    assert s.runs["s-aimd"].seed == 1
    x = np.full((60, 3), 0.3)
    np.testing.assert_array_equal(s.agents.cost(x), aimd.Scenario.paper(1).agents.cost(x))
    text = aimd.example_scenario()
    assert aimd.Scenario.from_toml_str(text).n_agents == 60
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("beta = 0.7", "beta = 1.7"))
    with pytest.raises(aimd.ScenarioError, match=r"resources\[0\]\.beta = 1.7 is out of range"):
        aimd.Scenario.from_toml(bad)
    with pytest.raises(aimd.ScenarioError, match="cannot access"):
        aimd.Scenario.from_toml(tmp_path / "nope.toml")
