"""The control unit that holds capacity, from Python: ``simulate(..., control=...)``."""

import numpy as np
import pytest

import aimd
from conftest import hold_out_seeds

INTEGRAL = {"policy": "integral", "gain": 0.01}
# The hold-out tourist draws of docs/beyond/controller.md: the default bounds [0.5, 2] were
# chosen on draws 1-200 (crates/aimd-core/examples/controller_draws.rs), never on these.
CONTROL_HOLD_OUT = hold_out_seeds(1701, 24)


def _worst_excess(r):
    ts = r.timeseries
    last = ts["step"] == ts["step"].max()
    return float(np.max(np.abs(ts["sum_average"][last] / r.capacities - 1.0)))


# Draws 1-3 (the choice set of controller.md) and three of the hold-out draws.
@pytest.mark.parametrize("seed", [1, 2, 3, *CONTROL_HOLD_OUT[:3]])
def test_integral_controller_holds_capacity(seed):
    s = aimd.Scenario.paper(seed=seed)
    fixed = aimd.simulate(s, "deterministic", steps=10_000, record_every=100)
    held = aimd.simulate(s, "deterministic", steps=10_000, record_every=100, control=INTEGRAL,
                         optimum=fixed.reference)
    assert _worst_excess(fixed) > 0.005
    assert _worst_excess(held) < 0.003
    gap = lambda r: abs(r.timeseries["cost_ratio"][-1] - 1.0)  # noqa: E731
    assert gap(held) < 0.25 * gap(fixed)


@pytest.mark.parametrize("algorithm", ["deterministic", "stochastic"])
def test_default_controller_holds_capacity_on_hold_out_draws(algorithm):
    """The documented settings (gain 0.01, default bounds) on 24 hold-out tourist draws,
    after 20,000 and 30,000 steps: every sum of averages within 0.1% of capacity, and the
    distance to x* (mean over resources) below the fixed-threshold run's."""
    assert min(CONTROL_HOLD_OUT) > 200, "the hold-out set overlaps the choice set"
    for seed in CONTROL_HOLD_OUT:
        s = aimd.Scenario.paper(seed=seed)
        kw = dict(steps=30_000, seed=seed, record_every=10_000, optimum=aimd.optimum(s))
        fixed = aimd.simulate(s, algorithm, **kw)
        held = aimd.simulate(s, algorithm, control=INTEGRAL, **kw)
        for k in (20_000, 30_000):
            rows = lambda r, name: r.timeseries[name][r.timeseries["step"] == k]  # noqa: E731
            excess = rows(held, "sum_average") / s.capacities - 1.0
            assert np.all(np.abs(excess) < 1e-3), f"{algorithm}, draw {seed}, step {k}: {excess}"
            dh, df = rows(held, "mean_rel_distance").mean(), rows(fixed, "mean_rel_distance").mean()
            assert dh < df, f"{algorithm}, draw {seed}, step {k}: distance {dh} against {df} fixed"


def test_fixed_is_the_default_and_the_engine_exposes_thresholds():
    s = aimd.Scenario.paper(seed=1)
    a = aimd.simulate(s, "stochastic", steps=2000, seed=4, optimum=False)
    for control in (None, "fixed", {"policy": "fixed"}):
        b = aimd.simulate(s, "stochastic", steps=2000, seed=4, optimum=False, control=control)
        assert np.array_equal(a.demand, b.demand) and np.array_equal(a.events, b.events)
    e = aimd.Engine(s, control={"policy": "integral", "gain": 0.05, "min_threshold": 0.9})
    assert np.array_equal(e.thresholds, [1.0, 1.0, 1.0])
    e.step(3000)
    g = e.thresholds
    assert np.all((g >= 0.9) & (g < 1.0)), g
    assert np.array_equal(aimd.Engine(s).thresholds, [1.0, 1.0, 1.0])


def test_integral_runs_are_reproducible_across_threads():
    s = aimd.Scenario.paper(seed=2)
    runs = [aimd.simulate(s, "stochastic", steps=3000, seed=9, threads=t, control=INTEGRAL, optimum=False)
            for t in (1, 2)]
    assert np.array_equal(runs[0].demand, runs[1].demand)
    assert np.array_equal(runs[0].average, runs[1].average)


def test_control_from_toml(repo):
    text = (repo / "scenarios" / "paper.toml").read_text()
    text = text.replace("[defaults]", '[defaults]\ncontrol = { policy = "integral", gain = 0.01 }', 1)
    s = aimd.Scenario.from_toml_str(text, base_dir=str(repo / "scenarios"))
    name = next(iter(s.runs))
    r = aimd.simulate(s, run=name, steps=5000, optimum=False)
    plain = aimd.simulate(s, run=name, steps=5000, optimum=False, control="fixed")
    assert _worst_excess(r) < _worst_excess(plain)


@pytest.mark.parametrize(
    "control, message",
    [
        ({"policy": "integral", "gain": 0.0}, "control.gain = 0 is out of range"),
        ({"policy": "integral", "gain": float("nan")}, "control.gain = NaN is out of range"),
        ({"policy": "integral", "gain": 0.01, "min_threshold": 0.0}, "control.min_threshold = 0 is out of range"),
        ({"policy": "integral", "gain": 0.01, "max_threshold": 3.0}, "control.max_threshold = 3 is out of range"),
        ({"policy": "integral", "gain": "big"}, 'invalid type: string "big", expected f64'),
        ({"policy": "integral"}, "missing field `gain`"),
        ({"policy": "pid", "gain": 0.1}, "control.policy = 'pid': unknown variant `pid`"),
        ({"policy": "integral", "gain": 0.1, "gian": 1}, "control: unknown field `gian`"),
        ({"gain": 0.1}, "missing field `policy`"),
        (
            {"policy": "fixed", "gain": 0.1},
            "control: unknown field `gain`: policy `fixed` takes no parameters; `gain` is a parameter of policy "
            "`integral`",
        ),
        ("integral", "missing field `gain`"),
        (0.01, "control = 0.01 (float) has the wrong type"),
    ],
)
def test_bad_control_is_a_scenario_error(control, message):
    s = aimd.Scenario.paper(seed=1)
    with pytest.raises(aimd.ScenarioError) as info:
        aimd.simulate(s, steps=10, control=control)
    assert message in str(info.value), str(info.value)
    with pytest.raises(aimd.ScenarioError):
        aimd.Engine(s, control=control)
