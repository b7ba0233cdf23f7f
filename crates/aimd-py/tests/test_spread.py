"""aimd.seed_spread: the spread across seeds of the long-run averages, and its rate."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import aimd

SEEDS16 = list(range(1, 17))


@pytest.fixture(scope="module")
def s() -> aimd.Scenario:
    return aimd.Scenario.paper(seed=1)


def direct(s, seeds, checkpoints, **kw):
    """The definition, computed the long way: one engine per seed, numpy over the seeds."""
    runs = []
    for seed in seeds:
        e = aimd.Engine(s, seed=seed, **kw)
        at = []
        for k in checkpoints:
            e.step(k - e.step_count)
            at.append(e.average.copy())
        runs.append(at)
    x = np.array(runs)  # (seeds, checkpoints, n, m)
    mean, std = x.mean(axis=0), x.std(axis=0, ddof=1)
    per = np.sqrt((std**2).mean(axis=1)) / mean.mean(axis=1)
    return mean, std, per, np.sqrt((per**2).mean(axis=1))


def test_deterministic_over_a_perfect_channel_has_zero_spread(s):
    # No randomness: every seed is the same run, bit for bit.
    r = aimd.seed_spread(s, [1, 2, 3], [200, 1_000], algorithm="deterministic")
    assert np.all(r.spread == 0) and np.all(r.per_resource == 0) and np.all(r.std == 0)
    assert r.slope is None and r.slope_per_resource == [None, None, None]
    e = aimd.Engine(s, "deterministic")
    e.step(1_000)
    assert np.array_equal(r.mean[1], e.average)


def test_stochastic_spread_is_positive_and_shrinks_like_a_clt(s):
    # Measured (paper draw 1, seeds 1-16): spread 0.099, 0.083, 0.038 at 1,000, 4,000, 16,000;
    # slope -0.56 over 4,000-16,000 (per resource -0.60 to -0.54); seeds 17-32 and 33-48 give
    # -0.43 and -0.56. An ergodic chain's averages: slope -1/2.
    r = aimd.seed_spread(s, SEEDS16, [1_000, 4_000, 16_000], algorithm="stochastic")
    assert np.all(r.spread > 0)
    assert r.spread[0] > r.spread[1] > r.spread[2]
    assert r.fit_from == 4_000  # default: from the geometric middle of 1,000 and 16,000 on
    assert -0.8 < r.slope < -0.3, r.slope
    assert all(-0.9 < v < -0.2 for v in r.slope_per_resource), r.slope_per_resource
    assert r.checkpoints.tolist() == [1_000, 4_000, 16_000]
    assert r.seeds == tuple(SEEDS16) and r.resources == ["RAM", "CPU", "disk"]
    assert r.mean.shape == r.std.shape == (3, 60, 3) and r.per_resource.shape == (3, 3)


def test_forgetting_averages_stall(s):
    # Averages that forget do not converge: the spread stays put. Measured (draw 1, seeds 1-16):
    # 0.140, 0.136, 0.118, 0.197 at 5,000-40,000, slope +0.13 (a CLT's would be -0.5, the last
    # spread 0.35 times the first). This is the failure the slope detects.
    r = aimd.seed_spread(s, SEEDS16, [5_000, 10_000, 20_000, 40_000], algorithm="stochastic",
                         averaging={"kind": "exponential", "weight": 0.002}, fit_from=5_000)
    assert r.fit_from == 5_000
    assert r.slope > -0.25, r.slope
    assert r.spread[-1] > 0.7 * r.spread[0] and np.all(r.spread > 0.05), r.spread


def test_matches_the_definition(s):
    seeds, cks = [3, 5, 8], [300, 600, 1_500]
    r = aimd.seed_spread(s, seeds, cks, algorithm="stochastic", control={"policy": "integral", "gain": 0.01})
    mean, std, per, spread = direct(s, seeds, cks, algorithm="stochastic", control={"policy": "integral", "gain": 0.01})
    np.testing.assert_allclose(r.mean, mean, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(r.std, std, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(r.per_resource, per, rtol=1e-9)
    np.testing.assert_allclose(r.spread, spread, rtol=1e-9)
    fit = np.polyfit(np.log(cks[1:]), np.log(spread[1:]), 1)[0]  # default fit: 600 and 1,500
    assert r.slope == pytest.approx(fit, rel=1e-9)


def test_workers_do_not_change_the_numbers(s):
    kw = dict(algorithm="stochastic", channel={"loss": {"model": "independent", "p": 0.1}})
    one = aimd.seed_spread(s, [1, 2, 3, 4, 5], [400, 800], workers=1, **kw)
    many = aimd.seed_spread(s, [1, 2, 3, 4, 5], [400, 800], workers=3, **kw)
    for field in ("mean", "std", "spread", "per_resource"):
        assert np.array_equal(getattr(one, field), getattr(many, field)), field
    assert one.slope == many.slope


def test_options_reach_the_engines(s):
    # A lossy channel spreads D-AIMD too (its draws are the seed's); averaging and capacity pass.
    lossy = aimd.seed_spread(s, [1, 2, 3], [500, 1_000], algorithm="deterministic",
                             channel={"loss": {"model": "independent", "p": 0.2}})
    assert np.all(lossy.spread > 0)
    moved = aimd.seed_spread(s, [1, 2], [500, 1_000], algorithm="deterministic",
                             capacity={"change": [{"step": 1, "scale": 0.5}]})
    fixed = aimd.seed_spread(s, [1, 2], [500, 1_000], algorithm="deterministic")
    assert moved.mean[-1].sum(axis=0)[0] < 0.7 * fixed.mean[-1].sum(axis=0)[0]


def test_fit_from_chooses_the_fitted_checkpoints(s):
    r = aimd.seed_spread(s, [1, 2, 3, 4], [500, 1_000, 2_000, 4_000], algorithm="stochastic", fit_from=700)
    assert r.fit_from == 1_000
    fit = np.polyfit(np.log([1_000, 2_000, 4_000]), np.log(r.spread[1:]), 1)[0]
    assert r.slope == pytest.approx(fit, rel=1e-12)
    single = aimd.seed_spread(s, [1, 2], [500], algorithm="stochastic")
    assert single.slope is None and single.spread.shape == (1,) and single.spread[0] > 0


def test_result_is_frozen_and_read_only(s):
    r = aimd.seed_spread(s, [1, 2], [100, 200], algorithm="stochastic")
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.slope = 0.0  # type: ignore[misc]
    for field in ("checkpoints", "spread", "per_resource", "mean", "std"):
        with pytest.raises(ValueError):
            getattr(r, field)[0] = 1


@pytest.mark.parametrize(
    "seeds, checkpoints, kw, error, match",
    [
        ([1], [100], {}, ValueError, "at least 2"),
        ([], [100], {}, ValueError, "at least 2"),
        ([1, 1], [100], {}, ValueError, "distinct"),
        ([1, -1], [100], {}, ValueError, r"seeds\[1\] = -1 is out of range"),
        ([1, 2**64], [100], {}, ValueError, "out of range"),
        ([1, 2.5], [100], {}, TypeError, r"seeds\[1\] = 2.5"),
        ([1, True], [100], {}, TypeError, "wrong type"),
        ("12", [100], {}, TypeError, "sequence of integers"),
        (7, [100], {}, TypeError, "sequence of integers"),
        ([1, 2], [], {}, ValueError, "empty"),
        ([1, 2], [0, 100], {}, ValueError, r"checkpoints\[0\] = 0 is out of range"),
        ([1, 2], [100, 50], {}, ValueError, "strictly increasing"),
        ([1, 2], [100, 100], {}, ValueError, "strictly increasing"),
        ([1, 2], [100.0], {}, TypeError, "checkpoints"),
        ([1, 2], [100, 200], {"fit_from": 150}, ValueError, "fit_from = 150 leaves 1"),
        ([1, 2], [100, 200], {"fit_from": 1.5}, TypeError, "fit_from"),
        ([1, 2], [100, 200], {"workers": 0}, ValueError, "workers = 0"),
        ([1, 2], [100, 200], {"seed": 3}, TypeError, "`seeds` argument"),
        ([1, 2], [100, 200], {"bogus": 3}, TypeError, "bogus"),
        ([1, 2], [100, 200], {"control": {"policy": "integral", "gain": 5.0}}, aimd.ScenarioError, "gain"),
    ],
)
def test_bad_arguments_are_clear_errors(s, seeds, checkpoints, kw, error, match):
    with pytest.raises(error, match=match):
        aimd.seed_spread(s, seeds, checkpoints, algorithm="stochastic", **kw)


def test_scenario_must_be_a_scenario():
    with pytest.raises(TypeError, match="aimd.Scenario"):
        aimd.seed_spread("paper.toml", [1, 2], [100])  # type: ignore[arg-type]
