"""The findings of docs/beyond/capacity.md (capacities that move), asserted on shorter runs and
on both kinds of draws, so that a change that breaks one fails CI.

The page runs 30,000 steps with every capacity dropping to 70% at step 15,000, and measures the
daily profile (period 5,000, amplitude 0.2) over its last three periods. Here: 20,000 steps, the
drop at 10,000 (steady states over 6,000-10,000 and 16,000-20,000), the profile over its last two
periods (10,000-20,000); on the page's selection draws 1-3 and on its five held-out draws
``hold_out_seeds(1731, 5)`` (``scripts/holdout.py``). The memories are the page's choices
(a window of 50 steps for D-AIMD; exponential weights 0.001 after a drop and 0.002 under the
profile for S-AIMD). Each bound is set from the spread measured on draws 1-10 at exactly these
lengths (quoted beside it) with a margin, so each can fail; the held-out draws played no part in
setting any of them.
"""

from __future__ import annotations

import numpy as np
import pytest

import aimd
from conftest import hold_out_seeds

SELECTION = (1, 2, 3)
HOLD_OUT = tuple(hold_out_seeds(1731, 5))
DRAWS = SELECTION + HOLD_OUT
STEPS, DROP, EVERY, BAND, PERIOD = 20_000, 10_000, 50, 0.1, 5_000
INTEGRAL = {"policy": "integral", "gain": 0.01}
CONTROL = {"fixed": None, "integral": INTEGRAL}
CAPACITY = {
    "drop": {"change": [{"step": DROP, "scale": 0.7}], "band": BAND},
    "constant 0.7": {"change": [{"step": 0, "scale": 0.7}], "band": BAND},
    "profile": {"periodic": {"period": PERIOD, "amplitude": 0.2}},
    "constant": None,
}
AVERAGING = {
    "full": "full",
    "window 50": {"kind": "window", "steps": 50},
    "exponential 0.05": {"kind": "exponential", "weight": 0.05},
    "exponential 0.002": {"kind": "exponential", "weight": 0.002},
    "exponential 0.001": {"kind": "exponential", "weight": 0.001},
}
D, S = "deterministic", "stochastic"
CASES = [
    (D, "fixed", "drop", "full"), (D, "fixed", "drop", "window 50"), (D, "fixed", "constant 0.7", "window 50"),
    (D, "fixed", "profile", "window 50"), (D, "fixed", "constant", "window 50"), (D, "fixed", "profile", "full"),
    (D, "integral", "drop", "full"), (D, "integral", "drop", "window 50"),
    (D, "integral", "constant 0.7", "window 50"), (D, "integral", "profile", "window 50"),
    (S, "fixed", "drop", "full"), (S, "fixed", "drop", "exponential 0.001"),
    (S, "fixed", "profile", "exponential 0.002"), (S, "fixed", "constant", "exponential 0.002"),
    (S, "fixed", "profile", "exponential 0.05"), (S, "integral", "drop", "exponential 0.001"),
]


def lag_gain(r, capacities):
    """Lag (steps) and amplitude ratio of the sums of averages behind the capacity over the last
    two periods, mean over resources (the page's measurement)."""
    k = np.asarray(r.series["step"])
    keep = k > DROP
    w = 2 * np.pi * k[keep] / PERIOD

    def component(y):
        y = y[keep] / capacities
        y = y - y.mean(axis=0)
        a, b = 2 * np.mean(y * np.sin(w)[:, None], axis=0), 2 * np.mean(y * np.cos(w)[:, None], axis=0)
        return np.hypot(a, b), np.arctan2(b, a)

    amp_c, ph_c = component(np.asarray(r.series["capacity"]))
    amp_y, ph_y = component(np.asarray(r.series["sum_average"]))
    lag = (np.mod(ph_c - ph_y + np.pi, 2 * np.pi) - np.pi) * PERIOD / (2 * np.pi)
    return float(lag.mean()), float((amp_y / amp_c).mean())


