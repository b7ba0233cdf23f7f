"""Beyond the paper: a lossy, late channel and agents that come and go, measured.

Regenerates ``docs/beyond/README.md`` and its figures (``channel_loss.png``,
``channel_delay.png``, ``recovery.png``) on the paper's scenario (60 tourist agents, one cost
draw per seed). Run it through ``bash scripts/beyond.sh`` (which makes ``.venv-beyond`` and
installs the module from this checkout), or with any environment that has ``aimd-alloc[plot]``:

    python scripts/beyond.py [--out docs/beyond] [--seeds 1,2,3,4,5,6,7,8]

It takes about 25 s. The controller study (``docs/beyond/controller.md``) is made by
``scripts/beyond_controller.py``; this page links to it and quotes its takeaway. The
moving-capacity study (``docs/beyond/capacity.md``) is made by ``scripts/beyond_capacity.py``.

What is measured (every number on the page is computed here):

1. the mean relative distance to the optimum after ``STEPS`` steps against the independent
   loss rate and against the feedback delay (common, and per agent on top of the paper's
   delay 1), D-AIMD and S-AIMD, one run per seed; a Gilbert-Elliott channel of the same mean
   loss as one independent point; events sent and bits lost;
2. recovery after a quarter of the agents leave, and after a quarter arrive at once, at step
   ``CHANGE`` of ``CHANGE_RUN``, for the full-history average against sliding windows and
   exponentially weighted averages; recovery time is the first recorded step after the change
   at which the mean relative distance of every resource is within ``RECOVERED`` (the rule of
   ``aimd_core::recovery_steps``).
"""

from __future__ import annotations

import argparse
import json
import pathlib
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import aimd  # noqa: E402

REPO = pathlib.Path(__file__).resolve().parents[1]
DPI = 110
STEPS = 10_000
LOSS = [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5]
DELAY = list(range(0, 11))
# Gilbert-Elliott: good -> bad with 0.05, bad -> good with 0.2 (bursts of 5 steps on average),
# no loss when good, every bit lost when bad: stationary P(bad) = 0.05 / 0.25 = 0.2 = mean loss.
GE = {"model": "gilbert_elliott", "good_to_bad": 0.05, "bad_to_good": 0.2, "loss_good": 0.0, "loss_bad": 1.0}
GE_MEAN = 0.2
CHANGE = 10_000
CHANGE_RUN = 20_000
EVERY = 50
RECOVERED = 0.05
QUARTER = 15
AVERAGING: dict[str, Any] = {
    "full": "full",
    "window 500": {"kind": "window", "steps": 500},
    "window 1000": {"kind": "window", "steps": 1000},
    "window 2000": {"kind": "window", "steps": 2000},
    "window 5000": {"kind": "window", "steps": 5000},
    "exponential 0.002": {"kind": "exponential", "weight": 0.002},
    "exponential 0.001": {"kind": "exponential", "weight": 0.001},
    "exponential 0.0005": {"kind": "exponential", "weight": 0.0005},
    "exponential 0.0002": {"kind": "exponential", "weight": 0.0002},
}
SHOWN = ["full", "window 1000", "window 5000", "exponential 0.001"]
ALGS = {"deterministic": "D-AIMD", "stochastic": "S-AIMD"}
COLOR = {"deterministic": "C0", "stochastic": "C1"}


def col(r: Any, name: str) -> np.ndarray:
    """A timeseries column, wide: (records, m) per resource, (records,) per step."""
    return np.asarray(r.series[name], dtype=float)


def final_distance(r: Any) -> float:
    """Mean over resources of the mean relative distance at the last recorded step."""
    return float(col(r, "mean_rel_distance")[-1].mean())


def quarter(seed: int, n: int = 60) -> list[int]:
    """The quarter of the agents that leave (or arrive late) for a seed."""
    return sorted(int(a) for a in np.random.default_rng(seed).choice(n, QUARTER, replace=False))


def recovery(r: Any, change: int, threshold: float = RECOVERED) -> int | None:
    """Steps from ``change`` to the first recorded step at which every resource's mean relative
    distance is within ``threshold`` (None: not within the run)."""
    return r.recovery_steps([change], threshold)[0]


