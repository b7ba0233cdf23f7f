"""The findings of docs/beyond/README.md (a lossy, late channel, agents that come and go),
asserted on shorter runs than the page's and on several cost draws, so that a change that
breaks one fails CI.

The page measures 10,000 steps (channel) and a change at 10,000 of 20,000 steps (population) on
seeds 1-8. Here: 5,000 steps, and a change at 5,000 of 10,000, on the choice draws 1-5 and on
the hold-out draws ``hold_out_seeds(1705, 5)`` (``scripts/holdout.py``). Each bound is set from
the spread measured on seeds 1-10 at exactly these lengths (quoted beside it) with a margin, so
each can fail; the hold-out draws played no part in setting any of them. The controller's
findings are asserted in test_control.py and crates/aimd-core/tests/controller.rs.
"""

from __future__ import annotations

import numpy as np
import pytest

import aimd
from conftest import hold_out_seeds

CHOICE = (1, 2, 3, 4, 5)
HOLD_OUT = tuple(hold_out_seeds(1705, 5))
SEEDS = CHOICE + HOLD_OUT
STEPS = 5_000
ALGS = ("deterministic", "stochastic")
# The page's Gilbert-Elliott channel: stationary P(bad) = 0.05 / (0.05 + 0.2) = 0.2, every bit
# lost when bad (bursts of 5 steps on average), none when good.
GE = {"model": "gilbert_elliott", "good_to_bad": 0.05, "bad_to_good": 0.2, "loss_good": 0.0, "loss_bad": 1.0}
CHANGE, RUN, EVERY, RECOVERED = 5_000, 10_000, 50, 0.05


def col(r, name):
    return np.asarray(r.timeseries[name], dtype=float).reshape(-1, len(r.resources))


def dist(r):
    """Mean over resources of the mean relative distance at the last step."""
    return float(col(r, "mean_rel_distance")[-1].mean())


def independent(p):
    return {"loss": {"model": "independent", "p": p}}


@pytest.fixture(scope="module")
def draws():
    return {seed: (aimd.Scenario.paper(seed=seed), aimd.optimum(aimd.Scenario.paper(seed=seed))) for seed in SEEDS}


