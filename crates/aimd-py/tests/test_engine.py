"""Engine: stepping by hand equals simulate; snapshot semantics; errors."""

from __future__ import annotations

import numpy as np
import pytest

import aimd


@pytest.mark.parametrize("algorithm", ["deterministic", "stochastic", "classic"])
def test_stepping_equals_simulate(paper, algorithm):
    r = aimd.simulate(paper, algorithm, steps=2500, seed=9, optimum=False)
    e = aimd.Engine(paper, algorithm, seed=9)
    assert e.step_count == 0 and e.algorithm == algorithm
    np.testing.assert_array_equal(e.demand, 0.0)
    e.step(1000)
    for _ in range(500):
        e.step()
    assert e.step(1000) == 2500 == e.step_count
    np.testing.assert_array_equal(e.demand, r.demand)
    np.testing.assert_array_equal(e.average, r.average)
    np.testing.assert_array_equal(e.events, r.events)
    np.testing.assert_array_equal(e.lambda_clamped, r.lambda_clamped)
    np.testing.assert_array_equal(e.gradient(), r.gradient)
    np.testing.assert_allclose(e.total_demand, r.demand.sum(axis=0), rtol=1e-12)


def test_delay_and_threads(paper):
    r = aimd.simulate(paper, "stochastic", steps=700, seed=2, delay=3, optimum=False)
    e = aimd.Engine(paper, "stochastic", seed=2, delay=3, threads=1)
    e.step(700)
    np.testing.assert_array_equal(e.average, r.average)


def test_views_are_read_only_snapshots(paper):
    e = aimd.Engine(paper)
    e.step(10)
    d = e.demand
    assert d.shape == (60, 3) and d.dtype == np.float64 and not d.flags.writeable
    assert e.demand is d and e.average is e.average  # no copy until the next step
    with pytest.raises(ValueError):
        d[0, 0] = 1.0
    before = d.copy()
    e.step()
    np.testing.assert_array_equal(d, before)  # an array you hold keeps its step
    assert e.demand is not d
    assert len(e.last_bits) == 3
    assert e.scenario.n_agents == 60
    del e
    assert d.sum() == before.sum()  # still valid after the engine is gone


def test_engine_errors(paper):
    e = aimd.Engine(paper)
    with pytest.raises(aimd.ScenarioError, match=r"k = 0 is out of range: expected an integer in \[1, 2\^64 - 1\]"):
        e.step(0)
    with pytest.raises(aimd.ScenarioError, match='algorithm = "x" is out of range'):
        aimd.Engine(paper, "x")
    with pytest.raises(aimd.ScenarioError, match="threads = 0 is out of range"):
        aimd.Engine(paper, threads=0)
    r = aimd.Resource("R", 1.0, 1e10, 0.5, 1.0)
    bad = aimd.Engine(aimd.Scenario([r], aimd.Agents.from_terms([0, 1], [0, 0], [1.0, 1.0], [40.0, 40.0])))
    with pytest.raises(aimd.NumericalError, match="non-finite"):
        bad.step(100)
    with pytest.raises(aimd.AimdError, match="a previous step failed"):
        bad.step()
