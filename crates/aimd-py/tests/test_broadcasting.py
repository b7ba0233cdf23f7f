"""Per-agent arrays broadcast by numpy's rules: a scalar, a per-resource ``(m,)``
array or an ``(n, 1)`` column stands for the full ``(n, m)`` array."""

from __future__ import annotations

import numpy as np
import pytest

import aimd

N, M = 5, 3


@pytest.fixture()
def agents():
    return aimd.Agents.tourist(N, seed=1)


@pytest.mark.parametrize("method", ["with_alpha", "with_beta"])
@pytest.mark.parametrize(
    "given",
    [0.5, np.float32(0.5), [0.3, 0.4, 0.5], np.array([[0.1], [0.2], [0.3], [0.4], [0.5]]), np.full((N, M), 0.25)],
    ids=["scalar", "numpy-scalar", "per-resource", "per-agent-column", "full"],
)
def test_with_alpha_and_beta_broadcast(agents, method, given):
    full = np.broadcast_to(np.asarray(given, dtype=float), (N, M))
    a = getattr(agents, method)(given)
    b = getattr(agents, method)(full.copy())
    attr = method.removeprefix("with_")
    assert np.array_equal(getattr(a, attr), full)
    assert np.array_equal(getattr(a, attr), getattr(b, attr))


def test_broadcast_runs_equal_the_full_arrays(agents):
    s1 = aimd.Scenario(aimd.Resource.paper(), agents.with_alpha([0.02, 0.03, 0.025]).with_beta(0.6))
    s2 = aimd.Scenario(aimd.Resource.paper(), agents.with_alpha(np.tile([0.02, 0.03, 0.025], (N, 1))).with_beta(np.full((N, M), 0.6)))
    r1, r2 = (aimd.simulate(s, steps=300, optimum=False) for s in (s1, s2))
    assert np.array_equal(r1.average, r2.average)


def test_bad_shapes_and_values_name_the_argument(agents):
    with pytest.raises(aimd.ScenarioError, match=r"alpha has shape \(2,\): expected a scalar or an array that broadcasts to shape \(n, m\) = \(5, 3\)"):
        agents.with_alpha([0.1, 0.2])
    with pytest.raises(aimd.ScenarioError, match=r"beta has shape \(5, 3, 1\)"):
        agents.with_beta(np.zeros((N, M, 1)))
    with pytest.raises(aimd.ScenarioError, match=r"alpha\[0, 1\] = -0\.1 is out of range"):
        agents.with_alpha([0.1, -0.1, 0.1])
    with pytest.raises(aimd.ScenarioError, match=r"beta\[0, 0\] = NaN is out of range|beta\[0, 0\] = nan"):
        agents.with_beta(float("nan"))


def test_terms_scalars_and_points(agents):
    a = aimd.Agents.from_terms([0, 1, 2], [0, 0, 0], 2.0, 2.0)
    b = aimd.Agents.from_terms([0, 1, 2], [0, 0, 0], [2.0, 2.0, 2.0], [2.0, 2.0, 2.0])
    assert np.array_equal(a.terms()["coef"], b.terms()["coef"])
    point = np.array([1.0, 2.0, 3.0])
    assert np.array_equal(agents.cost(point), agents.cost(np.tile(point, (N, 1))))
    assert np.array_equal(agents.gradient(point), agents.gradient(np.tile(point, (N, 1))))
    Q = np.array([[[2.0, 0.5], [0.5, 1.0]]] * 3)
    q1 = aimd.Agents.quadratic(Q, [0.1, 0.2])
    q2 = aimd.Agents.quadratic(Q, np.tile([0.1, 0.2], (3, 1)))
    x = np.ones((3, 2))
    assert np.array_equal(q1.cost(x), q2.cost(x))
