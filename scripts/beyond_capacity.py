"""Capacities that move: how the averages follow a step drop and a daily profile, and whether
the integral controller leaves S-AIMD's averages ergodic.

Regenerates ``docs/beyond/capacity.md``, its figure ``capacity.png`` and ``capacity.json``
(every number, per draw) on the paper's scenario (60 tourist agents, 30,000 steps). Run it
through ``bash scripts/beyond.sh`` or with any environment that has ``aimd-alloc[plot]``:

    python scripts/beyond_capacity.py [--out docs/beyond]

It takes 65-80 s on two cores (about 1,000 runs of 30,000 steps, and 32 seeds of S-AIMD to
200,000 steps for each ergodicity case). What is measured:

1. a drop of every capacity to 70% at step 15,000, and a daily profile (capacity times
   ``1 + 0.2 sin(2 pi k / 5000)``), for D-AIMD and S-AIMD, fixed thresholds and the integral
   controller (gain 0.01), full-history averages, sliding windows and exponential averages;
2. the floor: the same averaging at a constant capacity (70% of it for the drop's steady
   state, the scenario's for the profile);
3. the spread of the averages across S-AIMD's seeds (``aimd.seed_spread``) and its rate.

Settings (window, weight, band, checkpoints) are chosen on the selection draws ``SELECTION``;
every number on the page is measured on the held-out draws ``HOLD_OUT``
(``hold_out_seeds(1731, 5)`` of ``scripts/holdout.py``), which played no part in the choice.
"""

from __future__ import annotations

import argparse
import json
import pathlib
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import aimd  # noqa: E402
from holdout import hold_out_seeds  # noqa: E402

REPO = pathlib.Path(__file__).resolve().parents[1]
STEPS, DROP, SCALE, EVERY, BAND = 30_000, 15_000, 0.7, 50, 0.1
PERIOD, AMPLITUDE = 5_000, 0.2
BEFORE = (10_000, DROP)  # the steady state before the drop: records in [10,000, 15,000)
AFTER = 25_000  # ... and after it: records from 25,000 on
LAST = STEPS - 3 * PERIOD  # the profile's last three periods: records after 15,000
SELECTION = [1, 2, 3]
HOLD_OUT = hold_out_seeds(1731, 5)
WINDOWS = [50, 100, 250, 500, 1000, 2000, 3000, 5000]
WEIGHTS = [0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001, 0.0005]
GRID: dict[str, Any] = {"full": "full"}
GRID.update({f"window {w}": {"kind": "window", "steps": w} for w in WINDOWS})
GRID.update({f"exponential {w}": {"kind": "exponential", "weight": w} for w in WEIGHTS})
ALGS = {"deterministic": "D-AIMD", "stochastic": "S-AIMD"}
INTEGRAL = {"policy": "integral", "gain": 0.01}
CONTROLS: dict[str, Any] = {"fixed": None, "integral": INTEGRAL}
CAPACITY: dict[str, Any] = {
    "drop": {"change": [{"step": DROP, "scale": SCALE}], "band": BAND},
    "profile": {"periodic": {"period": PERIOD, "amplitude": AMPLITUDE}, "band": BAND},
    "constant": None,
    "constant 0.7": {"change": [{"step": 0, "scale": SCALE}], "band": BAND},
}
# Ergodicity: one agent draw, S-AIMD's seeds 1-32 (chosen on draw 1).
ERG_DRAW = HOLD_OUT[0]
ERG_SEEDS = list(range(1, 33))
ERG_CHECKPOINTS = [1_000, 2_000, 5_000, 10_000, 20_000, 50_000, 100_000, 200_000]
ERG_FIT = 10_000
LOSS = {"loss": {"model": "independent", "p": 0.1}}
PROFILE = CAPACITY["profile"]
EXP = {"kind": "exponential", "weight": 0.002}
# (case, capacity, seed_spread's keywords, last checkpoint)
ERGODICITY: list[tuple[str, str, dict[str, Any], int]] = [
    ("S-AIMD, fixed thresholds", "constant", {"algorithm": "stochastic"}, 200_000),
    ("S-AIMD, integral (gain 0.01)", "constant", {"algorithm": "stochastic", "control": INTEGRAL}, 200_000),
    ("S-AIMD, integral (gain 1)", "constant",
     {"algorithm": "stochastic", "control": {"policy": "integral", "gain": 1.0}}, 200_000),
    ("S-AIMD, fixed thresholds", "profile", {"algorithm": "stochastic", "capacity": PROFILE}, 200_000),
    ("S-AIMD, integral (gain 0.01)", "profile",
     {"algorithm": "stochastic", "control": INTEGRAL, "capacity": PROFILE}, 200_000),
    # The lossy channel's draws make these runs slower: they stop at 100,000 steps.
    ("D-AIMD, 10% loss, fixed thresholds", "constant", {"algorithm": "deterministic", "channel": LOSS}, 100_000),
    ("D-AIMD, 10% loss, integral (gain 0.01)", "constant",
     {"algorithm": "deterministic", "channel": LOSS, "control": INTEGRAL}, 100_000),
    ("D-AIMD, perfect channel", "constant", {"algorithm": "deterministic"}, 20_000),
    ("S-AIMD, fixed, exponential 0.002 (forgets)", "constant",
     {"algorithm": "stochastic", "averaging": EXP}, 200_000),
    ("S-AIMD, integral, exponential 0.002 (forgets)", "constant",
     {"algorithm": "stochastic", "control": INTEGRAL, "averaging": EXP}, 200_000),
]


# ---------------------------------------------------------------------------------------------
# one run and its numbers


def worst(r: Any) -> tuple[np.ndarray, np.ndarray]:
    """Recorded steps and the largest mean relative distance over resources at each."""
    return np.asarray(r.series["step"]), np.asarray(r.series["mean_rel_distance"]).max(axis=1)