def rng_(v: np.ndarray, pct: bool = True, digits: int = 1) -> str:
    v = np.asarray(v, dtype=float)
    f = (lambda x: f"{100 * x:.{digits}f}%") if pct else (lambda x: f"{x:.{digits}f}")
    lo, hi = f(v.min()), f(v.max())
    return lo if lo == hi else f"{lo}-{hi}"


# ---------------------------------------------------------------------------------------------
# 1. channel faults


def channel_study(seeds: list[int]) -> dict[str, Any]:
    out: dict[str, Any] = {"loss": {}, "delay": {}, "extra_delay": {}, "ge": {}, "events": {}, "bits_lost": {},
                           "sum_over": {}}
    for alg in ALGS:
        for key in out:
            out[key][alg] = []
    for seed in seeds:
        s = aimd.Scenario.paper(seed=seed)
        ref = aimd.optimum(s)
        kw = dict(steps=STEPS, seed=seed, record_every=STEPS // 10, optimum=ref)
        for alg in ALGS:
            row, ev, lost, over = [], [], [], []
            for p in LOSS:
                r = aimd.simulate(s, alg, channel={"loss": {"model": "independent", "p": p}}, **kw)
                row.append(final_distance(r))
                ev.append(r.events.astype(float))
                lost.append(r.bits_lost.astype(float))
                over.append(col(r, "sum_average")[-1] / r.capacities - 1)
            out["loss"][alg].append(row)
            out["events"][alg].append(ev)
            out["bits_lost"][alg].append(lost)
            out["sum_over"][alg].append(over)
            out["delay"][alg].append([final_distance(aimd.simulate(s, alg, delay=d, **kw)) for d in DELAY])
            out["extra_delay"][alg].append([
                final_distance(aimd.simulate(s, alg, channel={"extra_delay": {"model": "uniform", "max": d}}, **kw))
                for d in DELAY
            ])
            r = aimd.simulate(s, alg, channel={"loss": GE}, **kw)
            out["ge"][alg].append([final_distance(r), float((r.bits_lost / (r.events * s.n_agents)).mean())])
    return {k: {a: np.array(v) for a, v in d.items()} for k, d in out.items()}


def band(ax: Any, x: Any, v: np.ndarray, color: str, label: str, ls: str = "-") -> None:
    ax.plot(x, v.mean(axis=0), color=color, ls=ls, marker="o", ms=3, label=label)
    ax.fill_between(x, v.min(axis=0), v.max(axis=0), color=color, alpha=0.18, lw=0)


def loss_figure(c: dict[str, Any], seeds: list[int], path: pathlib.Path) -> None:
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for alg, name in ALGS.items():
        band(ax, 100 * np.array(LOSS), c["loss"][alg], COLOR[alg], f"{name}, independent loss (mean, min-max)")
        ge = c["ge"][alg][:, 0]
        ax.errorbar([100 * GE_MEAN + (0.6 if alg == "stochastic" else -0.6)], [ge.mean()],
                    yerr=[[ge.mean() - ge.min()], [ge.max() - ge.mean()]], color=COLOR[alg], marker="s", ms=6,
                    mfc="white", ls="none", capsize=3, label=f"{name}, Gilbert-Elliott, mean loss 20% (bursts of 5)")
    ax.set_yscale("log")
    ax.set_xlabel("loss rate: probability an agent misses an event bit [%]")
    ax.set_ylabel(f"mean relative distance to x* after {STEPS:,} steps")
    ax.set_title(f"Lossy channel, paper scenario, {len(seeds)} cost draws", fontsize="medium")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="x-small")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def delay_figure(c: dict[str, Any], seeds: list[int], path: pathlib.Path) -> None:
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for alg, name in ALGS.items():
        band(ax, DELAY, c["delay"][alg], COLOR[alg], f"{name}, common delay d")
        band(ax, DELAY, c["extra_delay"][alg], COLOR[alg], f"{name}, delay 1 + per-agent extra uniform on 0..d",
             ls="--")
    ax.set_xlabel("delay d [steps]")
    ax.set_ylabel(f"mean relative distance to x* after {STEPS:,} steps")
    ax.set_title(f"Late channel, paper scenario, {len(seeds)} cost draws", fontsize="medium")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="x-small")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------
# 2. agents that come and go


