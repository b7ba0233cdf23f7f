"""A lossy, late channel and forgetting averages, from Python."""

import numpy as np
import pytest

import aimd


@pytest.fixture(scope="module")
def paper():
    return aimd.Scenario.paper(seed=2)


def test_loss_rate_and_perfect_channel(paper):
    p = 0.3
    r = aimd.simulate(paper, "deterministic", steps=3000, optimum=False,
                      channel={"loss": {"model": "independent", "p": p}})
    rate = r.bits_lost / (r.events * 60)
    assert np.all(np.abs(rate - p) < 0.02), rate
    perfect = aimd.simulate(paper, "deterministic", steps=3000, optimum=False)
    lossless = aimd.simulate(paper, "deterministic", steps=3000, optimum=False,
                             channel={"loss": {"model": "independent", "p": 0.0}})
    assert np.array_equal(perfect.average, lossless.average)
    assert np.all(perfect.bits_lost == 0)


def test_late_and_bursty_channel_matches_the_engine(paper):
    kw = dict(seed=4, channel={"loss": {"model": "gilbert_elliott", "good_to_bad": 0.05, "bad_to_good": 0.2,
                                        "loss_good": 0.01, "loss_bad": 0.5},
                               "extra_delay": {"model": "uniform", "max": 3}},
              averaging={"kind": "exponential", "weight": 0.01})
    r = aimd.simulate(paper, "stochastic", steps=500, optimum=False, **kw)
    e = aimd.Engine(paper, "stochastic", **kw)
    e.step(500)
    assert np.array_equal(e.average, r.average)
    assert np.array_equal(e.demand, r.demand)


def test_window_average_is_the_mean_of_the_last_w_demands(paper):
    w = 50
    r = aimd.simulate(paper, "deterministic", steps=400, optimum=False, trace=[3],
                      averaging={"kind": "window", "steps": w})
    t = r.traces[3]
    assert np.allclose(t.average[400], t.demand[351:401].mean(axis=0), rtol=1e-12)
    assert np.allclose(t.average[20], t.demand[:21].mean(axis=0), rtol=1e-12)
    full = aimd.simulate(paper, "deterministic", steps=400, optimum=False, averaging="full")
    plain = aimd.simulate(paper, "deterministic", steps=400, optimum=False)
    assert np.array_equal(full.average, plain.average)


def test_bad_options_name_the_field(paper):
    with pytest.raises(aimd.ScenarioError, match=r"channel\.loss\.p = 1\.5"):
        aimd.simulate(paper, steps=10, channel={"loss": {"model": "independent", "p": 1.5}})
    with pytest.raises(aimd.ScenarioError, match=r"channel: unknown field `lose`, expected `loss` or `extra_delay`"):
        aimd.simulate(paper, steps=10, channel={"lose": {}})
    with pytest.raises(aimd.ScenarioError, match=r"averaging\.weight = 0"):
        aimd.simulate(paper, steps=10, averaging={"kind": "exponential", "weight": 0})
    with pytest.raises(aimd.ScenarioError, match=r"averaging\.kind = 'median': unknown variant `median`"):
        aimd.simulate(paper, steps=10, averaging="median")
