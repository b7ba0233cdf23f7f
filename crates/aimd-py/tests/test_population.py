"""Agents that come and go, from Python: ``simulate(..., population=[...])``."""

import numpy as np
import pytest

import aimd


@pytest.fixture(scope="module")
def paper():
    return aimd.Scenario.paper(seed=3)


def test_leavers_release_demand_and_metrics_follow_the_participants(paper):
    leavers = list(range(0, 60, 4))
    r = aimd.simulate(paper, "deterministic", steps=4000, record_every=100, trace=[0, 1],
                      population=[(2000, i, "leave") for i in leavers])
    assert np.all(r.demand[leavers] == 0.0)
    assert np.all(r.optimum[leavers] == 0.0)
    t = r.traces[0]
    assert t.demand[1999, 0] > 0 and t.demand[2000, 0] == 0.0
    assert np.array_equal(t.average[2000], t.average[4000])  # frozen after leaving
    stay = [i for i in range(60) if i % 4]
    ts = r.timeseries
    last = ts["step"] == 4000
    assert np.allclose(ts["sum_average"][last], r.average[stay].sum(axis=0), rtol=1e-12)


def test_first_join_means_absent_until_then(paper):
    r = aimd.simulate(paper, "stochastic", steps=3000, seed=2, trace=[7], population=[(1000, 7, "join")])
    d = r.traces[7].demand
    assert np.all(d[:1001] == 0.0)
    # It grows on every step without an event, starting from zero.
    assert np.all((d[1001:] > 0.0).any(axis=0)) and np.all(d[-1] > 0.0)
    avg = r.traces[7].average
    mean = np.cumsum(d[1000:], axis=0) / np.arange(1, 2002)[:, None]
    assert np.allclose(avg[1000:], mean, rtol=1e-12, atol=0)


def test_bad_population_names_the_entry(paper):
    with pytest.raises(aimd.ScenarioError, match=r"population\[1\]\.kind"):
        aimd.simulate(paper, steps=10, population=[(5, 1, "leave"), (6, 2, "vanish")])
    with pytest.raises(aimd.ScenarioError, match=r"population\.changes\[0\]\.agent = 60"):
        aimd.simulate(paper, steps=10, population=[(5, 60, "leave")])
    with pytest.raises(aimd.ScenarioTypeError, match=r"population\[0\] = \(5, 'x'\) \(tuple\) has the wrong type"):
        aimd.simulate(paper, steps=10, population=[(5, "x")])


def test_random_churn_from_a_dict(paper):
    churn = {"random": {"initial": 40, "arrival_rate": 0.05, "mean_lifetime": 800.0, "cap": 60, "seed": 3}}
    a = aimd.simulate(paper, "deterministic", steps=3000, record_every=100, population=churn)
    b = aimd.simulate(paper, "deterministic", steps=3000, record_every=100, population=churn)
    assert np.array_equal(a.average, b.average)
    assert np.any(a.demand[40:].sum(axis=1) > 0)  # some of the 20 absent agents arrived
    with pytest.raises(aimd.ScenarioError, match=r"population\.random\.cap = 70"):
        aimd.simulate(paper, steps=10, population={"random": {**churn["random"], "cap": 70}})
    with pytest.raises(aimd.ScenarioError, match=r"population: unknown field `rand`, expected one of `leave`, `join`, `random`"):
        aimd.simulate(paper, steps=10, population={"rand": {}})


def test_changes_may_be_given_in_any_order(paper):
    ordered = [(500, 3, "join"), (1500, 3, "leave")]
    a = aimd.simulate(paper, steps=2000, optimum=False, population=ordered)
    b = aimd.simulate(paper, steps=2000, optimum=False, population=ordered[::-1])
    assert np.array_equal(a.average, b.average)
    assert a.demand[3].sum() == 0.0
