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


def test_quadratic_uses_clarabel():
    # f_0 = x^2, f_1 = x^2 / 2 + x, capacity 3: x* = (4/3, 5/3), mu = 8/3.
    s = aimd.Scenario(
        [aimd.Resource("R", 3.0, 0.01, 0.5, 0.1)],
        aimd.Agents.quadratic(np.array([[[2.0]], [[1.0]]]), np.array([[0.0], [1.0]])),
    )
    o = aimd.optimum(s)
    assert o.method == "clarabel"
    np.testing.assert_allclose(o.x[:, 0], [4 / 3, 5 / 3], atol=1e-7)
    np.testing.assert_allclose(o.prices, [8 / 3], atol=1e-7)
    with pytest.raises(aimd.ScenarioError, match="separable"):
        aimd.optimum(s, "separable")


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
