"""The control unit that holds capacity: integral controller against fixed thresholds.

Regenerates ``docs/beyond/controller.md`` and its figure ``docs/beyond/controller.png`` on the
paper's scenario (60 tourist agents, 30,000 steps), from the repository root:

    python3 -m venv .venv-beyond && .venv-beyond/bin/pip install "./crates/aimd-py[plot]"
    .venv-beyond/bin/python scripts/beyond_controller.py

(about 5 s here). Policies compared, for D-AIMD (figure and table) and S-AIMD (table):

* ``gamma = 1``: the paper's control unit;
* the best fixed ``gamma``: a common threshold for all resources, swept over ``SWEEP``, the
  one with the smallest final distance to the optimum (chosen per agent draw, with hindsight);
* the integral controller ``{"policy": "integral", "gain": 0.01}`` (default bounds [0.5, 2]) and
  the same with ``max_threshold = 1`` (an earlier default).

The table is on agent draws ``SEEDS`` (1-5, the choice set with draws 1-200 of
``crates/aimd-core/examples/controller_draws.rs``); the hold-out paragraph is on
``hold_out_seeds(1701, 24)`` (``scripts/holdout.py``), the draws
``crates/aimd-py/tests/test_control.py`` asserts on.
"""

from __future__ import annotations

import argparse
import pathlib

import numpy as np

import aimd
from holdout import hold_out_seeds

REPO = pathlib.Path(__file__).resolve().parents[1]
STEPS = 30_000
EVERY = 30
SWEEP = [0.95, 0.96, 0.97, 0.975, 0.98, 0.985, 0.99, 1.0]
GAIN = 0.01
INTEGRAL = {"policy": "integral", "gain": GAIN}
INTEGRAL_CAPPED = {"policy": "integral", "gain": GAIN, "max_threshold": 1.0}
SEEDS = [1, 2, 3, 4, 5]
HOLD_OUT = hold_out_seeds(1701, 24)


def with_threshold(base: aimd.Scenario, gamma: float) -> aimd.Scenario:
    return aimd.Scenario([r.replace(threshold=gamma) for r in base.resources], base.agents)


def series(r: aimd.SimulationResult) -> dict:
    """Per recorded step: excess of the sums of averages over capacity (per resource),
    mean distance to the optimum (averaged over resources) and the cost ratio."""
    w = r.series
    m = len(r.capacities)
    steps = w["step"]
    excess = w["sum_average"] / r.capacities - 1.0
    dist = w["mean_rel_distance"]
    ratio = w["cost_ratio"]
    bits = float(r.events.sum()) / (m * r.steps)
    return {"step": steps, "excess": excess, "distance": dist.mean(axis=1), "ratio": ratio, "bits": bits}


def run_all(seed: int, algorithm: str) -> dict:
    base = aimd.Scenario.paper(seed=seed)
    ref = aimd.optimum(base)
    kw = dict(steps=STEPS, seed=seed, record_every=EVERY, optimum=ref)
    fixed = {g: series(aimd.simulate(with_threshold(base, g), algorithm, **kw)) for g in SWEEP}
    best = min((g for g in SWEEP if g != 1.0), key=lambda g: fixed[g]["distance"][-1])
    return {
        "gamma = 1": fixed[1.0],
        f"best fixed gamma = {best}": fixed[best],
        "integral, bounds [0.5, 2] (default)": series(aimd.simulate(base, algorithm, control=INTEGRAL, **kw)),
        "integral, bounds [0.5, 1]": series(aimd.simulate(base, algorithm, control=INTEGRAL_CAPPED, **kw)),
        "_best": best,
    }


def thresholds_over_time(seed: int, control: dict) -> tuple[np.ndarray, np.ndarray]:
    e = aimd.Engine(aimd.Scenario.paper(seed=seed), "deterministic", control=control)
    steps, gammas = [0], [e.thresholds.copy()]
    while e.step_count < STEPS:
        e.step(EVERY)
        steps.append(e.step_count)
        gammas.append(e.thresholds.copy())
    return np.array(steps), np.array(gammas)


