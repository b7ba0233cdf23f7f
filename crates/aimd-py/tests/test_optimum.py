"""optimum(): methods agree, KKT holds, errors."""

from __future__ import annotations

import numpy as np
import pytest

import aimd
from conftest import quartic_terms


def test_methods_agree_and_satisfy_kkt(paper):
    sep = aimd.optimum(paper, "separable")
    con = aimd.optimum(paper, method="clarabel")
    auto = aimd.optimum(paper)
    assert (sep.method, con.method, auto.method) == ("separable", "clarabel", "separable")
    assert sep.x.shape == (60, 3) and sep.prices.shape == (3,)
    np.testing.assert_allclose(sep.x, con.x, atol=1e-6)
    np.testing.assert_allclose(sep.prices, con.prices, rtol=1e-6)
    np.testing.assert_allclose(sep.x.sum(axis=0), [32, 20, 25], rtol=1e-12)
    assert sep.objective == pytest.approx(paper.agents.cost(sep.x).sum(), rel=1e-12)
    # Consensus of derivatives at x*: every positive share has gradient = price.
    g = paper.agents.gradient(sep.x)
    pos = sep.x > 1e-9
    np.testing.assert_allclose(g[pos], np.broadcast_to(sep.prices, g.shape)[pos], rtol=1e-8)
    assert sep.iterations >= 1 and sep.seconds >= 0 and sep.warning is None
    assert "Optimum(method='separable'" in repr(sep)


def test_quadratic_uses_the_dual_method_and_clarabel_on_request():
    # f_0 = x^2, f_1 = x^2 / 2 + x, capacity 3: x* = (4/3, 5/3), mu = 8/3.
    s = aimd.Scenario(
        [aimd.Resource("R", 3.0, 0.01, 0.5, 0.1)],
        aimd.Agents.quadratic(np.array([[[2.0]], [[1.0]]]), np.array([[0.0], [1.0]])),
    )
    o = aimd.optimum(s)
    assert (o.method, o.status, o.warning) == ("dual", "optimal", None)
    np.testing.assert_allclose(o.x[:, 0], [4 / 3, 5 / 3], rtol=1e-15)
    np.testing.assert_allclose(o.prices, [8 / 3], rtol=1e-15)
    assert aimd.optimum(s, "dual").x.tolist() == o.x.tolist()
    c = aimd.optimum(s, "clarabel")
    assert c.method == "clarabel"
    np.testing.assert_allclose(c.x[:, 0], [4 / 3, 5 / 3], atol=1e-7)
    np.testing.assert_allclose(c.prices, [8 / 3], atol=1e-7)
    with pytest.raises(aimd.ScenarioError, match="separable"):
        aimd.optimum(s, "separable")
    with pytest.raises(aimd.ScenarioError, match='optimum method = dual is out of range'):
        aimd.optimum(aimd.Scenario.paper(seed=1), "dual")


def test_optimum_errors(paper):
    with pytest.raises(aimd.SolverError, match="MaxIterations"):
        aimd.optimum(paper, "clarabel", max_iter=1)
    with pytest.raises(aimd.ScenarioError, match='method = "newton" is out of range'):
        aimd.optimum(paper, "newton")
    with pytest.raises(aimd.ScenarioError, match="max_iter = 0 is out of range"):
        aimd.optimum(paper, max_iter=0)
    with pytest.raises(aimd.ScenarioError, match="tolerance = 1 is out of range"):
        aimd.optimum(paper, tolerance=1.0)
    huge = aimd.Scenario([aimd.Resource("R", 1e200, 1.0, 0.5, 1.0)], aimd.Agents.from_terms([0], [0], [1.0], [2.0]))
    with pytest.raises(aimd.SolverError, match="NonFinite"):
        aimd.optimum(huge)
    # SolverError and NumericalError are AimdErrors but not ValueErrors.
    assert issubclass(aimd.SolverError, aimd.AimdError) and not issubclass(aimd.SolverError, ValueError)
    assert issubclass(aimd.NumericalError, aimd.AimdError)


def test_every_answer_carries_its_certificate(paper):
    for method in ("separable", "clarabel"):
        o = aimd.optimum(paper, method)
        assert (o.status, o.success) == ("optimal", True), (method, o.kkt)
        keys = {"capacity", "negativity", "stationarity", "dual_feasibility", "complementarity", "objective_gap"}
        assert set(o.kkt) == keys | {"max_violation"}
        assert o.kkt["max_violation"] == max(o.kkt[k] for k in keys) <= 1e-6
        # The capacity residual is the one the user can check by hand.
        caps = paper.capacities
        assert o.kkt["capacity"] == pytest.approx(np.max(np.abs(o.x.sum(axis=0) - caps) / caps), abs=1e-15)
        assert f"status='{o.status}'" in repr(o)


def test_a_strict_tolerance_makes_an_answer_inaccurate_or_an_error(paper):
    worst = aimd.optimum(paper, "clarabel").kkt["max_violation"]
    strict = max(worst / 10, 1e-15)
    if worst > strict:
        o = aimd.optimum(paper, "clarabel", kkt_tolerance=strict, inaccurate_tolerance=1.0)
        if o.status == "inaccurate":
            assert not o.success and "inaccurate" in o.warning
        else:  # a retry found a better iterate
            assert o.success and o.kkt["max_violation"] <= strict
    with pytest.raises(aimd.ScenarioError, match="inaccurate_tolerance = 0.000000001 is out of range"):
        aimd.optimum(paper, kkt_tolerance=1e-6, inaccurate_tolerance=1e-9)
    with pytest.raises(aimd.ScenarioError, match="kkt_tolerance = 0.5 is out of range"):
        aimd.optimum(paper, kkt_tolerance=0.5)


