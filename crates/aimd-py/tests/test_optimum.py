"""optimum(): methods agree, KKT holds, errors."""

from __future__ import annotations

import numpy as np
import pytest

import aimd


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