def figure(runs: dict, path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [k for k in runs if not k.startswith("_")]
    colours = dict(zip(names, ["tab:red", "tab:orange", "tab:blue", "tab:green"]))
    fig, ax = plt.subplots(2, 2, figsize=(12, 8), constrained_layout=True)
    resources = ["RAM", "CPU", "disk"]
    styles = ["-", "--", ":"]
    a = ax[0, 0]
    for name in names:
        s = runs[name]
        for j, (res, ls) in enumerate(zip(resources, styles)):
            a.plot(s["step"], 100 * s["excess"][:, j], ls, color=colours[name], lw=1,
                   label=name if j == 0 else None)
    a.axhline(0, color="k", lw=0.5)
    a.set_ylim(-4, 5)
    a.set_title("sum of averages against capacity (RAM solid, CPU dashed, disk dotted)")
    a.set_ylabel("sum_i xbar_ij / C_j - 1  [%]")
    a.legend(fontsize=8)
    a = ax[0, 1]
    for name in names:
        a.semilogy(runs[name]["step"], runs[name]["distance"], color=colours[name], lw=1, label=name)
    a.set_title("distance to the optimum (mean over resources)")
    a.set_ylabel("sum_i |xbar_ij - x*_ij| / sum_i x*_ij")
    a.set_ylim(1e-3, 0.3)
    a.legend(fontsize=8)
    a = ax[1, 0]
    for name in names:
        a.plot(runs[name]["step"], runs[name]["ratio"], color=colours[name], lw=1, label=name)
    a.axhline(1, color="k", lw=0.5)
    a.set_ylim(0.95, 1.1)
    a.set_title("cost ratio sum f_i(xbar_i) / sum f_i(x*_i)")
    a.set_xlabel("step")
    a.legend(fontsize=8)
    a = ax[1, 1]
    for control, ls, name in [(INTEGRAL, "-", "bounds [0.5, 2]"), (INTEGRAL_CAPPED, "--", "bounds [0.5, 1]")]:
        steps, g = thresholds_over_time(1, control)
        for j, (res, c) in enumerate(zip(resources, ["tab:purple", "tab:brown", "tab:gray"])):
            a.plot(steps, g[:, j], ls, color=c, lw=1, label=f"{res}, {name}")
    a.axhline(runs["_best"], color="tab:orange", lw=1, label=f"best fixed gamma = {runs['_best']}")
    a.set_ylim(0.95, 1.06)
    a.set_title("thresholds gamma_j(k) of the integral controller (gain 0.01)")
    a.set_xlabel("step")
    a.legend(fontsize=7, ncol=2)
    fig.suptitle("D-AIMD, paper's scenario (60 tourists, agent draw 1): fixed thresholds against the integral controller")
    fig.savefig(path, dpi=110)


def rng(v: np.ndarray, fmt: str) -> str:
    """``lo-hi`` of ``v`` formatted, or one number when both print the same."""
    lo, hi = format(v.min(), fmt), format(v.max(), fmt)
    return lo if lo == hi else f"{lo}-{hi}"


def final(s: dict) -> tuple[float, float, float, float]:
    return float(np.abs(s["excess"][-1]).max()), float(s["distance"][-1]), float(s["ratio"][-1]), s["bits"]


def table(all_runs: dict) -> str:
    lines = [
        "| algorithm | policy | worst \\|sum of averages / C - 1\\| | distance to optimum | cost ratio "
        "| one-bits per resource per step |",
        "|---|---|---|---|---|---|",
    ]
    for algorithm, per_seed in all_runs.items():
        keys = ["gamma = 1", "best fixed", "integral, bounds [0.5, 2]", "integral, bounds [0.5, 1]"]
        for key in keys:
            vals = []
            for runs in per_seed:
                name = next(k for k in runs if k.startswith(key))
                vals.append(final(runs[name]))
            v = np.array(vals)
            label = key
            if key == "best fixed":
                label = "best fixed gamma (" + ", ".join(str(r["_best"]) for r in per_seed) + ")"
            lines.append(
                f"| {algorithm} | {label} | {rng(100 * v[:, 0], '.2f')}% "
                f"| {rng(v[:, 1], '.4f')} | {rng(v[:, 2], '.4f')} | {rng(v[:, 3], '.3f')} |"
            )
    return "\n".join(lines)


DOC = """# A control unit that holds capacity

![D-AIMD on the paper's scenario: gamma = 1, the best fixed gamma and the integral controller](controller.png)

**Takeaway.** {takeaway}

With fixed thresholds the paper's control unit lets the averages overshoot: it signals only
once the total demand has exceeded `gamma_j C_j`, the agents act on the bit one step later,
and D-AIMD's decrease is mild, so the time average of `sum_i x_ij` settles 0.5-3.5% above
`C_j` and the cost ratio above 1. A lower fixed threshold helps only as far as one number fits
all resources and all agent draws: the resources need different thresholds (the controller
finds about 0.99 for RAM, 0.97 for CPU and 0.98 for disk on draw 1), and the best common one
changes from one agent draw to the next.

## The controller

`control = {{ policy = "integral", gain = 0.01 }}` (TOML, per run or in `[defaults]`),
`aimd.simulate(..., control={{"policy": "integral", "gain": 0.01}})` (Python) or
`ControlPolicy::integral(0.01)` (Rust). Each step the control unit, from its own observation
of the total demand only, computes the relative excess `e_j(k) = (sum_i x_ij(k) - C_j) / C_j`,
sends the bit `sum_i x_ij(k) > gamma_j(k) C_j` exactly as before, and moves the threshold:

    gamma_j(k+1) = clamp(gamma_j(k) - gain * e_j(k), min_threshold, max_threshold)

starting from the resource's `threshold` (clamped into the bounds). It is still one bit per
resource per step; nothing is learned about any agent; runs stay bit-reproducible (the
controller is serial and deterministic).

* **Why it holds capacity.** While no bound is active, `gamma_j(K) = gamma_j(0) - gain *
  sum_{{k<K}} e_j(k)`, so the average relative excess over `K` steps is
  `(gamma_j(0) - gamma_j(K)) / (gain K)`: it goes to 0 like `1 / (gain K)`, and the long-run
  average total demand equals `C_j`.
* **Gain** in `(0, 1]`. `0.01` settles within a few hundred steps on the paper's scenario; the
  threshold then moves by about `0.01 * |e_j|`, a few 1e-4, per step. Gains from 0.001 to 0.05
  all hold capacity there (0.001 leaves about +0.1% after 30,000 steps, the `1 / (gain K)`
  term); larger gains make the threshold follow the demand's sawtooth.
* **Bounds.** `min_threshold` in `(0, 1]` (default 0.5) limits how early the unit may signal;
  `max_threshold` in `[min_threshold, 2]` (default 2) how late. They are safety limits, not an
  anti-windup: every step a bound clamps `gamma_j` breaks the identity above and loses the
  clamped credit for good. During the start-up ramp the demand is far below capacity and the
  threshold rises (to about 1.1 on the paper's scenario); that credit is exactly the start-up
  deficit, and the overshoot that follows repays it, so that the full-history averages reach
  `C_j`. With the earlier default `max_threshold = 1` (never signal later than the paper's
  unit) the deficit stays (about -0.03% after 30,000 steps) and, worse, on draws whose averages
  sit below capacity with `gamma = 1` the clamp holds them there: tourist draw 78 ends 1.0%
  below capacity on RAM after 20,000 steps, draws 82, 83 and 77 0.97%, 0.53% and 0.33%.
  The default bound 2 is reached only after a ramp whose summed deficit `sum_k |e_j(k)|` exceeds
  `(2 - gamma_j(0)) / gain` (100 at gain 0.01, a linear ramp of about 200 steps; the paper's
  takes about 20); there a smaller gain keeps the identity. The bound 2 is also what lets the
  controller hold capacity for classic AIMD, whose averages undershoot (by 7-20% on the
  paper's scenario with `gamma = 1`; the controller's thresholds settle near 1.1-1.3).
* **Cost.** With the fixed policy (the default) the control unit is the paper's, bit for bit
  (`fixed_policy_is_bit_identical_to_before` in `crates/aimd-core/tests/controller.rs`), and
  the step benchmark does not change (see below).

## On the paper's scenario

After {steps:,} steps, over agent draws {seeds} (S-AIMD with the same seeds for its draws),
ranges over the draws ("distance" is the mean over resources of
`sum_i |xbar_ij - x*_ij| / sum_i x*_ij`; the last column is the communication cost, the
bits the control unit sent divided by `m K`):

{table}

The best fixed `gamma` is chosen per draw, with hindsight, as the common threshold from
{sweep} with the smallest final distance; the controller needs no such choice. The distance
that remains under the controller is that of the averages' shares, not of their sums: the
overshoot no longer adds to it. For S-AIMD the distance is dominated by its random draws, so
holding capacity improves it less; the sums and the cost ratio improve as much as for D-AIMD.
The communication cost barely moves (last column: about 1% more one-bits than with
`gamma = 1`, as many as with the best fixed `gamma`).

## On draws nobody tuned on

{hold_out}

The finding is asserted on 10,000-step runs in `crates/aimd-core/tests/controller.rs`
(`integral_controller_holds_capacity_on_the_paper_scenario`: D-AIMD on draws 1-4 and S-AIMD
on 5-8 with the default bounds, worst excess above 0.5% with `gamma = 1` and below 0.3% with
the controller, cost-ratio gap at least 4 times smaller, D-AIMD distance at least 20% smaller;
`controller_beats_the_best_common_fixed_threshold`; `default_bounds_repay_the_deficit_a_bound_of_one_keeps`
on draw 78), and on the 24 hold-out draws above from Python in
`crates/aimd-py/tests/test_control.py` (`test_default_controller_holds_capacity_on_hold_out_draws`:
every sum within 0.1% of capacity and the distance below the fixed run's, at 20,000 and 30,000 steps).

Regenerate this page and its figure with

    python3 -m venv .venv-beyond && .venv-beyond/bin/pip install "./crates/aimd-py[plot]"
    .venv-beyond/bin/python scripts/beyond_controller.py
"""


def hold_out_paragraph() -> str:
    """Worst numbers of the default controller on the hold-out draws, D-AIMD and S-AIMD."""
    parts = []
    for algorithm, label in (("deterministic", "D-AIMD"), ("stochastic", "S-AIMD")):
        excess, ratio = [], []
        for seed in HOLD_OUT:
            s = aimd.Scenario.paper(seed=seed)
            kw = dict(steps=STEPS, seed=seed, record_every=10_000, optimum=aimd.optimum(s))
            fixed = aimd.simulate(s, algorithm, **kw)
            held = aimd.simulate(s, algorithm, control=INTEGRAL, **kw)
            for k in (20_000, 30_000):
                rows = lambda r, name: r.timeseries[name][r.timeseries["step"] == k]  # noqa: E731
                excess.append(float(np.max(np.abs(rows(held, "sum_average") / s.capacities - 1))))
                ratio.append(float(rows(held, "mean_rel_distance").mean() / rows(fixed, "mean_rel_distance").mean()))
        parts.append(
            f"{label}: every sum of averages within {100 * max(excess):.3f}% of capacity, distance to `x*` "
            f"{min(ratio):.2f}-{max(ratio):.2f} times the fixed-threshold run's"
        )
    return (
        f"The defaults were chosen on draws 1-200; on {len(HOLD_OUT)} other tourist draws, "
        "`hold_out_seeds(1701, 24)` (`scripts/holdout.py`: SplitMix64 from key 1701), after 20,000 and "
        f"{STEPS:,} steps with gain {GAIN} and the default bounds: " + "; ".join(parts) + "."
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(REPO / "docs" / "beyond"), help="output directory")
    args = p.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    all_runs = {alg: [run_all(seed, alg) for seed in SEEDS] for alg in ("D-AIMD", "S-AIMD")}
    figure(all_runs["D-AIMD"][0], out / "controller.png")
    d = all_runs["D-AIMD"]
    fixed = np.array([final(r["gamma = 1"]) for r in d])
    held = np.array([final(r["integral, bounds [0.5, 2] (default)"]) for r in d])
    best = np.array([final(next(v for k, v in r.items() if k.startswith("best"))) for r in d])
    takeaway = (
        f"On the paper's scenario (D-AIMD, {STEPS:,} steps, {len(SEEDS)} agent draws) the integral "
        f"controller (gain {GAIN}) brings the sums of averages to within {100 * held[:, 0].max():.2f}% of "
        f"capacity (against {rng(100 * fixed[:, 0], '.1f')}% over with gamma = 1 "
        f"and up to {100 * best[:, 0].max():.1f}% off with the best common fixed gamma), cutting the distance "
        f"to the optimum from {rng(fixed[:, 1], '.3f')} to {rng(held[:, 1], '.3f')} and the cost ratio "
        f"from {rng(fixed[:, 2], '.3f')} to {rng(held[:, 2], '.4f')}."
    )
    doc = DOC.format(
        takeaway=takeaway,
        hold_out=hold_out_paragraph(),
        steps=STEPS,
        seeds=", ".join(map(str, SEEDS)),
        table=table(all_runs),
        sweep=", ".join(str(g) for g in SWEEP if g != 1.0),
    )
    (out / "controller.md").write_text(doc)
    print(takeaway)
    print(table(all_runs))


if __name__ == "__main__":
    main()
