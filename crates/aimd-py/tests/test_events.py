"""The event-rate law (``aimd.predict_events``, docs/events.md) against the engine's counts on
seeded random scenarios: three cost families (the paper's tourists, separable polynomials
``a x^2 + b x^p``, coupled quadratics), n from 10 to 10^4, all three algorithms.

Hold-out: the run length and burn-in (``STEPS``, ``BURN``) were chosen on the scenarios of
``hold_out_seeds(CHOICE_KEY, 9)`` (``python crates/aimd-py/tests/test_events.py`` prints that
exploration); the assertions run on ``hold_out_seeds(HOLD_OUT_KEY, 9)``, which played no part.
"""

from __future__ import annotations

import numpy as np
import pytest

import aimd
from conftest import hold_out_seeds

CHOICE_KEY, HOLD_OUT_KEY = 1702, 1703
FAMILIES = ("tourist", "polynomial", "quadratic")
SIZES = (10, 300, 10_000)
STEPS, BURN, TOLERANCE = 8_000, 2_000, 0.05
ALGORITHMS = ("deterministic", "stochastic", "classic")


def random_scenario(family: str, n: int, seed: int) -> aimd.Scenario:
    """A scenario of ``family`` with ``n`` agents drawn from ``seed``; ``Gamma_j`` is set so
    that ``lambda = Gamma_j mu_j / x*_ij`` stays in [0.05, 0.2] at the smallest x*_ij (the
    law's regime: a small decrease per event relative to x*; with lambda up to 0.8 the error
    reached 11.5% on the choice set, docs/events.md)."""
    rng = np.random.default_rng(seed)
    if family == "tourist":
        m = 3
        agents = aimd.Agents.tourist(n, seed=seed)
        capacity = np.array([32.0, 20.0, 25.0]) * n / 60 * rng.uniform(0.8, 1.2, m)
    elif family == "polynomial":
        m = 2
        a = rng.uniform(1.0, 5.0, (n, m))
        b = rng.uniform(0.0, 2.0, (n, m))
        p = rng.choice([2.5, 3.0, 4.0], m)
        agent = np.repeat(np.arange(n), 2 * m)
        resource = np.tile(np.repeat(np.arange(m), 2), n)
        coef = np.stack([a, b], axis=2).reshape(-1)
        power = np.tile(np.stack([np.full(m, 2.0), p], axis=1).reshape(-1), n)
        agents = aimd.Agents.from_terms(agent, resource, coef, power, n=n, m=m)
        capacity = n * rng.uniform(0.5, 1.5, m)
    else:
        m = 2
        d = rng.uniform(1.0, 4.0, (n, m))
        c = rng.uniform(0.0, 0.5, n)
        Q = np.zeros((n, m, m))
        Q[:, 0, 0], Q[:, 1, 1] = d[:, 0], d[:, 1]
        Q[:, 0, 1] = Q[:, 1, 0] = c
        q = rng.uniform(0.0, 0.2, (n, m))
        agents = aimd.Agents.quadratic(Q, q)
        capacity = n * rng.uniform(0.5, 1.5, m)
    alpha = rng.uniform(0.005, 0.03, m) * capacity / n
    beta = rng.uniform(0.6, 0.9, m)
    probe = aimd.Scenario([aimd.Resource(f"r{j}", capacity[j], alpha[j], beta[j], 1.0) for j in range(m)], agents)
    opt = aimd.optimum(probe)
    gamma = rng.uniform(0.05, 0.2, m) * opt.x.min(axis=0) / opt.prices
    res = [aimd.Resource(f"r{j}", capacity[j], alpha[j], beta[j], gamma[j]) for j in range(m)]
    return aimd.Scenario(res, agents)


def cases(key: int):
    """One scenario per (family, n), each from its own seed of the set ``key``."""
    grid = [(f, n) for f in FAMILIES for n in SIZES]
    return [(f, n, seed) for (f, n), seed in zip(grid, hold_out_seeds(key, len(grid)))]


