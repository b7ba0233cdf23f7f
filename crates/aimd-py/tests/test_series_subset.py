"""The wide timeseries view, recovery_steps, Scenario.subset, Resource.replace and the
error classes of file errors."""

from __future__ import annotations

import os
import pickle

import numpy as np
import pytest

import aimd

PER_STEP = {"step", "cost_ratio", "cost_average", "cost_demand"}


@pytest.fixture(scope="module")
def leave_run():
    s = aimd.Scenario.paper(3)
    leavers = list(range(0, 60, 4))
    r = aimd.simulate(s, steps=6000, record_every=20, population=[(3000, i, "leave") for i in leavers])
    return s, r


def test_series_is_the_long_table_wide(leave_run):
    _, r = leave_run
    m = len(r.resources)
    rows = len(r.timeseries["step"])
    assert rows % m == 0
    records = rows // m
    names = [c for c in aimd.TIMESERIES_COLUMNS if c != "resource"]
    assert sorted(r.series) == sorted(names)
    for name in names:
        w = r.series[name]
        long = np.asarray(r.timeseries[name])
        if name in PER_STEP:
            assert w.shape == (records,), name
            # The per-step columns repeat on every resource's row.
            np.testing.assert_array_equal(long.reshape(records, m), np.repeat(w[:, None], m, axis=1))
        else:
            assert w.shape == (records, m), name
            np.testing.assert_array_equal(w, long.reshape(records, m))
            for j in range(m):
                np.testing.assert_array_equal(w[:, j], long[r.timeseries["resource_index"] == j])
        assert w.dtype == long.dtype
        assert not w.flags.writeable
        with pytest.raises(ValueError):
            w.setflags(write=True)
    assert r.series["step"][-1] == r.steps
    # Leavers' demand is released, so the last record's totals are the final demands' sums.
    np.testing.assert_allclose(r.series["total_demand"][-1], r.demand.sum(axis=0), rtol=1e-12)


def test_series_survives_pickling(leave_run):
    _, r = leave_run
    back = pickle.loads(pickle.dumps(r))
    assert sorted(back.series) == sorted(r.series)
    for name, w in r.series.items():
        np.testing.assert_array_equal(back.series[name], w)
        assert not back.series[name].flags.writeable


def test_recovery_steps_matches_the_rule(leave_run):
    _, r = leave_run
    steps = r.series["step"]
    worst = r.series["mean_rel_distance"].max(axis=1)
    # The first record at or after the leave measures against the remaining agents' optimum.
    after = worst[steps >= 3000][0]
    assert after > worst[-1]
    threshold = 0.5 * (after + worst[-1])
    (hit,) = np.nonzero((steps >= 3000) & (worst <= threshold))
    assert r.recovery_steps([3000], threshold) == [int(steps[hit[0]] - 3000)]
    assert r.recovery_steps([3000], threshold=0.0) == [None]
    assert r.recovery_steps([], 0.05) == []
    with pytest.raises(aimd.ScenarioError, match=r"threshold = NaN is out of range: expected a finite number >= 0"):
        r.recovery_steps([3000], float("nan"))
    with pytest.raises(aimd.ScenarioError, match=r"changes"):
        r.recovery_steps([-1], 0.05)
    none = aimd.simulate(aimd.Scenario.paper(1), steps=200, optimum=False)
    assert none.recovery_steps([0], 1.0) == [None]


def old_subset(s, keep):
    """What scripts/population_study.py did by hand before Scenario.subset."""
    t = s.agents.terms()
    index = {a: i for i, a in enumerate(keep)}
    rows = np.isin(t["agent"], keep)
    agent = np.array([index[int(a)] for a in t["agent"][rows]], dtype=np.int64)
    agents = aimd.Agents.from_terms(agent, t["resource"][rows], t["coef"][rows], t["power"][rows], n=len(keep),
                                    m=s.n_resources)
    return aimd.Scenario(list(s.resources), agents)


