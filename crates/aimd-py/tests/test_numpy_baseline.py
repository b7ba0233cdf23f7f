"""The numpy baseline of the performance table (benches/python/numpy_daimd.py) computes the
engine's D-AIMD trajectory: otherwise the speed-up it is quoted against means nothing."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

import aimd


@pytest.fixture(scope="module")
def baseline(repo):
    path = repo / "benches" / "python" / "numpy_daimd.py"
    spec = importlib.util.spec_from_file_location("numpy_daimd", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("n", [60, 257])
def test_same_trajectory_as_the_engine(baseline, n):
    scenario = aimd.Scenario(
        [aimd.Resource(r.name, r.capacity * n / 60, r.alpha, r.beta, r.gamma_norm) for r in aimd.Resource.paper()],
        aimd.Agents.tourist(n, seed=3),
    )
    terms = scenario.agents.terms()
    res = scenario.resources
    d = baseline.DAimd(
        baseline.scaling_coefficients(n, terms, gamma=np.array([r.gamma_norm for r in res])),
        np.array([r.capacity * r.threshold for r in res]),
        alpha=np.array([r.alpha for r in res]),
        beta=np.array([r.beta for r in res]),
    )
    engine = aimd.Engine(scenario, "deterministic", delay=1)
    decreases = 0
    for k in range(1, 3001):
        engine.step()
        d.step()
        assert list(engine.last_bits) == list(d.sent_acted), f"bits differ at step {k}"
        decreases += sum(engine.last_bits)
        if k % 100 == 0 or k < 20:
            np.testing.assert_allclose(d.x.T, engine.demand, rtol=1e-12, atol=0, err_msg=f"x, step {k}")
            np.testing.assert_allclose(d.xbar.T, engine.average, rtol=1e-12, atol=0, err_msg=f"xbar, step {k}")
    # The comparison covers the decrease, not only the additive increases.
    assert decreases > 300
    assert np.array_equal(engine.events, d.events)


def test_scaling_coefficients_are_the_gradient_over_x(baseline):
    n = 40
    agents = aimd.Agents.tourist(n, seed=5)
    a, b, c = baseline.scaling_coefficients(n, agents.terms(), gamma=np.ones(3))
    xs = np.linspace(0.1, 1.7, n)
    x = np.stack([xs, xs[::-1], np.full(n, 0.9)], axis=1)
    y = (x * x).T
    top = np.array(baseline.TOP)[:, None]
    ratio = a + b * y + c * y**top
    np.testing.assert_allclose(ratio, (agents.gradient(x) / x).T, rtol=1e-13)