def measured(family: str, n: int, seed: int, algorithm: str, steps: int, burn: int):
    """(predicted rate, counted rate on steps burn..steps, prediction) for one run."""
    s = random_scenario(family, n, seed)
    opt = aimd.optimum(s)
    p = aimd.predict_events(s, algorithm, steps=steps, optimum=opt)
    r = aimd.simulate(s, algorithm, steps=steps, seed=seed, record_every=burn, optimum=False)
    at = r.timeseries["events"][r.timeseries["step"] == burn]
    return p.rate, (r.events - at) / (steps - burn), p


@pytest.mark.parametrize("family, n, seed", cases(HOLD_OUT_KEY))
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_predicted_and_counted_rates_agree(family, n, seed, algorithm):
    want, got, p = measured(family, n, seed, algorithm, STEPS, BURN)
    assert p.caveats == [], p.caveats
    assert p.law == ("sawtooth" if algorithm == "classic" else "balance")
    rel = want / got - 1
    assert np.all(np.abs(rel) < TOLERANCE), f"{family}, n = {n}, seed {seed}: predicted {want}, counted {got}"


def test_prediction_arguments_and_errors():
    s = aimd.Scenario.paper(seed=1)
    opt = aimd.optimum(s)
    p = aimd.predict_events(s, "stochastic", steps=10_000, optimum=opt)
    mu = opt.prices
    want = np.array([0.025, 0.02, 0.0225]) / (np.array([0.025, 0.02, 0.0225]) + np.array([0.3, 0.15, 0.25]) * mu / 90)
    assert np.allclose(p.rate, want, rtol=1e-14, atol=0)
    assert p.resources == ["RAM", "CPU", "disk"] and p.steps == 10_000 and p.algorithm == "stochastic"
    assert np.allclose(p.events, p.rate * (10_000 - p.first_event))
    assert p.bits_per_step == pytest.approx(p.rate.sum())
    assert "EventPrediction(" in repr(p)
    # The same numbers from a named run of a scenario file, and the caveat of a lossy channel.
    toml = aimd.Scenario.from_toml(aimd_paper_toml())
    q = aimd.predict_events(toml, run="d-aimd")
    assert q.steps == 30_000 and np.allclose(q.rate, p.rate)
    lossy = aimd.predict_events(s, steps=100, channel={"loss": {"model": "independent", "p": 0.2}})
    assert any("lossy" in c for c in lossy.caveats)
    with pytest.raises(aimd.ScenarioError, match="steps = 0 is out of range"):
        aimd.predict_events(s, steps=0)
    with pytest.raises(aimd.ScenarioTypeError, match=r"optimum = 3 \(int\) has the wrong type: expected True, False"):
        aimd.predict_events(s, optimum=3)
    with pytest.raises(aimd.ScenarioError, match="optimum = False cannot be used here"):
        aimd.predict_events(s, optimum=False)
    with pytest.raises(aimd.ScenarioError, match="optimum was computed for 60 agents"):
        aimd.predict_events(random_scenario("tourist", 10, 1), optimum=opt)


def aimd_paper_toml():
    import pathlib

    return pathlib.Path(__file__).resolve().parents[3] / "scenarios" / "paper.toml"


if __name__ == "__main__":
    # The exploration STEPS and BURN were chosen on: worst |predicted / counted - 1| per
    # (steps, burn) over the choice set.
    for steps, burn in [(4_000, 1_000), (8_000, 2_000), (8_000, 4_000)]:
        worst = 0.0
        for family, n, seed in cases(CHOICE_KEY):
            for alg in ALGORITHMS:
                want, got, p = measured(family, n, seed, alg, steps, burn)
                rel = float(np.max(np.abs(want / got - 1)))
                worst = max(worst, rel)
                print(f"{steps} {burn} {family:10s} {n:6d} {alg:13s} {rel:.4f} {p.caveats}")
        print(f"steps {steps}, burn-in {burn}: worst {worst:.4f}")