def measure(draw, alg, control, capacity, averaging):
    s = aimd.Scenario.paper(draw)
    kw = {} if CAPACITY[capacity] is None else {"capacity": CAPACITY[capacity]}
    r = aimd.simulate(s, alg, steps=STEPS, seed=draw, record_every=EVERY, control=CONTROL[control],
                      averaging=AVERAGING[averaging], **kw)
    k = np.asarray(r.series["step"])
    d = np.asarray(r.series["mean_rel_distance"]).max(axis=1)
    out = {"before": d[(k >= 6_000) & (k < DROP)].mean(), "after": d[k >= 16_000].mean(), "post": d[k > DROP].mean()}
    if capacity == "drop":
        settle, over = r.tracking["settle_steps"][0], r.tracking["overshoot_steps"][0]
        out["settle"] = None if np.isnan(settle) else float(settle)
        out["overshoot_steps"] = None if np.isnan(over).any() else float(np.max(over))
    if capacity == "profile":
        out["lag"], out["gain"] = lag_gain(r, s.capacities)
    return out


@pytest.fixture(scope="module")
def runs():
    return {(draw, *case): measure(draw, *case) for draw in DRAWS for case in CASES}


def test_full_averages_never_track(runs):
    """Finding (full averages never track). Measured (draws 1-10): no settling, the sums never
    back below 1.1 C, the distance over 16,000-20,000 0.278-0.293 (fixed) and 0.239 (integral)."""
    for draw in DRAWS:
        for alg, control in ((D, "fixed"), (D, "integral"), (S, "fixed")):
            f = runs[(draw, alg, control, "drop", "full")]
            assert f["settle"] is None and f["overshoot_steps"] is None, (draw, alg, control, f)
            assert f["after"] > 0.2, (draw, alg, control, f)


def test_daimd_forgets_for_free(runs):
    """Findings (D-AIMD forgets for free; the distance after the drop is the smaller capacity's).
    Measured (draws 1-10), window 50: before the drop 1.00-1.21 times the full history's distance;
    settles within 100-200 steps; after the drop 0.998-1.001 times the distance of a run at 70%
    capacity throughout, which is 1.60-2.82 times the distance before the drop."""
    for draw in DRAWS:
        w, full = runs[(draw, D, "fixed", "drop", "window 50")], runs[(draw, D, "fixed", "drop", "full")]
        floor = runs[(draw, D, "fixed", "constant 0.7", "window 50")]
        assert w["before"] < 1.3 * full["before"], (draw, w, full)
        assert w["settle"] is not None and w["settle"] <= 300, (draw, w)
        assert abs(w["after"] / floor["after"] - 1) < 0.02, (draw, w, floor)
        assert w["after"] > 1.4 * w["before"], (draw, w)


def test_the_controller_removes_the_overshoot_after_the_drop(runs):
    """Finding (the controller). Measured (draws 1-10), window 50: after the drop 0.085-0.150 times
    the fixed thresholds' distance, 0.963-1.012 times its own floor, 0.65-0.92 times its distance
    before the drop (it does not grow); settles within 100-200 steps."""
    for draw in DRAWS:
        held, fixed = runs[(draw, D, "integral", "drop", "window 50")], runs[(draw, D, "fixed", "drop", "window 50")]
        floor = runs[(draw, D, "integral", "constant 0.7", "window 50")]
        assert held["after"] < 0.2 * fixed["after"], (draw, held, fixed)
        assert abs(held["after"] / floor["after"] - 1) < 0.06, (draw, held, floor)
        assert held["settle"] is not None and held["settle"] <= 300, (draw, held)
        assert held["after"] < 1.1 * held["before"], (draw, held)


def test_saimd_needs_a_long_memory(runs):
    """Finding (S-AIMD needs a long memory). Measured (draws 1-10): under the profile, weight 0.05
    is 0.183-0.209 from the optimum, 1.64-1.80 times weight 0.002; after the drop weight 0.001
    brings the sums below 1.1 C in 2,150-2,450 steps with fixed thresholds, and settles within
    1,650-2,050 steps with the controller."""
    for draw in DRAWS:
        short, long_ = (runs[(draw, S, "fixed", "profile", av)] for av in ("exponential 0.05", "exponential 0.002"))
        assert short["post"] > 0.15 and short["post"] > 1.25 * long_["post"], (draw, short, long_)
        fixed = runs[(draw, S, "fixed", "drop", "exponential 0.001")]
        assert fixed["overshoot_steps"] is not None and 1_500 <= fixed["overshoot_steps"] <= 3_000, (draw, fixed)
        held = runs[(draw, S, "integral", "drop", "exponential 0.001")]
        assert held["settle"] is not None and held["settle"] <= 3_000, (draw, held)