def phase(k: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Amplitude and phase, per column, of the period-``PERIOD`` component of ``y(k)``."""
    w = 2 * np.pi * k / PERIOD
    y = y - y.mean(axis=0)
    a = 2 * np.mean(y * np.sin(w)[:, None], axis=0)
    b = 2 * np.mean(y * np.cos(w)[:, None], axis=0)
    return np.hypot(a, b), np.arctan2(b, a)


def lag_gain(r: Any, capacities: np.ndarray) -> tuple[float, float]:
    """Lag (steps) and amplitude ratio of the sums of averages behind the capacity, over the
    last three periods (a whole number of periods), mean over resources."""
    k = np.asarray(r.series["step"])
    keep = k > LAST
    amp_c, ph_c = phase(k[keep], np.asarray(r.series["capacity"])[keep] / capacities)
    amp_y, ph_y = phase(k[keep], np.asarray(r.series["sum_average"])[keep] / capacities)
    lag = (np.mod(ph_c - ph_y + np.pi, 2 * np.pi) - np.pi) * PERIOD / (2 * np.pi)
    return float(lag.mean()), float((amp_y / amp_c).mean())


def predicted(averaging: Any) -> tuple[float, float] | None:
    """Lag and gain of the averaging filter alone at the profile's frequency."""
    if averaging == "full":
        return None
    om = 2 * np.pi / PERIOD
    if averaging["kind"] == "window":
        w = averaging["steps"]
        return (w - 1) / 2, abs(np.sin(om * w / 2) / (w * np.sin(om / 2)))
    q = averaging["weight"]
    h = q / (1 - (1 - q) * np.exp(-1j * om))
    return float(-np.angle(h) / om), float(abs(h))


def nan_none(v: float) -> float | None:
    return None if np.isnan(v) else float(v)


def run(job: tuple[int, str, str, str, str]) -> dict[str, Any]:
    draw, alg, ctl, cap, av = job
    s = aimd.Scenario.paper(draw)
    kw: dict[str, Any] = {} if CAPACITY[cap] is None else {"capacity": CAPACITY[cap]}
    r = aimd.simulate(s, alg, steps=STEPS, seed=draw, record_every=EVERY, control=CONTROLS[ctl],
                      averaging=GRID[av], threads=1, **kw)
    k, d = worst(r)
    out: dict[str, Any] = {
        "before": float(d[(k >= BEFORE[0]) & (k < BEFORE[1])].mean()),
        "after": float(d[k >= AFTER].mean()),
        "post": float(d[k > LAST].mean()),  # drop: from the change on; profile: last 3 periods
    }
    if cap == "drop":
        t = r.tracking
        out["settle"] = nan_none(float(t["settle_steps"][0]))
        over = np.asarray(t["overshoot_steps"][0])
        out["overshoot_steps"] = None if np.isnan(over).any() else float(over.max())
        out["overshoot"] = float(np.max(t["overshoot"][0]))
    if cap == "profile":
        out["lag"], out["gain"] = lag_gain(r, s.capacities)
    return out


def run_all(jobs: list[tuple[int, str, str, str, str]]) -> dict[tuple[int, str, str, str, str], dict[str, Any]]:
    # Each run single-threaded, two at a time (the GIL is released while the engine steps).
    with ThreadPoolExecutor(max_workers=2) as ex:
        return dict(zip(jobs, ex.map(run, jobs)))


# ---------------------------------------------------------------------------------------------
# selection, hold-out, ergodicity


def select(sel: dict) -> dict[tuple[str, str, str], dict[str, str]]:
    """Per (algorithm, control, scenario): the window and the exponential weight with the
    smallest mean over the selection draws of the distance after the drop (from the change to
    the end) or over the profile's last three periods."""
    chosen = {}
    for alg in ALGS:
        for ctl in CONTROLS:
            for cap in ("drop", "profile"):
                score = {av: np.mean([sel[(d, alg, ctl, cap, av)]["post"] for d in SELECTION]) for av in GRID}
                chosen[(alg, ctl, cap)] = {
                    kind: min((av for av in GRID if av.startswith(kind)), key=score.__getitem__)
                    for kind in ("window", "exponential")
                }
    return chosen


def held_out_jobs(chosen: dict) -> list[tuple[int, str, str, str, str]]:
    jobs = []
    for alg in ALGS:
        for ctl in CONTROLS:
            avs = ["full"] + [av for cap in ("drop", "profile") for av in chosen[(alg, ctl, cap)].values()]
            for av in dict.fromkeys(avs):
                jobs += [(d, alg, ctl, cap, av) for d in HOLD_OUT for cap in CAPACITY]
    return jobs


def ergodicity() -> list[dict[str, Any]]:
    s = aimd.Scenario.paper(ERG_DRAW)
    rows = []
    for label, capacity, kw, top in ERGODICITY:
        cks = [k for k in ERG_CHECKPOINTS if k <= top]
        r = aimd.seed_spread(s, ERG_SEEDS, cks, fit_from=ERG_FIT, **kw)
        rows.append({"case": label, "capacity": capacity, "checkpoints": cks, "spread": r.spread.tolist(),
                     "per_resource": r.per_resource.tolist(), "slope": r.slope,
                     "slope_per_resource": r.slope_per_resource})
        print(f"ergodicity: {label}, {capacity}: slope {r.slope}", flush=True)
    return rows


# ---------------------------------------------------------------------------------------------
# the figure


def memory(av: str) -> float:
    """The steps an averaging remembers: ``W`` for a window, ``1 / w`` for a weight."""
    kind, value = av.split()
    return float(value) if kind == "window" else 1.0 / float(value)


STYLE = {("deterministic", "fixed"): ("C0", "-"), ("deterministic", "integral"): ("C0", "--"),
         ("stochastic", "fixed"): ("C1", "-"), ("stochastic", "integral"): ("C1", "--")}


def tradeoff_panel(ax: Any, sel: dict, cap: str, floor_cap: str | None, title: str) -> None:
    for (alg, ctl), (colour, ls) in STYLE.items():
        for kind, marker in (("window", "o"), ("exponential", "s")):
            avs = [av for av in GRID if av.startswith(kind)]
            x = [memory(av) for av in avs]
            y = [np.mean([sel[(d, alg, ctl, cap, av)]["post"] for d in SELECTION]) for av in avs]
            label = f"{ALGS[alg]}, {ctl}" if kind == "window" else None
            ax.loglog(x, y, ls, marker=marker, ms=3, color=colour, lw=1, label=label)
            if floor_cap is not None and kind == "exponential":
                f = [np.mean([sel[(d, alg, ctl, floor_cap, av)]["post"] for d in SELECTION]) for av in avs]
                ax.loglog(x, f, ":", color=colour, lw=1)
    ax.set_xlabel("memory: window W (circles) or 1 / weight (squares), steps")
    ax.set_ylabel("largest distance to x*(k)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)


def series_of(draw: int, alg: str, ctl: str, cap: str, av: str) -> Any:
    s = aimd.Scenario.paper(draw)
    return aimd.simulate(s, alg, steps=STEPS, seed=draw, record_every=EVERY, control=CONTROLS[ctl],
                         averaging=GRID[av], capacity=CAPACITY[cap])


def drop_panel(ax: Any, alg: str, chosen: dict) -> None:
    draw = HOLD_OUT[0]
    for ctl, ls in (("fixed", "-"), ("integral", "--")):
        for av, colour in (("full", "k"), (chosen[(alg, ctl, "drop")]["window"], "C2"),
                           (chosen[(alg, ctl, "drop")]["exponential"], "C3")):
            k, d = worst(series_of(draw, alg, ctl, "drop", av))
            ax.semilogy(k, d, ls, color=colour, lw=0.8, label=f"{ctl}, {av}")
    ax.axhline(BAND, color="grey", lw=0.5)
    ax.axvline(DROP, color="grey", lw=0.5)
    ax.set_ylim(2e-3, 1)
    ax.set_xlabel("step")
    ax.set_ylabel("largest distance to x*(k)")
    ax.set_title(f"{ALGS[alg]}: every capacity to 70% at step {DROP:,} (draw {draw}; band {BAND})", fontsize=9)
    ax.legend(fontsize=6, ncol=2)


def profile_panel(ax: Any, chosen: dict) -> None:
    draw = HOLD_OUT[0]
    s = aimd.Scenario.paper(draw)
    cases = [("deterministic", "fixed", chosen[("deterministic", "fixed", "profile")]["window"], "C0"),
             ("stochastic", "fixed", chosen[("stochastic", "fixed", "profile")]["exponential"], "C1"),
             ("deterministic", "fixed", "full", "k")]
    r = series_of(draw, *cases[0][:2], "profile", cases[0][2])
    k = np.asarray(r.series["step"])
    keep = k > STEPS - 2 * PERIOD
    ax.plot(k[keep], np.asarray(r.series["capacity"])[keep, 0] / s.capacities[0], color="grey", lw=2,
            label="capacity C(k) / C")
    for alg, ctl, av, colour in cases:
        r = series_of(draw, alg, ctl, "profile", av)
        ax.plot(k[keep], np.asarray(r.series["sum_average"])[keep, 0] / s.capacities[0], color=colour, lw=0.8,
                label=f"{ALGS[alg]}, {ctl}, {av}")
    ax.set_xlabel("step")
    ax.set_ylabel("RAM: sum of averages / C")
    ax.set_title(f"daily profile 1 + {AMPLITUDE} sin(2 pi k / {PERIOD:,}): the last two periods (draw {draw})",
                 fontsize=9)
    ax.legend(fontsize=7)


def ergodicity_panel(ax: Any, erg: list[dict[str, Any]]) -> None:
    for i, row in enumerate(r for r in erg if r["slope"] is not None):
        ls = "--" if "integral" in row["case"] else "-"
        ax.loglog(row["checkpoints"], row["spread"], ls, marker="o", ms=2, lw=1, color=f"C{i}",
                  label=f"{row['case']}, {row['capacity']} ({row['slope']:+.2f})")
    k = np.array([ERG_CHECKPOINTS[0], ERG_CHECKPOINTS[-1]], dtype=float)
    ax.loglog(k, erg[0]["spread"][0] * (k / k[0]) ** -0.5, ":", color="k", lw=1, label="k^(-1/2)")
    ax.set_xlabel("step k")
    ax.set_ylabel("spread of the averages across 32 seeds")
    ax.set_title(f"ergodicity: spread across seeds (draw {ERG_DRAW}; fitted slope from {ERG_FIT:,})", fontsize=9)
    ax.legend(fontsize=5.5)


def figure(sel: dict, chosen: dict, erg: list[dict[str, Any]], path: pathlib.Path) -> None:
    fig, ax = plt.subplots(3, 2, figsize=(12, 12), constrained_layout=True)
    drop_panel(ax[0, 0], "deterministic", chosen)
    drop_panel(ax[0, 1], "stochastic", chosen)
    profile_panel(ax[1, 0], chosen)
    tradeoff_panel(ax[1, 1], sel, "profile", "constant",
                   "profile: error over the last 3 periods (selection draws 1-3; dotted: constant C)")
    tradeoff_panel(ax[2, 0], sel, "drop", None,
                   "drop: mean distance from the drop to the end (selection draws 1-3)")
    ergodicity_panel(ax[2, 1], erg)
    fig.savefig(path, dpi=100)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------
# the page


def rng(v: Any, fmt: str = ".3f") -> str:
    """``lo-hi`` of ``v`` formatted, or one number when both print the same."""
    v = np.asarray(v, dtype=float)
    lo, hi = format(v.min(), fmt), format(v.max(), fmt)
    return lo if lo == hi else f"{lo}-{hi}"


def steps_txt(v: list[float | None]) -> str:
    got = [x for x in v if x is not None]
    if not got:
        return f"never (0 of {len(v)})"
    txt = rng(got, ",.0f")
    return txt if len(got) == len(v) else f"{txt} ({len(got)} of {len(v)}; the others never)"


class Held:
    """The held-out numbers: ``h(alg, ctl, cap, av, key)`` is the list over the held-out draws."""

    def __init__(self, held: dict, chosen: dict):
        self.held, self.chosen = held, chosen

    def __call__(self, alg: str, ctl: str, cap: str, av: str, key: str) -> list[Any]:
        return [self.held[(d, alg, ctl, cap, av)][key] for d in HOLD_OUT]

    def best(self, alg: str, ctl: str, cap: str, kind: str) -> str:
        return self.chosen[(alg, ctl, cap)][kind]

    def ratio(self, alg: str, ctl: str, cap: str, av: str, key: str, cap2: str, key2: str) -> np.ndarray:
        return np.array(self(alg, ctl, cap, av, key)) / np.array(self(alg, ctl, cap2, av, key2))


def drop_table(h: Held) -> str:
    lines = ["| algorithm | thresholds | averaging | before the drop | settles within 0.1 (steps) "
             "| sums below 1.1 C (steps) | after the drop | floor: 70% capacity throughout "
             "| mean from the drop on |", "|---|---|---|---|---|---|---|---|---|"]
    for alg, name in ALGS.items():
        for ctl in CONTROLS:
            for av in ("full", h.best(alg, ctl, "drop", "window"), h.best(alg, ctl, "drop", "exponential")):
                lines.append(
                    f"| {name} | {ctl} | {av} | {rng(h(alg, ctl, 'drop', av, 'before'))} "
                    f"| {steps_txt(h(alg, ctl, 'drop', av, 'settle'))} "
                    f"| {steps_txt(h(alg, ctl, 'drop', av, 'overshoot_steps'))} "
                    f"| {rng(h(alg, ctl, 'drop', av, 'after'))} | {rng(h(alg, ctl, 'constant 0.7', av, 'after'))} "
                    f"| {rng(h(alg, ctl, 'drop', av, 'post'))} |")
    return "\n".join(lines)


def profile_table(h: Held) -> str:
    lines = ["| algorithm | thresholds | averaging | error, last 3 periods | floor: constant capacity "
             "| error / floor | lag (steps) | the averaging's lag | amplitude ratio | the averaging's |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for alg, name in ALGS.items():
        for ctl in CONTROLS:
            for av in ("full", h.best(alg, ctl, "profile", "window"), h.best(alg, ctl, "profile", "exponential")):
                pred = predicted(GRID[av])
                lag, gain = ("", "") if pred is None else (f"{pred[0]:.1f}", f"{pred[1]:.2f}")
                lines.append(
                    f"| {name} | {ctl} | {av} | {rng(h(alg, ctl, 'profile', av, 'post'))} "
                    f"| {rng(h(alg, ctl, 'constant', av, 'post'))} "
                    f"| {rng(h.ratio(alg, ctl, 'profile', av, 'post', 'constant', 'post'), '.2f')} "
                    f"| {rng(h(alg, ctl, 'profile', av, 'lag'), '.0f')} | {lag} "
                    f"| {rng(h(alg, ctl, 'profile', av, 'gain'), '.2f')} | {gain} |")
    return "\n".join(lines)


def verdict(slope: float | None) -> str:
    if slope is None:
        return "0 (every seed the same run)"
    if slope < -0.35:
        return "shrinks like k^(-1/2)"
    return "stalls" if slope > -0.15 else "shrinks, slower than k^(-1/2)"


def spread_txt(v: float) -> str:
    return "0" if v == 0 else format(v, ".4f")


def slope_txt(v: float | None) -> str:
    return "none" if v is None else format(v, "+.2f")


def ergodicity_table(erg: list[dict[str, Any]]) -> str:
    lines = ["| case | capacity | spread at 10,000 | at the last checkpoint | fitted slope | RAM, CPU, disk "
             "| verdict |", "|---|---|---|---|---|---|---|"]
    for row in erg:
        at = row["checkpoints"].index(ERG_FIT)
        lines.append(
            f"| {row['case']} | {row['capacity']} | {spread_txt(row['spread'][at])} "
            f"| {spread_txt(row['spread'][-1])} (k = {row['checkpoints'][-1]:,}) | {slope_txt(row['slope'])} "
            f"| {', '.join(slope_txt(v) for v in row['slope_per_resource'])} | {verdict(row['slope'])} |")
    return "\n".join(lines)


def chosen_table(chosen: dict) -> str:
    lines = ["| algorithm | thresholds | drop: window | drop: exponential | profile: window | profile: exponential |",
             "|---|---|---|---|---|---|"]
    for alg, name in ALGS.items():
        for ctl in CONTROLS:
            c = [chosen[(alg, ctl, cap)][kind] for cap in ("drop", "profile") for kind in ("window", "exponential")]
            lines.append(f"| {name} | {ctl} | " + " | ".join(v.split()[1] for v in c) + " |")
    return "\n".join(lines)


def srng(v: list[Any]) -> str:
    """A range of signed numbers: ``-0.54 to -0.46``."""
    lo, hi = format(min(v), "+.2f"), format(max(v), "+.2f")
    return lo if lo == hi else f"{lo} to {hi}"


def memory_txt(av: str) -> str:
    kind, value = av.split()
    return f"a window of {int(value):,} steps" if kind == "window" else f"an exponential average of weight {value}"


def ratio_txt(a: list[Any], b: list[Any]) -> str:
    return rng(np.array(a, dtype=float) / np.array(b, dtype=float), ".2f")


def takeaway(h: Held, erg: list[dict[str, Any]]) -> str:
    D, S, F, I = "deterministic", "stochastic", "fixed", "integral"
    dw = h.best(D, F, "drop", "window")
    se, sei = h.best(S, F, "drop", "exponential"), h.best(S, I, "drop", "exponential")
    sp = h.best(S, F, "profile", "exponential")
    dp = h.best(D, F, "profile", "window")
    keep = [r["slope"] for r in erg if r["case"].startswith("S-AIMD") and "forgets" not in r["case"]]
    forget = [r["slope"] for r in erg if "forgets" in r["case"]]
    return (
        f"After every capacity drops by 30%, the paper's full-history averages never come back within "
        f"{BAND} of the new optimum (still {rng(h(D, F, 'drop', 'full', 'after') + h(S, F, 'drop', 'full', 'after'))} "
        f"away 10,000-15,000 steps later, D-AIMD and S-AIMD alike), and over a daily profile their sums follow "
        f"{rng(h(D, F, 'profile', 'full', 'gain'), '.2f')} of its swing. D-AIMD needs almost no memory: "
        f"with {memory_txt(dw)} it is within {BAND} of the new optimum {steps_txt(h(D, F, 'drop', dw, 'settle'))} steps "
        f"after the drop and then as close as a run that had 70% capacity all along "
        f"({rng(h(D, F, 'drop', dw, 'after'))} against {rng(h(D, F, 'constant 0.7', dw, 'after'))}), and it "
        f"follows the profile with an error of {rng(h(D, F, 'profile', dp, 'post'))} (constant capacity: "
        f"{rng(h(D, F, 'constant', dp, 'post'))}); the integral controller brings these to "
        f"{rng(h(D, I, 'drop', dw, 'after'))} and {rng(h(D, I, 'profile', dp, 'post'))}. S-AIMD must average its "
        f"random back-offs over a thousand steps or more: it settles {steps_txt(h(S, F, 'drop', se, 'settle'))} "
        f"steps after the drop ({steps_txt(h(S, I, 'drop', sei, 'settle'))} with the controller) and follows the "
        f"profile with an error of {rng(h(S, F, 'profile', sp, 'post'))}, "
        f"{ratio_txt(h(S, F, 'profile', sp, 'post'), h(D, F, 'profile', dp, 'post'))} times D-AIMD's. "
        f"The integral controller leaves S-AIMD ergodic here: the spread of the averages across 32 seeds "
        f"shrinks like k^({srng(keep)}) with it and without it, with and without a moving capacity; only "
        f"averages that forget stall (k^({srng(forget)}))."
    )


def drop_findings(h: Held, sel: dict) -> str:
    D, S, F, I = "deterministic", "stochastic", "fixed", "integral"
    dw, de = h.best(D, F, "drop", "window"), h.best(D, F, "drop", "exponential")
    sw, se = h.best(S, F, "drop", "window"), h.best(S, F, "drop", "exponential")
    siw, sie = h.best(S, I, "drop", "window"), h.best(S, I, "drop", "exponential")
    short = [av for av in GRID if av != "full" and memory(av) <= 100]
    short_s = rng([sel[(d, S, F, "drop", av)]["post"] for d in SELECTION for av in short])
    return f"""\
- **Finding (full averages never track).** With the paper's full-history averages no run settles
  within {BAND} after the drop, with either algorithm or controller: the averages still carry the
  15,000 steps before it, so they end {rng(h(D, F, 'drop', 'full', 'after') + h(S, F, 'drop', 'full', 'after'))}
  away with fixed thresholds and {rng(h(D, I, 'drop', 'full', 'after') + h(S, I, 'drop', 'full', 'after'))}
  with the controller, against a floor of {rng(h(D, F, 'constant 0.7', 'full', 'after'))} for the same
  averages at 70% capacity throughout, and their sums never come back below 1.1 times the new
  capacities.
- **Finding (D-AIMD forgets for free).** D-AIMD's demand stays near the optimum by itself, in a
  sawtooth a few steps long, so a memory of tens of steps is enough to average it: with {memory_txt(dw)}
  it is as close before the drop as with the full history
  ({rng(h(D, F, 'drop', dw, 'before'))} against {rng(h(D, F, 'drop', 'full', 'before'))}), settles
  {steps_txt(h(D, F, 'drop', dw, 'settle'))} steps after it ({memory_txt(de)}:
  {steps_txt(h(D, F, 'drop', de, 'settle'))}; the records are 50 steps apart) and is then at the floor.
- **Finding (the distance after the drop is the smaller capacity's).** D-AIMD's steady distance
  after the drop, {rng(h(D, F, 'drop', dw, 'after'))} (above the default band 0.05), is not a
  remnant of the change: a run with 70% capacity from the start is as far
  ({rng(h(D, F, 'constant 0.7', dw, 'after'))}; ratio {ratio_txt(h(D, F, 'drop', dw, 'after'), h(D, F, 'constant 0.7', dw, 'after'))}).
  Before the drop it is {rng(h(D, F, 'drop', dw, 'before'))}: presumably the overshoot of fixed
  thresholds (the demand's sawtooth above the event level, a few of the agents' joint increments)
  is a larger share of a smaller capacity. With the controller, which removes the overshoot, the
  distance does not grow (below).
- **Finding (the controller).** The integral controller removes that overshoot: after the drop
  D-AIMD is {rng(h(D, I, 'drop', dw, 'after'))} from the optimum with the same window
  ({ratio_txt(h(D, I, 'drop', dw, 'after'), h(D, F, 'drop', dw, 'after'))} times the fixed
  thresholds' distance), again at its floor ({rng(h(D, I, 'constant 0.7', dw, 'after'))}), and
  settles as fast ({steps_txt(h(D, I, 'drop', dw, 'settle'))} steps). Its threshold is the
  dimensionless `gamma_j`, so the event level moves with the capacity at once and nothing has to
  be unlearned. At a constant capacity the short memory costs a little under the controller
  ({rng(h(D, I, 'drop', dw, 'before'))} before the drop, against {rng(h(D, I, 'drop', 'full', 'before'))}
  with the full history), where the overshoot no longer hides D-AIMD's own sawtooth.
- **Finding (S-AIMD needs a long memory).** S-AIMD's random back-offs make a short average noisy
  (selection draws: {short_s} from the drop on with memories of at most 100 steps), so its best memories are
  long, {memory_txt(sw)} or {memory_txt(se)}; with them it settles
  {steps_txt(h(S, F, 'drop', sw, 'settle'))} and {steps_txt(h(S, F, 'drop', se, 'settle'))} steps after the drop with fixed
  thresholds: erratically, because its floor ({rng(h(S, F, 'constant 0.7', se, 'after'))}) is close to the band and
  its noise crosses it. The controller makes its settling regular ({memory_txt(siw)}:
  {steps_txt(h(S, I, 'drop', siw, 'settle'))}; {memory_txt(sie)}: {steps_txt(h(S, I, 'drop', sie, 'settle'))} steps),
  and the sums of averages come back below 1.1 times the capacities after
  {steps_txt(h(S, I, 'drop', sie, 'overshoot_steps'))} steps against {steps_txt(h(S, F, 'drop', se, 'overshoot_steps'))}.
"""


def profile_findings(h: Held) -> str:
    D, S, F, I = "deterministic", "stochastic", "fixed", "integral"
    dw, de = h.best(D, F, "profile", "window"), h.best(D, F, "profile", "exponential")
    sw, se = h.best(S, F, "profile", "window"), h.best(S, F, "profile", "exponential")
    lags: list[str] = []
    added: list[float] = []
    for alg, av in ((D, dw), (D, de), (S, sw), (S, se)):
        pred = predicted(GRID[av])
        assert pred is not None
        lags.append(f"{ALGS[alg]} {av}: {rng(h(alg, F, 'profile', av, 'lag'), '.0f')} against {pred[0]:.1f}")
        added += list(np.array(h(alg, I, "profile", av, "lag")) - np.array(h(alg, F, "profile", av, "lag")))
    return f"""\
- **Finding (the lag is the averaging's).** The demand follows the capacity at once (the agents'
  joint increase is far faster than the profile), so the sums of averages lag it by the averaging
  filter's own delay at the profile's frequency, within a few steps with fixed thresholds
  ({'; '.join(lags)} steps); the controller adds {rng(added, '.0f')} steps. The full-history average integrates the
  swing: its sums follow {rng(h(D, F, 'profile', 'full', 'gain'), '.2f')} of it, about a quarter period
  ({rng(h(D, F, 'profile', 'full', 'lag'), ',.0f')} steps) late, and stay
  {rng(h(D, F, 'profile', 'full', 'post') + h(S, F, 'profile', 'full', 'post'))} from the optimum.
- **Finding (D-AIMD follows the day).** With {memory_txt(dw)} D-AIMD tracks the profile at
  {rng(h(D, F, 'profile', dw, 'post'))}, {rng(h.ratio(D, F, 'profile', dw, 'post', 'constant', 'post'), '.2f')} times its
  floor at a constant capacity ({rng(h(D, F, 'constant', dw, 'post'))}, as close as the full history gets there:
  {rng(h(D, F, 'constant', 'full', 'post'))}). The controller cuts the error to
  {rng(h(D, I, 'profile', dw, 'post'))} ({ratio_txt(h(D, I, 'profile', dw, 'post'), h(D, F, 'profile', dw, 'post'))} times) and makes the sums follow the whole swing (amplitude ratio
  {rng(h(D, I, 'profile', dw, 'gain'), '.2f')} against {rng(h(D, F, 'profile', dw, 'gain'), '.2f')} with fixed
  thresholds, whose overshoot weighs more when the capacity is low).
- **Finding (S-AIMD cannot follow the day closely).** The memory S-AIMD needs to average out its
  back-offs is a sizeable part of the period, so its best, {memory_txt(se)}, tracks the profile at
  {rng(h(S, F, 'profile', se, 'post'))} ({rng(h.ratio(S, F, 'profile', se, 'post', 'constant', 'post'), '.2f')} times the
  same averaging at a constant capacity, and {ratio_txt(h(S, F, 'profile', se, 'post'), h(D, F, 'profile', dw, 'post'))}
  times D-AIMD's error); {memory_txt(sw)} gives {rng(h(S, F, 'profile', sw, 'post'))}. The controller
  does not change this ({rng(h(S, I, 'profile', se, 'post'))}): the error is the averaging's lag and noise,
  not the sums' overshoot.
"""


def ergodicity_findings(erg: list[dict[str, Any]]) -> str:
    s_keep = [r for r in erg if r["case"].startswith("S-AIMD") and "forgets" not in r["case"]]
    forget = [r for r in erg if "forgets" in r["case"]]
    loss = [r for r in erg if "loss" in r["case"]]
    s_fixed = next(r for r in s_keep if r["capacity"] == "constant" and "fixed" in r["case"])
    at = s_fixed["checkpoints"].index(ERG_FIT)
    less = [s_fixed["spread"][at] / r["spread"][at] for r in loss]
    return f"""\
- **Finding (the controller keeps S-AIMD ergodic).** With fixed thresholds and with the integral
  controller (gain 0.01, and even gain 1), at a constant capacity and under the daily profile, the
  spread of S-AIMD's averages across seeds shrinks at the central limit theorem's rate: fitted
  slopes {srng([r['slope'] for r in s_keep])} (per resource {srng([v for r in s_keep for v in r['slope_per_resource']])}),
  from {rng([r['spread'][at] for r in s_keep])} at step 10,000 to {rng([r['spread'][-1] for r in s_keep])}
  at 200,000. No case stalls. Our reading (not a proof): the controller's only state is one
  threshold per resource, driven by the total demand alone, and it comes to rest where the
  long-run mean total equals the capacity; that threshold is the same for every seed, so the
  seeds do not settle on different averages. Where a bound clamps the threshold
  ([controller.md](controller.md)) the identity behind this breaks, and this measurement is the way
  to ask again.
- **Finding (a stall shows).** Averages that forget never converge, by construction: with an
  exponential weight of 0.002 the spread stays at {rng([v for r in forget for v in r['spread'][at:]])}
  from step 10,000 on (slopes {srng([r['slope'] for r in forget])}), with or without the controller. The
  measurement tells a stall from convergence at these run lengths.
- D-AIMD over a perfect channel has no randomness: every seed is the same run, and the spread is
  exactly 0 (trivially; `crates/aimd-py/tests/test_spread.py` checks it). Over a channel that
  loses 10% of the bits independently (the channel's draws are the seed's), D-AIMD's averages are
  {rng(less, '.1f')} times less spread than S-AIMD's at step 10,000 and shrink at the same rate
  (slopes {srng([r['slope'] for r in loss])}), with or without the controller.
"""


DOC = """# Capacities that move: a 30% drop and a daily profile

![a drop and a daily profile, D-AIMD and S-AIMD, and the spread of the averages across seeds](capacity.png)

**Takeaway.** {takeaway}

On the paper's scenario (60 tourist agents, [model.md](../model.md) section 5; moving capacities:
section 2.3), {steps:,} steps recorded every {every} steps:

- **a drop**: every capacity to 70% of the scenario's from step {drop:,} on,
  `capacity={{"change": [{{"step": {drop}, "scale": {scale}}}], "band": {band}}}`;
- **a daily profile**: every capacity times `1 + {amplitude} sin(2 pi k / {period})`,
  `capacity={{"periodic": {{"period": {period}, "amplitude": {amplitude}}}}}`;
- D-AIMD and S-AIMD (S-AIMD's seed is the agent draw), fixed thresholds (`gamma = 1`) and the
  integral controller (`control={{"policy": "integral", "gain": 0.01}}`), with the paper's
  full-history averages, sliding windows of {windows} steps and exponential averages of weight
  {weights} (`averaging=`).

The distance is the largest over the three resources of `mean_rel_distance`,
`sum_i |xbar_ij - x*_ij(k)| / sum_i x*_ij(k)`, to the optimum for the capacities in force
(the distance the settling rule of model.md section 2.3 uses).

**Which draws.** Every setting was chosen on the selection draws {selection} (and the ergodicity
runs on draw 1); every number on this page is measured on five held-out draws that played no part
in any choice, `hold_out_seeds(1731, 5)` of `scripts/holdout.py`: {hold_out}. Ranges are over these
five draws. Two exceptions say so where they appear: the table of choices and the figure's two
memory panels (middle right, bottom left) are the selection draws'; the figure's other panels are
held-out draw {first}. The statements marked **Finding** are asserted on shorter runs, on the
selection draws and on held-out draws, in `crates/aimd-py/tests/test_capacity_findings.py` (the
spread's contract in `crates/aimd-py/tests/test_spread.py`). `capacity.json` holds every number per
draw.

## Settings, chosen on the selection draws

- **Band {band}.** A change settles when the distance is within the band at a record and at every
  record until the next change. The default band 0.05 lies below the floor after the drop (D-AIMD with fixed thresholds and
  any memory that forgets stays {band_floor} away from step {after:,} on, on the selection draws),
  so with 0.05 no averaging of D-AIMD with fixed thresholds would ever settle and the number
  would measure the floor, not the transient. {band} lies above the steady distance after the drop of D-AIMD with every memory,
  and of S-AIMD (fixed thresholds) with its longest memories only ({s_below}); with the
  shorter ones S-AIMD hardly ever comes within {band}.
- **Profile: period {period:,}, amplitude {amplitude}.** Six periods per run, so that the last three
  (after step {last:,}, when every averaging has forgotten the start) are a whole number of periods;
  the period is 100 times the memory D-AIMD needs and a few times what S-AIMD needs, so the profile
  tells them apart. A day-night swing of 20% either way is a plausible load on a shared site, and the capacities
  then move by at most `2 pi 0.2 C / {period}`, about 2.5e-4 C (0.008 GB of RAM) per step, far below
  the agents' joint increase (60 alpha, 1.5 GB of RAM per step): the demand can follow, and the
  question is whether the averages can.
- **Memories.** For each algorithm and thresholds, the window and the weight with the smallest mean
  distance over the selection draws, from the drop to the end (drop) or over the last three periods
  (profile):

{chosen}

  The figure's memory panels show the whole choice. For D-AIMD every memory from 10 to about 100
  steps does as well (the choice among them is noise); for S-AIMD there is a best memory, long
  enough to average its random back-offs, short enough to follow the change.
- **Floor.** For each averaging the same run at a constant capacity: 70% of the scenario's throughout
  for the drop (its distance over {after:,}-{steps:,}), the scenario's for the profile (its distance
  over the same last three periods). A tracking error at its floor is as small as that averaging
  gets with no change at all; the best averaging of each row's algorithm and thresholds is the
  strongest alternative.

## 1. A 30% drop at step {drop:,}

"Before": the mean distance over steps {before0:,}-{drop:,}; "settles": `tracking["settle_steps"]`
at band {band} (records are {every} steps apart); "sums below 1.1 C": `tracking["overshoot_steps"]`,
the steps until every resource's sum of averages stays within 10% above its new capacity (at the
drop it is {overshoot} above, for every averaging: about the old capacity over the new); "after": the mean
distance over {after:,}-{steps:,}; "mean from the drop on": the choice's criterion.

{drop_table}

{drop_findings}
## 2. A daily profile

"Error": the mean distance over the last three periods ({last:,}-{steps:,}); lag and amplitude
ratio: of the sums of averages behind the capacity, from their period-{period:,} components over the
same periods (mean over resources); "the averaging's": the lag and ratio of the averaging filter
alone at that frequency (a window of `W` steps: `(W - 1) / 2` and
`|sin(pi W / P) / (W sin(pi / P))|`; weight `w`: the phase and modulus of
`w / (1 - (1 - w) e^(-2 pi i / P))`).

{profile_table}

{profile_findings}
## 3. Ergodicity: does the integral controller keep S-AIMD's averages converging?

If S-AIMD's chain is uniquely ergodic, its averages converge to one limit whatever the seed.
Integral action can destroy unique ergodicity: the integrator's state may come to rest at
different values, and the seeds would then settle on different averages.
`aimd.seed_spread(scenario, seeds, checkpoints, **options)` ([python.md](../python.md)) measures it:
one engine per seed, stepped to every checkpoint `k`; with `m_ij(k)` and `s_ij(k)` the across-seed
mean and standard deviation of `xbar_ij(k)`, the spread of resource `j` is
`sqrt(mean_i s_ij^2) / mean_i m_ij` and the spread is the root mean square of those over resources.
Averages that obey a central limit theorem spread like `k^(-1/2)`; a spread that stalls means the
seeds' averages do not meet.

Runs: agent draw {erg_draw} (held out; the cases, checkpoints and fit were chosen on draw 1),
S-AIMD's (or the channel's) seeds {erg_seeds}, checkpoints {erg_checkpoints}, the slope fitted from
step {erg_fit:,} on (before it the averages still carry the start-up ramp).

{ergodicity_table}

{ergodicity_findings}
## Regenerate

    bash scripts/beyond.sh            # this page and the others; --no-capacity skips this one

or, in an environment with `aimd-alloc[plot]`, `python scripts/beyond_capacity.py [--out DIR]`
(65-80 s on two cores).
"""


def page(sel: dict, chosen: dict, h: Held, erg: list[dict[str, Any]]) -> str:
    return DOC.format(
        takeaway=takeaway(h, erg), steps=STEPS,
        overshoot=rng([100 * v["overshoot"] for v in h.held.values() if "overshoot" in v], ".0f") + "%",
        s_below=", ".join(av for av in GRID if av != "full" and max(
            sel[(d, "stochastic", "fixed", "drop", av)]["after"] for d in SELECTION) < BAND),
        band_floor=rng([sel[(d, "deterministic", "fixed", "drop", av)]["after"] for d in SELECTION
                        for av in GRID if av != "full"]), every=EVERY, drop=DROP, scale=SCALE, band=BAND,
        amplitude=AMPLITUDE, period=PERIOD, last=LAST, after=AFTER, before0=BEFORE[0],
        windows=", ".join(f"{w:,}" for w in WINDOWS), weights=", ".join(map(str, WEIGHTS)),
        selection=", ".join(map(str, SELECTION)), hold_out=", ".join(map(str, HOLD_OUT)), first=HOLD_OUT[0],
        chosen=chosen_table(chosen), drop_table=drop_table(h), drop_findings=drop_findings(h, sel),
        profile_table=profile_table(h), profile_findings=profile_findings(h),
        erg_draw=ERG_DRAW, erg_seeds=f"{ERG_SEEDS[0]}-{ERG_SEEDS[-1]}",
        erg_checkpoints=", ".join(f"{k:,}" for k in ERG_CHECKPOINTS), erg_fit=ERG_FIT,
        ergodicity_table=ergodicity_table(erg), ergodicity_findings=ergodicity_findings(erg),
    )


def numbers(sel: dict, chosen: dict, held: dict, erg: list[dict[str, Any]]) -> dict[str, Any]:
    def flat(runs: dict) -> list[dict[str, Any]]:
        return [{"draw": d, "algorithm": a, "thresholds": c, "capacity": cap, "averaging": av, **v}
                for (d, a, c, cap, av), v in runs.items()]

    return {
        "settings": {"steps": STEPS, "drop": DROP, "scale": SCALE, "record_every": EVERY, "band": BAND,
                     "period": PERIOD, "amplitude": AMPLITUDE, "selection": SELECTION, "hold_out": HOLD_OUT},
        "chosen": [{"algorithm": a, "thresholds": c, "capacity": cap, **v} for (a, c, cap), v in chosen.items()],
        "selection": flat(sel),
        "hold_out": flat(held),
        "ergodicity": {"draw": ERG_DRAW, "seeds": ERG_SEEDS, "fit_from": ERG_FIT, "cases": erg},
    }


def rounded(v: Any) -> Any:
    """``v`` with every float to 6 significant digits (the page prints at most 4)."""
    if isinstance(v, float):
        return float(f"{v:.6g}")
    if isinstance(v, dict):
        return {k: rounded(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [rounded(x) for x in v]
    return v


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "docs" / "beyond"), help="output directory")
    out = pathlib.Path(ap.parse_args().out)
    out.mkdir(parents=True, exist_ok=True)
    sel = run_all([(d, a, c, cap, av) for d in SELECTION for a in ALGS for c in CONTROLS
                   for cap in ("drop", "profile", "constant") for av in GRID])
    chosen = select(sel)
    held = run_all(held_out_jobs(chosen))
    erg = ergodicity()
    figure(sel, chosen, erg, out / "capacity.png")
    h = Held(held, chosen)
    (out / "capacity.md").write_text(page(sel, chosen, h, erg))
    (out / "capacity.json").write_text(json.dumps(rounded(numbers(sel, chosen, held, erg))) + "\n")
    print(f"wrote {out / 'capacity.md'}, capacity.png and capacity.json")
    print(takeaway(h, erg))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