def test_subset_is_the_scenario_of_those_agents():
    s = aimd.Scenario.paper(2)
    keep = [i for i in range(60) if i % 4]
    sub = s.subset(keep)
    assert (sub.n_agents, sub.n_resources) == (45, 3)
    assert sub.resources == s.resources
    x = np.random.default_rng(5).uniform(0.1, 2.0, size=(60, 3))
    np.testing.assert_array_equal(sub.agents.gradient(x[keep]), s.agents.gradient(x)[keep])
    np.testing.assert_array_equal(sub.agents.cost(x[keep]), s.agents.cost(x)[keep])
    a = aimd.simulate(sub, steps=500)
    b = aimd.simulate(old_subset(s, keep), steps=500)
    np.testing.assert_array_equal(a.average, b.average)
    # Renumbered in the order given; per-agent alpha/beta follow their agents.
    alpha = np.arange(1, 181, dtype=float).reshape(60, 3) * 1e-4
    s2 = aimd.Scenario(s.resources, s.agents.with_alpha(alpha))
    np.testing.assert_array_equal(s2.subset([7, 2]).agents.alpha, alpha[[7, 2]])
    assert s2.subset([7, 2]).agents.beta is None


def test_subset_errors_name_the_argument():
    s = aimd.Scenario.paper(1)
    with pytest.raises(aimd.ScenarioError, match=r"agents = 60 is out of range: expected an agent index in 0\.\.60"):
        s.subset([0, 60])
    with pytest.raises(aimd.ScenarioError, match="no agents given"):
        s.subset([])
    with pytest.raises(aimd.ScenarioError, match="agents"):
        s.subset([-1])
    custom = aimd.Scenario(
        aimd.Resource.paper()[:1],
        aimd.Agents.custom(2, 1, gradient=lambda x, a: 2 * x, cost=lambda x, a: (x**2).sum(axis=1)),
    )
    with pytest.raises(aimd.ScenarioError, match="custom costs cannot be restricted"):
        custom.subset([0])


def test_resource_replace():
    ram = aimd.Resource.paper()[0]
    r = ram.replace(capacity=40, threshold=0.9)
    assert (r.name, r.capacity, r.alpha, r.beta, r.gamma_norm, r.threshold) == (
        "RAM", 40.0, ram.alpha, ram.beta, ram.gamma_norm, 0.9)
    assert ram.capacity == 32.0  # unchanged
    assert ram.replace() == ram
    assert ram.replace(name="memory").name == "memory"
    with pytest.raises(aimd.ScenarioError, match=r"^beta = 1\.5 is out of range: expected a number in \[0, 1\)$"):
        ram.replace(beta=1.5)
    with pytest.raises(aimd.ScenarioError, match=r"^threshold = 0 is out of range"):
        ram.replace(threshold=0)
    with pytest.raises(aimd.ScenarioTypeError, match=r"unknown field \"capacty\""):
        ram.replace(capacty=3.0)
    with pytest.raises(aimd.ScenarioTypeError, match=r"capacity = '3' \(str\)"):
        ram.replace(capacity="3")
    # The constructor names bare fields too; a scenario names the resource's place.
    with pytest.raises(aimd.ScenarioError, match=r"^capacity = -1 is out of range"):
        aimd.Resource("RAM", -1, 0.025, 0.7, 1 / 90)


def test_missing_files_are_file_not_found(tmp_path):
    for call in (
        lambda: aimd.Scenario.from_toml(tmp_path / "nope.toml"),
        lambda: aimd.Agents.from_csv(tmp_path / "nope.csv"),
    ):
        with pytest.raises(FileNotFoundError, match="cannot access") as e:
            call()
        assert isinstance(e.value, aimd.ScenarioError)
        assert isinstance(e.value, aimd.ScenarioFileNotFoundError)


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root reads any file")
def test_unreadable_files_are_permission_errors(tmp_path):
    f = tmp_path / "secret.toml"
    f.write_text("")
    f.chmod(0)
    with pytest.raises(PermissionError) as e:
        aimd.Scenario.from_toml(f)
    assert isinstance(e.value, aimd.ScenarioError)
