"""Scenarios, agents, optima and results pickle, so multiprocessing, joblib, Dask
and Ray can carry them; what comes back runs to the same numbers and stays read-only."""

from __future__ import annotations

import copy
import multiprocessing
import pickle

import numpy as np
import pytest

import aimd


def roundtrip(obj):
    return pickle.loads(pickle.dumps(obj))


def same_run(a: aimd.Scenario, b: aimd.Scenario, **kw) -> None:
    ra = aimd.simulate(a, steps=200, optimum=False, **kw)
    rb = aimd.simulate(b, steps=200, optimum=False, **kw)
    assert np.array_equal(ra.average, rb.average)
    assert np.array_equal(ra.events, rb.events)


def test_tourist_scenario_runs_the_same_after_pickling():
    s = aimd.Scenario.paper(seed=1)
    t = roundtrip(s)
    assert repr(t) == repr(s)
    assert [r.name for r in t.resources] == ["RAM", "CPU", "disk"]
    assert t.resources == s.resources
    same_run(s, t, algorithm="stochastic", seed=4)
    for k, v in s.agents.terms().items():
        assert np.array_equal(v, t.agents.terms()[k])


def test_scenario_file_keeps_its_runs():
    s = aimd.Scenario.from_toml_str(aimd.example_scenario())
    t = roundtrip(s)
    assert list(t.runs) == list(s.runs)
    for name in s.runs:
        assert repr(t.runs[name]) == repr(s.runs[name])
        a = aimd.simulate(s, run=name, steps=300, optimum=False)
        b = aimd.simulate(t, run=name, steps=300, optimum=False)
        assert np.array_equal(a.average, b.average)


def test_agents_of_every_kind_with_per_agent_parameters():
    rng = np.random.default_rng(5)
    n, m = 6, 2
    A = rng.normal(size=(n, m, m))
    Q = np.einsum("nij,nkj->nik", A, A) + 2 * np.eye(m)
    quad = aimd.Agents.quadratic(Q, rng.uniform(0, 1, (n, m))).with_alpha(rng.uniform(0.01, 0.03, (n, m)))
    sep = aimd.Agents.from_terms(
        [0, 1, 2, 0, 1, 2, 2], [0, 0, 0, 1, 1, 1, 1], [1.0, 2.0, 3.0, 4.0, 0.5, 1.5, 0.2], [2.0, 3.0, 2.5, 2.0, 2.0, 4.0, 1.0]
    )
    sep = sep.with_beta(rng.uniform(0.2, 0.8, (3, 2)))
    for agents in (quad, sep):
        back = roundtrip(agents)
        assert (back.n, back.m, back.kind) == (agents.n, agents.m, agents.kind)
        x = rng.uniform(0.5, 2.0, (agents.n, agents.m))
        assert np.array_equal(back.cost(x), agents.cost(x))
        assert np.array_equal(back.gradient(x), agents.gradient(x))
        for attr in ("alpha", "beta"):
            mine, theirs = getattr(agents, attr), getattr(back, attr)
            assert (mine is None) == (theirs is None)
            if mine is not None:
                assert np.array_equal(mine, theirs)
        res = [aimd.Resource(f"r{j}", 2.0, 0.02, 0.6, 0.1) for j in range(agents.m)]
        same_run(aimd.Scenario(res, agents), aimd.Scenario(res, back))


def _weighted_gradient(x, agents):
    return 2 * x


def _weighted_cost(x, agents):
    return (x**2).sum(axis=1)


def test_custom_costs_pickle_their_functions():
    agents = aimd.Agents.custom(4, 2, gradient=_weighted_gradient, cost=_weighted_cost)
    back = roundtrip(agents)
    assert back.kind == "custom"
    assert np.array_equal(back.gradient(np.ones((4, 2))), 2 * np.ones((4, 2)))
    lam = aimd.Agents.custom(4, 2, gradient=lambda x, s: x, cost=lambda x, s: x.sum(axis=1))
    with pytest.raises((pickle.PicklingError, AttributeError, TypeError)):
        pickle.dumps(lam)


def test_optimum_and_result_pickle_and_stay_read_only():
    s = aimd.Scenario.paper(seed=1)
    opt = aimd.optimum(s)
    back = roundtrip(opt)
    assert (back.method, back.objective, back.iterations) == (opt.method, opt.objective, opt.iterations)
    assert np.array_equal(back.x, opt.x) and np.array_equal(back.prices, opt.prices)
    r = aimd.simulate(s, "stochastic", steps=300, seed=2, trace=[3, 7], optimum=opt)
    b = roundtrip(r)
    assert repr(b) == repr(r)
    for name in ("average", "demand", "gradient", "events", "bits_lost", "optimum", "prices", "capacities"):
        mine, theirs = getattr(r, name), getattr(b, name)
        assert np.array_equal(mine, theirs), name
        assert theirs.dtype == mine.dtype and theirs.shape == mine.shape, name
        with pytest.raises(ValueError):
            theirs.setflags(write=True)
    for col, v in r.timeseries.items():
        w = b.timeseries[col]
        assert np.array_equal(v, w, equal_nan=v.dtype.kind == "f"), col
        with pytest.raises(ValueError):
            w.setflags(write=True)
    assert sorted(b.traces) == [3, 7]
    assert np.array_equal(b.traces[7].average, r.traces[7].average)
    with pytest.raises(ValueError):
        b.traces[7].average.setflags(write=True)
    assert b.reference.objective == opt.objective
    assert b.optimum_cost == r.optimum_cost and b.complete and b.steps == 300
    assert b.to_pandas().equals(r.to_pandas())
    # A restored optimum is as good as the original for the next run.
    again = aimd.simulate(s, "stochastic", steps=300, seed=2, trace=[3, 7], optimum=back)
    assert np.array_equal(again.timeseries["cost_ratio"], r.timeseries["cost_ratio"])


def test_copy_and_deepcopy():
    s = aimd.Scenario.paper(seed=1)
    same_run(s, copy.deepcopy(s))
    r = aimd.simulate(s, steps=50)
    assert np.array_equal(copy.copy(r).average, r.average)


def _run_in_worker(args):
    scenario, seed = args
    return aimd.simulate(scenario, "stochastic", steps=200, seed=seed, optimum=False)


def test_multiprocessing_pool_round_trip():
    s = aimd.Scenario.paper(seed=1)
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(2) as pool:
        results = pool.map(_run_in_worker, [(s, 1), (s, 2)])
    for seed, r in zip((1, 2), results):
        here = _run_in_worker((s, seed))
        assert np.array_equal(r.average, here.average)
        assert not r.average.flags.writeable