def test_the_lag_is_the_averagings(runs):
    """Finding (the lag is the averaging's). The filters' lags at the profile's frequency: window 50,
    24.5 steps; weight 0.002, 445.6. Measured (draws 1-10): 23.8-26.1 and 441.2-444.4; the full
    history 1,185-1,195 steps behind (a quarter period is 1,250) with amplitude ratio 0.053-0.054."""
    for draw in DRAWS:
        w = runs[(draw, D, "fixed", "profile", "window 50")]
        e = runs[(draw, S, "fixed", "profile", "exponential 0.002")]
        full = runs[(draw, D, "fixed", "profile", "full")]
        assert abs(w["lag"] - 24.5) < 3, (draw, w)
        assert abs(e["lag"] - 445.6) < 10, (draw, e)
        assert 1_100 < full["lag"] < 1_250 and full["gain"] < 0.1, (draw, full)


def test_daimd_follows_the_day(runs):
    """Finding (D-AIMD follows the day). Measured (draws 1-10), window 50: the error 0.80-1.20 times
    the constant-capacity floor; the controller's 0.37-0.60 times the fixed thresholds'; amplitude
    ratio 0.9986-0.9989 with the controller against 0.953-0.970."""
    for draw in DRAWS:
        fixed, floor = runs[(draw, D, "fixed", "profile", "window 50")], runs[(draw, D, "fixed", "constant", "window 50")]
        held = runs[(draw, D, "integral", "profile", "window 50")]
        assert fixed["post"] < 1.35 * floor["post"], (draw, fixed, floor)
        assert held["post"] < 0.75 * fixed["post"], (draw, held, fixed)
        assert held["gain"] > 0.99 and held["gain"] > fixed["gain"] + 0.015, (draw, held, fixed)


def test_saimd_cannot_follow_the_day_closely(runs):
    """Finding (S-AIMD cannot follow the day closely). Measured (draws 1-10), weight 0.002: the error
    3.1-4.2 times D-AIMD's (window 50) and 1.24-1.58 times its own constant-capacity floor."""
    for draw in DRAWS:
        s_err = runs[(draw, S, "fixed", "profile", "exponential 0.002")]["post"]
        d_err = runs[(draw, D, "fixed", "profile", "window 50")]["post"]
        floor = runs[(draw, S, "fixed", "constant", "exponential 0.002")]["post"]
        assert s_err > 2.5 * d_err and s_err > 1.15 * floor, (draw, s_err, d_err, floor)


@pytest.mark.parametrize("draw", [SELECTION[0], HOLD_OUT[0], HOLD_OUT[1]])
def test_the_controller_keeps_saimd_ergodic(draw):
    """Findings (the controller keeps S-AIMD ergodic; a stall shows). S-AIMD seeds 1-16, checkpoints
    2,500-40,000, slope from 5,000. Measured (draws 1-4): fixed thresholds -0.46 to -0.50, the
    integral controller -0.39 to -0.54, with the profile too -0.47 to -0.54; averages that forget
    (weight 0.002, with the controller) -0.02 to +0.13."""
    s = aimd.Scenario.paper(draw)
    kw = dict(seeds=range(1, 17), checkpoints=[2_500, 5_000, 10_000, 20_000, 40_000], fit_from=5_000,
              algorithm="stochastic")
    for options in ({}, {"control": INTEGRAL}, {"control": INTEGRAL, "capacity": CAPACITY["profile"]}):
        r = aimd.seed_spread(s, **kw, **options)
        assert r.slope is not None and r.slope < -0.25, (draw, options, r.slope, r.spread)
    forgets = aimd.seed_spread(s, **kw, control=INTEGRAL, averaging=AVERAGING["exponential 0.002"])
    assert forgets.slope is not None and forgets.slope > -0.25, (draw, forgets.slope, forgets.spread)