def change_run(seed: int, alg: str, kind: str, averaging: Any, ref: Any = None) -> Any:
    """``kind`` = "leave": the quarter leaves at CHANGE; "join": the quarter is absent from the
    start and arrives at once at CHANGE."""
    s = aimd.Scenario.paper(seed=seed)
    pop = [(CHANGE, a, kind) for a in quarter(seed, s.n_agents)]
    return aimd.simulate(s, alg, steps=CHANGE_RUN, seed=seed, record_every=EVERY, population=pop,
                         averaging=averaging, optimum=ref if ref is not None else True)


def population_study(seeds: list[int]) -> dict[str, Any]:
    rows: list[dict[str, Any]] = []
    curves: dict[tuple[str, str, str], list[np.ndarray]] = {}
    steps = None
    for seed in seeds:
        ref = aimd.optimum(aimd.Scenario.paper(seed=seed))
        for alg in ALGS:
            for kind in ("leave", "join"):
                for name, av in AVERAGING.items():
                    r = change_run(seed, alg, kind, av, ref)
                    worst = col(r, "mean_rel_distance").max(axis=1)
                    st = col(r, "step")
                    steps = st
                    rows.append({
                        "seed": seed, "algorithm": alg, "kind": kind, "averaging": name,
                        "before": float(worst[st == CHANGE - EVERY][0]),
                        "after_2000": float(worst[st == CHANGE + 2000][0]),
                        "end": float(worst[-1]),
                        "recovery": recovery(r, CHANGE),
                    })
                    if name in SHOWN:
                        curves.setdefault((alg, kind, name), []).append(worst)
    return {"rows": rows, "curves": {k: np.array(v) for k, v in curves.items()}, "steps": steps}


def recovery_figure(p: dict[str, Any], seeds: list[int], path: pathlib.Path) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(10.5, 7.0), sharex=True, sharey=True)
    st = p["steps"]
    colors = dict(zip(SHOWN, ["k", "C2", "C4", "C3"]))
    for i, alg in enumerate(ALGS):
        for j, kind in enumerate(("leave", "join")):
            ax = axes[i, j]
            for name in SHOWN:
                v = p["curves"][(alg, kind, name)]
                ax.plot(st, np.median(v, axis=0), color=colors[name], lw=1.0, label=name)
                ax.fill_between(st, v.min(axis=0), v.max(axis=0), color=colors[name], alpha=0.15, lw=0)
            ax.axvline(CHANGE, color="r", lw=0.6)
            ax.axhline(RECOVERED, color="0.4", ls=":", lw=0.8)
            ax.set_yscale("log")
            what = "15 of 60 leave" if kind == "leave" else "15 arrive (45 -> 60)"
            ax.set_title(f"{ALGS[alg]}: {what} at step {CHANGE:,}", fontsize="medium")
            ax.grid(alpha=0.3, which="both")
            if j == 0:
                ax.set_ylabel("worst resource: mean rel. distance to x*")
            if i == 1:
                ax.set_xlabel("step k")
    axes[0, 0].set_ylim(3e-3, 1.5)
    axes[0, 0].legend(fontsize="x-small", title=f"median, min-max of {len(seeds)} draws", title_fontsize="x-small")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------
# the page


def controller_takeaway(out: pathlib.Path) -> str | None:
    path = out / "controller.md"
    if not path.exists():
        return None
    for line in path.read_text().splitlines():
        if line.startswith("**Takeaway.**"):
            return line[len("**Takeaway.**"):].strip()
    return None