def run(draws, seed, alg, **kw):
    s, ref = draws[seed]
    return aimd.simulate(s, alg, steps=STEPS, seed=seed, record_every=STEPS // 5, optimum=ref, **kw)


@pytest.fixture(scope="module")
def loss_runs(draws):
    return {(seed, alg, p): run(draws, seed, alg, channel=independent(p))
            for seed in SEEDS for alg in ALGS for p in (0.0, 0.2, 0.5)}


def test_distance_grows_with_loss_gracefully_then_breaks_down(loss_runs):
    """Finding (loss). Measured (seeds 1-10, 5,000 steps): d(20%) / d(0) is 1.54-2.21 (D-AIMD),
    1.13-1.54 (S-AIMD); d(50%) / d(20%) is 8.5-16; d(20%) 2.6-4.6%, d(50%) 30-53%."""
    for seed in SEEDS:
        for alg in ALGS:
            d0, d2, d5 = (dist(loss_runs[(seed, alg, p)]) for p in (0.0, 0.2, 0.5))
            assert d2 > (1.25 if alg == "deterministic" else 1.05) * d0, (seed, alg, d0, d2)
            assert d2 < 0.06, (seed, alg, d2)  # graceful up to 20%
            assert d5 > 5 * d2 and d5 > 0.2, (seed, alg, d2, d5)  # then it breaks down


def test_loss_makes_the_unit_signal_more_and_bits_lost_match_the_rate(loss_runs):
    """Finding (communication). Measured: events x1.24 at 20% loss and x1.49-1.68 at 50%; the
    share of bits lost is the loss rate within 0.002."""
    for seed in SEEDS:
        for alg in ALGS:
            perfect, r2, r5 = (loss_runs[(seed, alg, p)] for p in (0.0, 0.2, 0.5))
            assert np.all(perfect.bits_lost == 0)
            assert r5.events.sum() > 1.35 * perfect.events.sum(), (seed, alg)
            assert r2.events.sum() > 1.15 * perfect.events.sum(), (seed, alg)
            assert np.all(r5.events <= STEPS)  # still at most one bit per resource per step
            for r, p in ((r2, 0.2), (r5, 0.5)):
                share = r.bits_lost / (r.events * r.n_agents)
                assert np.all(np.abs(share - p) < 0.01), (seed, alg, p, share)


def test_bursty_loss_is_worse_than_independent_loss_of_the_same_rate(draws, loss_runs):
    """Finding (bursts). Measured: Gilbert-Elliott of mean 20% ends x1.28-1.57 (D-AIMD),
    x1.19-1.60 (S-AIMD) the distance of independent 20% loss on the same draw."""
    for seed in SEEDS:
        for alg in ALGS:
            ge = run(draws, seed, alg, channel={"loss": GE})
            share = ge.bits_lost / (ge.events * ge.n_agents)
            assert np.all(np.abs(share - 0.2) < 0.03), (seed, alg, share)
            assert dist(ge) > 1.1 * dist(loss_runs[(seed, alg, 0.2)]), (seed, alg)


def test_delay_costs_accuracy_and_erases_daimds_lead(draws):
    """Findings (delay, delay hurts D-AIMD more). Measured: d(10) / d(1) is 5.6-7.5 (D-AIMD) and
    3.0-4.1 (S-AIMD); D-AIMD's distance over S-AIMD's is 0.32-0.46 at delay 0 and 0.92-1.02 at
    delay 10."""
    for seed in SEEDS:
        d = {(alg, k): dist(run(draws, seed, alg, delay=k)) for alg in ALGS for k in (0, 1, 10)}
        growth = {alg: d[(alg, 10)] / d[(alg, 1)] for alg in ALGS}
        for alg in ALGS:
            assert d[(alg, 1)] < d[(alg, 10)], (seed, alg, d)
        assert d[("deterministic", 0)] < d[("deterministic", 1)], (seed, d)
        # S-AIMD's delay 0 and delay 1 are within its draw-to-draw noise: with the SplitMix64
        # draws (1eb8aec) seed 2 gives 0.03318 at delay 0 and 0.03316 at delay 1, so the order
        # between them is not a finding; the cost of delay is d(10) / d(1) below.
        assert d[("stochastic", 0)] < 1.01 * d[("stochastic", 1)], (seed, d)
        for alg in ALGS:
            assert growth[alg] > 2.5, (seed, alg, growth)
        assert growth["deterministic"] > 1.2 * growth["stochastic"], (seed, growth)
        assert d[("deterministic", 0)] < 0.6 * d[("stochastic", 0)], (seed, d)
        assert d[("deterministic", 10)] > 0.85 * d[("stochastic", 10)], (seed, d)


def quarter(seed, n=60):
    """The page's quarter of agents for a seed (scripts/beyond.py: quarter)."""
    return sorted(int(a) for a in np.random.default_rng(seed).choice(n, 15, replace=False))


def change_run(draws, seed, alg, kind, averaging):
    s, ref = draws[seed]
    pop = [(CHANGE, a, kind) for a in quarter(seed, s.n_agents)]
    r = aimd.simulate(s, alg, steps=RUN, seed=seed, record_every=EVERY, population=pop, averaging=averaging,
                      optimum=ref)
    st = col(r, "step")[:, 0]
    worst = col(r, "mean_rel_distance").max(axis=1)
    hit = np.nonzero((st >= CHANGE) & (worst <= RECOVERED))[0]
    return {"recovery": int(st[hit[0]] - CHANGE) if hit.size else None, "before": worst[st == CHANGE - EVERY][0],
            "end": worst[-1], "min_after": worst[st >= CHANGE].min()}


WINDOW = {"kind": "window", "steps": 1000}
EXPONENTIAL = {"kind": "exponential", "weight": 0.002}


@pytest.mark.parametrize("kind", ["leave", "join"])
def test_forgetting_averages_recover_full_history_stays_stale(draws, kind):
    """Findings (stale averages, forgetting recovers), D-AIMD. Measured (change at 5,000 of 10,000):
    full history never within 5% (ends 11-15% after a leave, 13-19% after arrivals); window 1,000
    back within 900-1,150 steps and exponential 0.002 within 800-1,350, ending 1.0-1.6% (leave),
    2.1-3.4% (arrivals)."""
    for seed in SEEDS:
        full = change_run(draws, seed, "deterministic", kind, "full")
        assert full["recovery"] is None and full["end"] > 0.08, (seed, full)
        for av in (WINDOW, EXPONENTIAL):
            f = change_run(draws, seed, "deterministic", kind, av)
            assert f["recovery"] is not None and f["recovery"] <= 1_600, (seed, av, f)
            assert f["end"] < 0.4 * full["end"] and f["end"] < 0.05, (seed, av, f, full)


def test_saimd_needs_longer_memories(draws):
    """Finding (S-AIMD needs long memories). Measured with a window of 500 steps: S-AIMD's distance
    before the change is 2.9-5.8 times D-AIMD's, and after the leave it never comes within 5%
    (its lowest record 7.6-9.1%); D-AIMD with the same window recovers in 500-600 steps."""
    w500 = {"kind": "window", "steps": 500}
    for seed in SEEDS:
        st = change_run(draws, seed, "stochastic", "leave", w500)
        d = change_run(draws, seed, "deterministic", "leave", w500)
        assert st["before"] > 2 * d["before"], (seed, st, d)
        assert st["recovery"] is None and st["min_after"] > RECOVERED, (seed, st)
        assert d["recovery"] is not None and d["recovery"] <= 1_000, (seed, d)