def test_a_run_reports_the_status_of_its_optimum(paper):
    r = aimd.simulate(paper, steps=50)
    assert r.optimum_status == "optimal" and r.reference.success
    assert aimd.simulate(paper, steps=50, optimum=False).optimum_status is None


def test_an_optimum_of_another_scenario_is_refused():
    s1, s2 = aimd.Scenario.paper(seed=1), aimd.Scenario.paper(seed=2)
    other = aimd.optimum(s2)
    assert other.fingerprint != aimd.optimum(s1).fingerprint
    assert aimd.optimum(s1, "clarabel").fingerprint == aimd.optimum(s1).fingerprint
    with pytest.raises(aimd.ScenarioError, match="optimum = .*solved for other costs or capacities"):
        aimd.simulate(s1, steps=2000, optimum=other)
    # Its own optimum is accepted, also after pickling.
    import pickle

    own = pickle.loads(pickle.dumps(aimd.optimum(s1)))
    assert aimd.simulate(s1, steps=50, optimum=own).optimum_status == "optimal"


# --- custom costs: the dual method ---------------------------------------------------------


def _python_quadratic(Q, q, calls):
    """0.5 x^T Q_i x + q_i^T x in numpy, counting the calls and the rows of each."""

    def gradient(x, agents):
        calls.append(x.shape[0])
        return np.einsum("ijk,ik->ij", Q[agents], x) + q[agents]

    def cost(x, agents):
        calls.append(x.shape[0])
        return 0.5 * np.einsum("ij,ijk,ik->i", x, Q[agents], x) + (q[agents] * x).sum(axis=1)

    return gradient, cost


def _random_quadratic(n, m, seed):
    rng = np.random.default_rng(seed)
    L = rng.uniform(-0.6, 0.6, size=(n, m, m))
    Q = np.einsum("nij,nkj->nik", L, L) + rng.uniform(0.5, 2.0, size=(n, 1, 1)) * np.eye(m)
    Q = 0.5 * (Q + Q.transpose(0, 2, 1))
    q = np.where(rng.random((n, m)) < 0.1, rng.uniform(5, 20, size=(n, m)), rng.uniform(0, 1, size=(n, m)))
    return Q, q


def test_a_python_cost_is_solved_by_the_dual_method():
    n, m = 50, 3
    Q, q = _random_quadratic(n, m, seed=4)
    res = [aimd.Resource(f"R{j}", c, 0.01, 0.5, 0.1) for j, c in enumerate([40.0, 55.0, 70.0])]
    calls = []
    gradient, cost = _python_quadratic(Q, q, calls)
    custom = aimd.Scenario(res, aimd.Agents.custom(n, m, gradient=gradient, cost=cost))
    o = aimd.optimum(custom)
    assert (o.method, o.status, o.success) == ("dual", "optimal", True), o.kkt
    assert o.kkt["max_violation"] <= 1e-9
    # The same problem as native coupled quadratics, solved exactly.
    want = aimd.optimum(aimd.Scenario(res, aimd.Agents.quadratic(Q, q)), "dual")
    np.testing.assert_allclose(o.x, want.x, rtol=0, atol=1e-6 * want.x.max())
    np.testing.assert_allclose(o.prices, want.prices, rtol=1e-6)
    assert o.objective == pytest.approx(want.objective, rel=1e-9)
    # Every call took the whole population: Python is called per block, never per agent,
    # except for line-search trials over the agents still searching.
    assert calls and max(calls) == n
    assert o.iterations <= len(calls) < 3000
    assert aimd.optimum(custom, "dual").x.tolist() == o.x.tolist()
    with pytest.raises(aimd.ScenarioError, match="no conic form"):
        aimd.optimum(custom, "clarabel")
    with pytest.raises(aimd.ScenarioError, match='"auto" or "dual" for custom costs'):
        aimd.optimum(custom, "separable")


def test_a_run_with_a_python_cost_measures_against_its_own_optimum(small_resources):
    n, m = 30, 2
    a, b, terms = quartic_terms(n, m, seed=5)
    custom = aimd.Agents.custom(
        n,
        m,
        gradient=lambda x, s: 2.0 * a[s] * x + 4.0 * b[s] * x**3,
        cost=lambda x, s: (a[s] * x**2 + b[s] * x**4).sum(axis=1),
    )
    s = aimd.Scenario(small_resources, custom)
    native = aimd.Scenario(small_resources, aimd.Agents.from_terms(*terms))
    o, want = aimd.optimum(s), aimd.optimum(native)
    assert o.method == "dual" and o.success
    np.testing.assert_allclose(o.x, want.x, rtol=1e-6, atol=1e-9)
    r = aimd.simulate(s, steps=400, optimum=True)
    assert r.optimum_status == "optimal" and r.reference.method == "dual"
    ref = aimd.simulate(native, steps=400)
    np.testing.assert_allclose(r.timeseries["cost_ratio"], ref.timeseries["cost_ratio"], rtol=1e-6)


def test_a_python_cost_returning_nan_is_an_error_naming_the_agent():
    n, m = 8, 2

    def gradient(x, agents):
        g = 2.0 * x
        g[5 - agents.start, 1] = np.nan  # agent 5
        return g

    s = aimd.Scenario(
        [aimd.Resource("A", 4.0, 0.01, 0.5, 0.1), aimd.Resource("B", 4.0, 0.01, 0.5, 0.1)],
        aimd.Agents.custom(n, m, gradient=gradient, cost=lambda x, a: (x * x).sum(axis=1)),
    )
    with pytest.raises(aimd.SolverError, match=r"gradient along resource 1 of agent 5 at x = \[0\.5, 0\.5\] is NaN"):
        aimd.optimum(s)