def write_page(out: pathlib.Path, seeds: list[int], c: dict[str, Any], p: dict[str, Any]) -> dict[str, Any]:
    D, S = "deterministic", "stochastic"
    li = {q: LOSS.index(q) for q in LOSS}
    loss = c["loss"]
    seeds_txt = ", ".join(map(str, seeds))
    ev = {a: c["events"][a].sum(axis=2) for a in ALGS}  # (seed, loss) events over resources
    ev_rel = {a: ev[a] / ev[a][:, [0]] for a in ALGS}
    lost_rate = {a: c["bits_lost"][a].sum(axis=2)[:, 1:] / (ev[a][:, 1:] * 60) for a in ALGS}
    over = {a: c["sum_over"][a].max(axis=2) for a in ALGS}  # worst resource, (seed, loss)
    ratio_ds = {k: c[k][D] / c[k][S] for k in ("delay", "extra_delay")}
    growth = {a: c["delay"][a][:, 10] / c["delay"][a][:, 1] for a in ALGS}
    ge_vs = {a: c["ge"][a][:, 0] / loss[a][:, li[GE_MEAN]] for a in ALGS}

    rows = p["rows"]

    def sel(alg: str, kind: str, name: str, key: str) -> list[Any]:
        return [r[key] for r in rows if r["algorithm"] == alg and r["kind"] == kind and r["averaging"] == name]

    def rec_txt(v: list[int | None]) -> str:
        got = [x for x in v if x is not None]
        if not got:
            return f"never (0 of {len(v)})"
        txt = f"{min(got):,}-{max(got):,}" if min(got) != max(got) else f"{got[0]:,}"
        return txt if len(got) == len(v) else f"{txt} ({len(got)} of {len(v)}; the others never)"

    lines = [
        "# Beyond the paper: a lossy, late channel and agents that come and go",
        "",
        "The paper assumes a perfect, instant broadcast and a fixed population. This page measures what",
        "happens without them, on the paper's scenario (60 tourist agents, [model.md](../model.md) section 5), for D-AIMD",
        f"and S-AIMD, over the cost draws (seeds) {seeds_txt} (S-AIMD's draws and the channel's draws",
        "use the same seed). The third part, a control unit that holds capacity, is",
        "[controller.md](controller.md); capacities that move (a 30% drop, a daily profile), how fast each",
        "averaging follows them, and whether the integral controller keeps S-AIMD ergodic are",
        "[capacity.md](capacity.md). The statements marked **Finding** are asserted, on shorter runs",
        "and several seeds, in `crates/aimd-py/tests/test_beyond_findings.py`.",
        "",
        "Regenerate this page, its figures and `numbers.json` (every number, per seed), the",
        "controller page and the capacity page, with one command (it makes its own `.venv-beyond`; about",
        "25 s for this page after the build, plus about a minute for the controller page,",
        "`--no-controller` skips that, and about a minute and a half for the capacity page, `--no-capacity`):",
        "",
        "    bash scripts/beyond.sh",
        "",
        "Distances are the mean relative distance `sum_i |xbar_ij - x*_ij| / sum_i x*_ij` against the",
        "optimum of the agents present (re-solved when the population changes): in part 1 the mean over",
        "the three resources, in part 2 the worst resource.",
        "",
        "## 1. A lossy, late channel",
        "",
        "![distance against loss rate](channel_loss.png)",
        "",
        f"**Takeaway.** Losing event bits degrades gracefully up to about 20% (D-AIMD's distance after {STEPS:,}",
        f"steps goes from {rng_(loss[D][:, 0])} at no loss to {rng_(loss[D][:, li[0.2]])} at 20%) and then",
        f"breaks down: at 40% it is {rng_(loss[D][:, li[0.4]])} and at 50% {rng_(loss[D][:, li[0.5]], digits=0)},",
        "for both algorithms alike.",
        "",
        "| loss rate | D-AIMD distance | S-AIMD distance | D-AIMD worst sum of averages / C - 1 | events sent (D-AIMD, vs no loss) | bits lost / (events x agents) |",
        "|---|---|---|---|---|---|",
    ]
    for q in LOSS:
        k = li[q]
        lr = rng_(lost_rate[D][:, k - 1]) if k else "0"
        lines.append(f"| {100 * q:.0f}% | {rng_(loss[D][:, k], digits=2)} | {rng_(loss[S][:, k], digits=2)} "
                     f"| {rng_(over[D][:, k])} | x{rng_(ev_rel[D][:, k], pct=False, digits=2)} | {lr} |")
    ge_d, ge_s = c["ge"][D], c["ge"][S]
    lines += [
        f"| GE, mean {100 * GE_MEAN:.0f}% | {rng_(ge_d[:, 0], digits=2)} | {rng_(ge_s[:, 0], digits=2)} | | | "
        f"{rng_(ge_d[:, 1])} |",
        "",
        "- **Finding (loss).** The distance to the optimum grows with the loss rate, slowly at first and then",
        f"  steeply: D-AIMD {rng_(loss[D][:, 0])} (no loss), {rng_(loss[D][:, li[0.1]])} (10%), {rng_(loss[D][:, li[0.2]])}"
        f" (20%), {rng_(loss[D][:, li[0.3]])} (30%), {rng_(loss[D][:, li[0.5]], digits=0)} (50%). The cause is that an agent",
        "  which misses a bit increases instead of backing off: the total demand, and with it the sums of",
        f"  averages, overshoot capacity more and more (worst resource {rng_(over[D][:, 0])} over at no loss,",
        f"  {rng_(over[D][:, li[0.2]])} at 20%, {rng_(over[D][:, li[0.5]], digits=0)} at 50%). Past 25-30% the",
        "  control unit is signalling on most steps and the agents' expected back-off per step no longer",
        "  balances their increase (CPU, with the mildest decrease `beta = 0.85`, gives way first), so no",
        "  threshold can hold capacity any more: the integral controller of part 3 cannot help there either.",
        f"- D-AIMD stays ahead of S-AIMD at low loss (no loss: {rng_(loss[D][:, 0])} against {rng_(loss[S][:, 0])}),",
        f"  but the gap closes as loss grows (20%: {rng_(loss[D][:, li[0.2]])} against {rng_(loss[S][:, li[0.2]])}; 50%:",
        f"  {rng_(loss[D][:, li[0.5]], digits=0)} against {rng_(loss[S][:, li[0.5]], digits=0)}): the lost bits, not the back-off rule, dominate.",
        f"- **Finding (bursts).** A bursty channel is worse than independent loss at the same mean rate: with",
        f"  Gilbert-Elliott loss of mean {100 * GE_MEAN:.0f}% (all bits lost in the bad state, bursts of 5 steps on",
        f"  average; measured loss {rng_(ge_d[:, 1])}) D-AIMD ends {rng_(ge_d[:, 0])} from the optimum, x{rng_(ge_vs[D], pct=False, digits=2)}",
        f"  the independent channel's distance on the same draw (S-AIMD x{rng_(ge_vs[S], pct=False, digits=2)}).",
        "- **Finding (communication).** The communication cost is still the bits the control unit sends, at most",
        "  one per resource per step, whatever the channel loses; but loss does not leave it unchanged: the",
        "  overshoot it causes makes the unit signal more often, "
        f"x{rng_(ev_rel[D][:, li[0.2]], pct=False, digits=2)} the events of a perfect channel at 20% loss and",
        f"  x{rng_(ev_rel[D][:, li[0.5]], pct=False, digits=2)} at 50% (about one bit per resource on every step, the ceiling).",
        "  The bits lost are reported separately (`bits_lost`, per resource, counted per agent): their",
        "  share of the bits delivered to agents is the loss rate (table above).",
        "",
        "![distance against delay](channel_delay.png)",
        "",
        f"**Takeaway.** Every step of feedback delay costs accuracy (D-AIMD: {rng_(c['delay'][D][:, 0])} at delay 0,",
        f"{rng_(c['delay'][D][:, 1])} at the paper's 1, {rng_(c['delay'][D][:, 10])} at 10) and delay erases D-AIMD's",
        f"lead: its distance is x{rng_(ratio_ds['delay'][:, 0], pct=False, digits=2)} S-AIMD's at delay 0 but",
        f"x{rng_(ratio_ds['delay'][:, 3], pct=False, digits=2)} at 3 and x{rng_(ratio_ds['delay'][:, 10], pct=False, digits=2)} at 10.",
        "",
        "| delay d | D-AIMD, common delay | S-AIMD, common delay | D / S | D-AIMD, 1 + extra on 0..d | S-AIMD, 1 + extra on 0..d |",
        "|---|---|---|---|---|---|",
    ]
    for d in DELAY:
        lines.append(f"| {d} | {rng_(c['delay'][D][:, d], digits=2)} | {rng_(c['delay'][S][:, d], digits=2)} "
                     f"| {rng_(ratio_ds['delay'][:, d], pct=False, digits=2)} "
                     f"| {rng_(c['extra_delay'][D][:, d], digits=2)} | {rng_(c['extra_delay'][S][:, d], digits=2)} |")
    lines += [
        "",
        "- **Finding (delay).** The distance grows about linearly with a common delay, for both algorithms",
        f"  (D-AIMD {rng_(c['delay'][D][:, 1])} at 1, {rng_(c['delay'][D][:, 5])} at 5, {rng_(c['delay'][D][:, 10])} at 10;",
        f"  S-AIMD {rng_(c['delay'][S][:, 1])}, {rng_(c['delay'][S][:, 5])}, {rng_(c['delay'][S][:, 10])}): during the delay",
        "  every agent keeps increasing, so the demand overshoots capacity by about `d` increments before",
        "  the back-off arrives, and the averages with it. The step from delay 0 to 1 is the smallest and,",
        "  for S-AIMD, within its draw-to-draw noise on shorter runs: at 5,000 steps (the test's length) seed 2",
        "  ends 3.318% from the optimum at delay 0 and 3.316% at delay 1, so the test asserts that order for",
        "  D-AIMD only (S-AIMD: delay 0 no more than 1% worse than delay 1).",
        "- **Finding (delay hurts D-AIMD more).** Delay costs D-AIMD more than S-AIMD, relative to where each",
        f"  starts: from delay 1 to 10 D-AIMD's distance grows x{rng_(growth[D], pct=False)}, S-AIMD's",
        f"  x{rng_(growth[S], pct=False)}. D-AIMD's advantage, largest with instant feedback, is gone from a",
        "  delay of about 3 steps on, after which the two are equally far from the optimum (the overshoot of",
        "  the sums dominates both).",
        "- Heterogeneous timing (each agent's extra delay drawn once, uniform on `0..d`, on top of the paper's",
        "  delay 1) costs less than a common delay of the same mean: D-AIMD ends",
        f"  {rng_(c['extra_delay'][D][:, 10])} from the optimum with extras on 0..10 (mean total delay 6) against",
        f"  {rng_(c['delay'][D][:, 6])} with a common delay 6 and {rng_(c['delay'][D][:, 3])} with a common delay 3: the",
        "  agents that hear early hold the overshoot down for all.",
        "",
        "## 2. Agents that come and go: averages that forget",
        "",
        "![recovery after agents leave or arrive](recovery.png)",
        "",
    ]
    fl = sel(D, "leave", "full", "end")
    wl = sel(D, "leave", "window 1000", "end")
    lines += [
        f"At step {CHANGE:,} of {CHANGE_RUN:,}, a quarter of the agents (15 of 60, drawn per seed) leave, or, in the",
        "second experiment, arrive at once (absent from the start, so 45 agents run until then). The",
        "distance is against the optimum of the agents present, which the change moves; a run is",
        f"*recovered* at the first recorded step (every {EVERY}) at which every resource's distance is within",
        f"{100 * RECOVERED:.0f}% (the rule of `aimd_core::recovery_steps`).",
        "",
        f"**Takeaway.** With the paper's full-history averages D-AIMD never gets back within {100 * RECOVERED:.0f}% in the",
        f"{CHANGE_RUN - CHANGE:,} steps after a quarter of the agents leave (still {rng_(fl)} at the end), while a sliding",
        f"window of 1,000 steps is back within {rec_txt(sel(D, 'leave', 'window 1000', 'recovery'))} steps and ends at {rng_(wl)}.",
        "",
        f"| algorithm | change | averaging | before the change | {2000:,} steps after | recovery within {100 * RECOVERED:.0f}% (steps) | at step {CHANGE_RUN:,} |",
        "|---|---|---|---|---|---|---|",
    ]
    for alg in ALGS:
        for kind in ("leave", "join"):
            for name in AVERAGING:
                lines.append(
                    f"| {ALGS[alg]} | {'15 leave' if kind == 'leave' else '15 arrive'} | {name} "
                    f"| {rng_(sel(alg, kind, name, 'before'))} | {rng_(sel(alg, kind, name, 'after_2000'))} "
                    f"| {rec_txt(sel(alg, kind, name, 'recovery'))} | {rng_(sel(alg, kind, name, 'end'))} |")
    fj = sel(D, "join", "full", "end")
    lines += [
        "",
        "(The exponential average is `xbar += max(w, 1/(age+2)) (x - xbar)`, so it starts as a full mean",
        "and then remembers about `1/w` steps: weight 0.001 is comparable to a window of 1,000 steps.)",
        "",
        "- **Finding (stale averages).** Without forgetting, the agents that lived through a change carry",
        "  averages of the old allocation, and since D-AIMD's back-off `lambda = Gamma grad f(xbar) / xbar`",
        "  is computed from them, their demand is steered wrongly too: the full-history runs never recover",
        f"  within {100 * RECOVERED:.0f}% in {CHANGE_RUN - CHANGE:,} steps after 15 leave (D-AIMD {rng_(fl)} at the end) nor after 15",
        f"  arrive ({rng_(fj)}; the newcomers average over their own life, the 45 incumbents over the old share).",
        f"- **Finding (forgetting recovers).** D-AIMD with a window of 500-1,000 steps or weight 0.002 recovers",
        f"  within {rec_txt(sel(D, 'leave', 'window 500', 'recovery') + sel(D, 'leave', 'window 1000', 'recovery') + sel(D, 'leave', 'exponential 0.002', 'recovery'))}"
        " steps after agents leave, and within",
        f"  {rec_txt(sel(D, 'join', 'window 500', 'recovery') + sel(D, 'join', 'window 1000', 'recovery') + sel(D, 'join', 'exponential 0.002', 'recovery'))}"
        " after agents arrive; before the change it is as close to the",
        f"  optimum as with the full history ({rng_(sel(D, 'leave', 'window 1000', 'before'))} against {rng_(sel(D, 'leave', 'full', 'before'))}). Longer",
        "  memories recover proportionally later (window 5,000, weight 0.0002).",
        "- **Finding (S-AIMD needs long memories).** S-AIMD's random back-offs make each agent's demand",
        "  wander on long time scales, so a short window is a noisy average: with a window of 500 steps",
        f"  S-AIMD sits at {rng_(sel(S, 'leave', 'window 500', 'before'))} before the change (D-AIMD {rng_(sel(D, 'leave', 'window 500', 'before'))}) and",
        f"  at {rng_(sel(S, 'leave', 'window 500', 'end'))} at the end, never within {100 * RECOVERED:.0f}%. A memory long enough for",
        f"  S-AIMD (window 5,000: {rng_(sel(S, 'leave', 'window 5000', 'end'))} at the end) recovers in",
        f"  {rec_txt(sel(S, 'leave', 'window 5000', 'recovery'))} steps after agents leave, against",
        f"  {rec_txt(sel(S, 'leave', 'full', 'recovery'))} for the full history. There is no one setting that suits",
        "  both algorithms; for D-AIMD a window of about 1,000 steps is a good default on this scenario.",
        "",
        "## 3. A control unit that holds capacity",
        "",
    ]
    take = controller_takeaway(out)
    if take is not None:
        lines += [
            "![the integral controller against fixed thresholds](controller.png)",
            "",
            f"**Takeaway** (from [controller.md](controller.md)). {take}",
            "",
            "The controller, its gain and bounds, and the tables are in [controller.md](controller.md)",
            "(regenerated by `scripts/beyond_controller.py`, which `scripts/beyond.sh` also runs).",
        ]
    else:
        lines += ["See [controller.md](controller.md) (regenerated by `scripts/beyond_controller.py`)."]
    lines += [""]
    (out / "README.md").write_text("\n".join(lines))
    return {
        "seeds": seeds,
        "loss_rates": LOSS,
        "delays": DELAY,
        "distance_vs_loss": {a: loss[a].tolist() for a in ALGS},
        "distance_vs_delay": {a: c["delay"][a].tolist() for a in ALGS},
        "distance_vs_extra_delay": {a: c["extra_delay"][a].tolist() for a in ALGS},
        "gilbert_elliott": {a: c["ge"][a].tolist() for a in ALGS},
        "events_vs_loss": {a: ev[a].tolist() for a in ALGS},
        "population": rows,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "docs" / "beyond"))
    ap.add_argument("--seeds", default="1,2,3,4,5,6,7,8")
    a = ap.parse_args()
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = [int(x) for x in a.seeds.split(",")]
    c = channel_study(seeds)
    loss_figure(c, seeds, out / "channel_loss.png")
    delay_figure(c, seeds, out / "channel_delay.png")
    p = population_study(seeds)
    recovery_figure(p, seeds, out / "recovery.png")
    numbers = write_page(out, seeds, c, p)
    (out / "numbers.json").write_text(json.dumps(numbers, indent=1) + "\n")
    print(f"wrote {out / 'README.md'} and its figures")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
