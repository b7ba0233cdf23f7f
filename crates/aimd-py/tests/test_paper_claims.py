"""The paper's claims that docs/paper/README.md marks reproduced, asserted on shorter runs and
several cost draws (seeds), so that a change breaking one fails CI.

Complements ``crates/aimd-core/tests/engine_behaviour.rs::paper_claims_hold_on_several_seeds``
(D-AIMD's spread shrinks and is under 0.1 at 10k steps, D-AIMD's spread is under half of
S-AIMD's at 5k, the sums of averages are within 4% of the capacities, no lambda clamps), which
is not repeated here. Bounds come from the measurements in docs/paper/README.md (seeds 1-5)
with a margin; each can fail. Every test also runs on the hold-out draws
``hold_out_seeds(1704, 5)`` (``scripts/holdout.py``), which played no part in setting a bound.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import aimd  # noqa: E402
import aimd.plot  # noqa: E402
from conftest import hold_out_seeds  # noqa: E402

CHOICE = (1, 2, 3, 4, 5)
HOLD_OUT = tuple(hold_out_seeds(1704, 5))
SEEDS = CHOICE + HOLD_OUT
STEPS = 10_000


def col(r, name):
    return np.asarray(r.timeseries[name], dtype=float).reshape(-1, len(r.resources))


def at(r, name, k):
    steps = np.asarray(r.timeseries["step"]).reshape(-1, len(r.resources))[:, 0]
    (rows,) = np.nonzero(steps == k)
    assert rows.size == 1, f"step {k} not recorded"
    return col(r, name)[rows[0]]


def scenario_with(s, *, threshold=None, capacities=None):
    res = []
    for j, r in enumerate(s.resources):
        c = r.capacity if capacities is None else float(capacities[j])
        g = r.threshold if threshold is None else threshold
        res.append(aimd.Resource(r.name, c, r.alpha, r.beta, r.gamma_norm, threshold=g))
    return aimd.Scenario(res, s.agents)


@pytest.fixture(scope="module")
def pairs():
    """(scenario, D-AIMD, S-AIMD) for each seed, 10k steps, one shared optimum."""
    out = {}
    for seed in SEEDS:
        s = aimd.Scenario.paper(seed=seed)
        d = aimd.simulate(s, "deterministic", steps=STEPS, record_every=100)
        st = aimd.simulate(s, "stochastic", steps=STEPS, seed=seed, record_every=100, optimum=d.reference)
        out[seed] = (s, d, st)
    return out


def test_averages_reach_the_optimum_at_the_capacity_they_use(pairs):
    """Claim 2: apart from the overshoot of the capacities, the D-AIMD averages are the optimum:
    within 1% of the optimum for capacities equal to their sums, and within 5% of x*."""
    for seed, (s, d, _) in pairs.items():
        sums = d.average.sum(axis=0)
        opt = aimd.optimum(scenario_with(s, capacities=sums))
        shape = np.abs(d.average - opt.x).sum(axis=0) / sums
        assert np.all(shape < 0.01), f"seed {seed}: distance at the used capacity {shape}"
        assert np.all(at(d, "mean_rel_distance", STEPS) < 0.05), f"seed {seed}"
        ratio = s.agents.cost(d.average).sum() / opt.objective
        assert 1.0 <= ratio < 1.005, f"seed {seed}: cost ratio at the used capacity {ratio}"


def test_daimd_gets_there_much_faster(pairs):
    """Claim 3: D-AIMD is nearer x* than S-AIMD after 1,000 steps on every resource, reaches a
    derivative spread under 0.1 on every resource by 3,000 steps, S-AIMD not by 10,000."""
    for seed, (_, d, st) in pairs.items():
        dd, ds = at(d, "mean_rel_distance", 1_000), at(st, "mean_rel_distance", 1_000)
        assert np.all(dd < ds), f"seed {seed}: D {dd} vs S {ds} at 1,000 steps"
        assert np.all(at(d, "grad_spread", 3_000) < 0.1), f"seed {seed}"
        assert np.any(at(st, "grad_spread", STEPS) > 0.1), f"seed {seed}: S-AIMD already at consensus"


def test_both_end_near_the_same_averages_and_social_cost(pairs):
    """Claims 4 and 6: the typical |xbar_D - xbar_S| is of order 1e-3 (median under 1e-2) and
    the social costs of the averages agree within 2.5%."""
    for seed, (_, d, st) in pairs.items():
        diff = np.abs(d.average - st.average)
        assert np.median(diff) < 1e-2, f"seed {seed}: median {np.median(diff)}"
        cd, cs = at(d, "cost_average", STEPS)[0], at(st, "cost_average", STEPS)[0]
        assert abs(cd / cs - 1) < 0.025, f"seed {seed}: social costs {cd} vs {cs}"


def test_threshold_below_one_reduces_the_overshoot():
    """Claim 7: every gamma < 1 lowers the averages' sums and the share of steps with the demand
    above C_j, on every resource, and leaves the split among the agents unchanged."""
    for seed in CHOICE[:3] + HOLD_OUT[:3]:
        s = aimd.Scenario.paper(seed=seed)
        ref = aimd.optimum(s)
        prev_over, prev_frac, shapes = None, None, []
        for g in (1.0, 0.98, 0.95):
            r = aimd.simulate(scenario_with(s, threshold=g), "deterministic", steps=STEPS, record_every=1, optimum=ref)
            over = r.average.sum(axis=0) / s.capacities - 1
            frac = (col(r, "total_demand")[-3_000:] > s.capacities).mean(axis=0)
            if prev_over is not None:
                assert np.all(over < prev_over), f"seed {seed}, gamma {g}: sums {over} vs {prev_over}"
                assert np.all(frac < prev_frac), f"seed {seed}, gamma {g}: above C {frac} vs {prev_frac}"
            prev_over, prev_frac = over, frac
            sums = r.average.sum(axis=0)
            opt = aimd.optimum(scenario_with(s, capacities=sums))
            shapes.append(np.abs(r.average - opt.x).sum(axis=0) / sums)
        assert np.all(np.ptp(shapes, axis=0) < 0.003), f"seed {seed}: split changed with gamma {shapes}"


def test_the_rest_carry_on_when_agents_leave():
    """Claim 8 (as far as reproduced): when 15 of 60 agents leave halfway, the released capacity
    is taken up within 100 steps and the remaining agents move to their new optimum (their mean
    demand after the change is under a quarter of the old optimum's distance from it)."""
    leavers = list(range(0, 60, 4))
    keep = [i for i in range(60) if i % 4]
    leave, steps, window = 4_000, 8_000, 2_000
    for seed in CHOICE[:3] + HOLD_OUT:
        s = aimd.Scenario.paper(seed=seed)
        r = aimd.simulate(s, "deterministic", steps=steps, record_every=1, trace=keep,
                          population=[(leave, i, "leave") for i in leavers])
        tot = col(r, "total_demand")
        after = tot[leave:leave + 100]  # rows are steps 1.. (record_every=1): row k-1 is step k
        assert np.all((after >= s.capacities).any(axis=0)), f"seed {seed}: capacity not taken up"
        new = r.optimum[keep]
        old = aimd.optimum(s).x[keep]
        alloc = np.array([r.traces[i].demand[-window:].mean(axis=0) for i in keep])
        d_new = np.abs(alloc - new).sum(axis=0) / new.sum(axis=0)
        d_old = np.abs(old - new).sum(axis=0) / new.sum(axis=0)
        assert np.all(d_new < 0.25 * d_old), f"seed {seed}: {d_new} vs optimum shift {d_old}"


def test_report_figures_draw(pairs):
    _, d, st = pairs[1]
    fig = aimd.plot.compare_derivatives(d, st)
    assert len(fig.axes) == 3
    assert {t.get_text() for t in fig.axes[0].get_legend().get_texts()} >= {
        "D-AIMD (min-max over agents)",
        "S-AIMD (min-max over agents)",
    }
    fig = aimd.plot.difference_histogram(d, st)
    assert fig.axes[0].get_xscale() == "log"
    with pytest.raises(ValueError, match="bins"):
        aimd.plot.difference_histogram(d, st, bins=0)
