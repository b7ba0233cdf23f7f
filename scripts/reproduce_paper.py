#!/usr/bin/env python3
"""Reproduce the paper (Alam, Shorten, Wirth, Yu, Allerton 2018) end to end.

Runs ``scenarios/paper.toml`` through the Python module ``aimd`` and writes ``docs/paper/``:
the figures of every figure type of the paper (docs/model.md section 5), ``table1.md`` (events and
wall time, the paper's numbers beside ours), ``results.json`` (every number quoted) and
``README.md`` (the figures and each claim of the paper with our number and a verdict, the
threshold ``gamma < 1`` and agents leaving halfway).

Usually run through ``bash scripts/reproduce-paper.sh``, which makes the environment.
"""

from __future__ import annotations

import argparse
import datetime
import inspect
import json
import os
import platform
import sys
from pathlib import Path
from typing import Any, Callable

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import aimd  # noqa: E402
import aimd.plot  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DPI = 110
UNITS = aimd.plot.UNITS  # the paper's units, as the plots label them
TABLE_STEPS = (500, 1_000, 3_000, 5_000, 10_000, 30_000)
GAMMAS = (1.0, 0.99, 0.98, 0.97, 0.95)
# The paper's Table 1: steps -> (S-AIMD events, D-AIMD events, S-AIMD seconds, D-AIMD seconds).
PAPER_TABLE1: dict[int, tuple[Any, Any, Any, Any]] = {
    500: ((184, 187, 137), (266, 350, 318), 0.666, 0.344),
    1_000: ((381, 388, 283), (498, 719, 631), 1.437, 0.681),
    3_000: ((1185, 1199, 835), (1569, 2151, 1908), 6.656, 3.984),
    5_000: ((1918, 1974, 1413), (2439, 3563, 3288), 16.05, 10.64),
    10_000: ((3889, 3950, 2800), (5446, 6880, 6151), 65.53, 50.62),
    30_000: ((11515, 11851, 8357), None, 989.6, None),
}
# The hold-out cost draws (scripts/holdout.py): the claims' rules and the CI assertions are
# checked again on them; nothing on the page was chosen on them.
HOLD_OUT_KEY = 1704
CONSENSUS = 0.1  # "consensus reached": relative spread (max - min) / mean below this on every resource


# --------------------------------------------------------------------------------------------
# helpers


def column(r: Any, name: str) -> np.ndarray:
    """A timeseries column, wide: (records, m) per resource, (records,) per step."""
    return np.asarray(r.series[name], dtype=float)


def steps_of(r: Any) -> np.ndarray:
    return r.series["step"]


def at(r: Any, name: str, k: int) -> np.ndarray:
    rows = np.nonzero(steps_of(r) == k)[0]
    if rows.size != 1:
        raise ValueError(f"step {k} was not recorded")
    return column(r, name)[rows[0]]


def first_step_below(r: Any, name: str, level: float) -> int | None:
    """First recorded step from which the column stays below ``level`` on every resource."""
    v = column(r, name).max(axis=1)
    k = steps_of(r)
    above = np.nonzero(~(v < level))[0]
    if above.size == 0:
        return int(k[0])
    if above[-1] == len(v) - 1:
        return None
    return int(k[above[-1] + 1])


def with_threshold(s: Any, gamma: float) -> Any:
    return aimd.Scenario([r.replace(threshold=gamma) for r in s.resources], s.agents)


def with_capacities(s: Any, capacities: np.ndarray) -> Any:
    return aimd.Scenario([r.replace(capacity=float(c)) for r, c in zip(s.resources, capacities)], s.agents)


def shape_distance(s: Any, r: Any) -> tuple[np.ndarray, float]:
    """Distance of the final averages to the optimum *for capacities equal to the final sums of
    the averages* (what is left once the overshoot of the capacities is taken out), per resource
    ``sum_i |xbar_ij - x'_ij| / sum_i xbar_ij``, and the cost ratio against that optimum."""
    sums = r.average.sum(axis=0)
    opt = aimd.optimum(with_capacities(s, sums))
    dist = np.abs(r.average - opt.x).sum(axis=0) / sums
    ratio = float(s.agents.cost(r.average).sum() / opt.objective)
    return dist, ratio


def fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, (list, tuple, np.ndarray)):
        return ", ".join(fmt(x, digits) for x in v)
    if isinstance(v, (int, np.integer)):
        return f"{int(v):,}"
    return f"{float(v):.{digits}g}"


def pct(v: Any, digits: int = 2) -> str:
    if isinstance(v, (list, tuple, np.ndarray)):
        return ", ".join(pct(x, digits) for x in v)
    return f"{100 * float(v):.{digits}f}%"


def rng(values: Any, f: Callable[[Any], str] = fmt) -> str:
    a = np.asarray(values, dtype=float)
    return f"{f(a.min())} to {f(a.max())}"


def tolist(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): tolist(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [tolist(v) for v in x]
    if isinstance(x, np.ndarray):
        return tolist(x.tolist())
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        if not np.isfinite(x):
            raise ValueError("a non-finite number in the results")
        return float(x)
    return x


def machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = ""
    try:
        kb = int(Path("/proc/meminfo").read_text().split()[1])
        mem = f", {kb / 2**20:.0f} GiB"
    except (OSError, ValueError, IndexError):
        pass
    return f"{model}, {os.cpu_count()} cores{mem}, {platform.system()} {platform.release()}, Python {platform.python_version()}"


class Figures:
    def __init__(self, out: Path) -> None:
        self.out = out
        self.made: list[str] = []

    def save(self, fig: Any, name: str) -> str:
        path = self.out / name
        fig.savefig(path, dpi=DPI)
        plt.close(fig)  # aimd.plot's figures are pyplot's: free each once saved
        self.made.append(name)
        return name


# --------------------------------------------------------------------------------------------
# the paper's run: figures


def main_run(s: Any, fig: Figures) -> dict[str, Any]:
    d = aimd.simulate(s, run="d-aimd", record_every=1)
    st = aimd.simulate(s, run="s-aimd", record_every=1, optimum=d.reference)
    names = list(d.resources)
    trace = s.runs["d-aimd"].trace
    agent = trace[0] if trace else 42
    out: dict[str, Any] = {"d": d, "st": st, "agent": agent}

    f = aimd.plot.derivative_profiles(d)
    fig.save(f, "fig1a_derivatives_d-aimd.png")

    # Average allocations of all agents over time: one D-AIMD run tracing every agent.
    every = aimd.simulate(s, "deterministic", steps=d.steps, record_every=d.steps, trace=list(range(s.n_agents)))
    f = all_averages(every)
    fig.save(f, "fig1b_average_allocations.png")
    f = aimd.plot.average_allocations(aimd.simulate(s, run="d-aimd", trace=[]))
    fig.save(f, "fig1b_final_averages.png")

    f = aimd.plot.distance_to_optimum(d)
    fig.save(f, "fig1c_distance_to_optimum.png")

    f = aimd.plot.cost_ratio(d, st)
    fig.save(f, "fig2a_cost_ratio.png")
    for r, tag in ((d, "d-aimd"), (st, "s-aimd")):
        f = aimd.plot.total_demand(r, last=50)
        fig.save(f, f"fig2b_total_demand_{tag}.png")
        f = aimd.plot.sum_of_averages(r)
        fig.save(f, f"fig2c_sum_of_averages_{tag}.png")

    f = aimd.plot.compare_derivatives(d, st)
    fig.save(f, "fig3_derivatives_d_vs_s.png")
    f = aimd.plot.compare_resources(d, st)
    fig.save(f, "fig4_distance_d_vs_s.png")
    f = aimd.plot.compare_agent(d, st, agent=agent)
    fig.save(f, f"fig4_agent{agent}_d_vs_s.png")
    f = aimd.plot.average_difference(d, st)
    fig.save(f, "fig5a_average_difference.png")
    f = aimd.plot.difference_histogram(d, st)
    fig.save(f, "fig5b_difference_histogram.png")
    f = aimd.plot.social_cost(d, st)
    fig.save(f, "fig5c_social_cost.png")

    diff = np.abs(d.average - st.average)
    out["numbers"] = {
        "events_d": d.events,
        "events_s": st.events,
        "cost_ratio_d": float(at(d, "cost_ratio", d.steps)),
        "cost_ratio_s": float(at(st, "cost_ratio", st.steps)[0]),
        "diff_median": float(np.median(diff)),
        "diff_p90": float(np.quantile(diff, 0.9)),
        "diff_max": float(diff.max()),
        "diff_frac_below_1e-2": float((diff < 1e-2).mean()),
        "agent": agent,
        "agent_d": d.average[agent],
        "agent_s": st.average[agent],
        "agent_opt": d.optimum[agent],
        "prices": d.prices,
        "optimum_cost": d.optimum_cost,
    }
    return out


def all_averages(r: Any) -> Any:
    fig, axes = aimd.plot._figure(len(r.resources))
    for j, ax in enumerate(axes):
        for a, t in r.traces.items():
            ax.plot(np.arange(t.average.shape[0]), t.average[:, j], color="C0", lw=0.5, alpha=0.6)
        ax.plot(
            np.full(r.n_agents, r.steps * 1.5),
            r.optimum[:, j],
            "k_",
            ms=8,
            label=r"$x^*_{ij}$ (centralized optimum)",
        )
        ax.plot([], [], color="C0", lw=0.8, label=f"D-AIMD, all {r.n_agents} agents")
        ax.set_xscale("log")
        ax.set_title(f"{r.resources[j]}: average allocations")
        ax.set_xlabel("step k (log scale)")
        ax.set_ylabel(rf"$\bar x_{{ij}}(k)$ [{UNITS.get(r.resources[j], 'units')}]")
        ax.legend(fontsize="small")
    return fig


# --------------------------------------------------------------------------------------------
# several seeds: the claims


def seed_study(seeds: list[int], steps: int) -> list[dict[str, Any]]:
    rows = []
    for seed in seeds:
        s = aimd.Scenario.paper(seed=seed)
        ref = aimd.optimum(s)
        d = aimd.simulate(s, "deterministic", steps=steps, record_every=100, optimum=ref)
        st = aimd.simulate(s, "stochastic", steps=steps, seed=seed, record_every=100, optimum=ref)
        row: dict[str, Any] = {"seed": seed}
        for tag, r in (("d", d), ("s", st)):
            row[f"spread_{tag}"] = {k: at(r, "grad_spread", k) for k in (500, 1_000, 5_000, 10_000, steps)}
            row[f"dist_{tag}"] = {k: at(r, "mean_rel_distance", k) for k in (500, 1_000, 5_000, 10_000, steps)}
            row[f"cost_ratio_{tag}"] = {k: float(at(r, "cost_ratio", k)) for k in (1_000, 5_000, 10_000, steps)}
            row[f"sum_over_{tag}"] = r.average.sum(axis=0) / s.capacities - 1
            row[f"shape_{tag}"], row[f"shape_ratio_{tag}"] = shape_distance(s, r)
            row[f"events_{tag}"] = r.events
            k = first_step_below(r, "grad_spread", CONSENSUS)
            row[f"consensus_step_{tag}"] = k
            row[f"consensus_events_{tag}"] = None if k is None else at(r, "events", k).astype(int)
            row[f"clamped_{tag}"] = r.lambda_clamped
        diff = np.abs(d.average - st.average)
        row["diff_median"] = float(np.median(diff))
        row["diff_p90"] = float(np.quantile(diff, 0.9))
        row["diff_max"] = float(diff.max())
        row["cost_gap"] = abs(row["cost_ratio_d"][steps] / row["cost_ratio_s"][steps] - 1)
        rows.append(row)
    return rows


# --------------------------------------------------------------------------------------------
# Table 1


def table1(s: Any, repeats: int) -> list[dict[str, Any]]:
    out = []
    ref = aimd.optimum(s)
    for k in TABLE_STEPS:
        row: dict[str, Any] = {"steps": k}
        # The event-rate law (docs/events.md): the same rate for D-AIMD and S-AIMD.
        for tag, run in (("d", "d-aimd"), ("s", "s-aimd")):
            row[f"predicted_{tag}"] = aimd.predict_events(s, run=run, steps=k, optimum=ref).events
        for tag, run in (("d", "d-aimd"), ("s", "s-aimd")):
            times = []
            for _ in range(repeats):
                r = aimd.simulate(s, run=run, steps=k, record_every=k, trace=[], optimum=False)
                times.append(r.wall_seconds)
            row[f"events_{tag}"] = r.events
            # The fastest repetition: on a shared machine, load only ever adds time.
            row[f"seconds_{tag}"] = min(times)
        out.append(row)
    return out


def law_study(s: Any, t1: list[dict[str, Any]], draws: int = 200) -> dict[str, Any]:
    """Claim 9 and the event-rate law: how well the law predicts the counts, the rates it
    allows over ``draws`` cost draws, and the parameters the paper's S-AIMD column would need
    (fitted to its 10,000-step row), checked by running S-AIMD with them."""
    ref = aimd.optimum(s)
    res = s.resources
    alpha = np.array([r.alpha for r in res])
    beta = np.array([r.beta for r in res])
    gamma = np.array([r.gamma_norm for r in res])
    p = aimd.predict_events(s, run="s-aimd", optimum=ref)
    k0 = np.asarray(p.first_event, dtype=float)

    def rel(pred: Any, got: Any) -> float:
        return float(np.max(np.abs(np.asarray(pred, dtype=float) / np.asarray(got, dtype=float) - 1)))

    long_rows = [r for r in t1 if r["steps"] >= 1_000]
    err_d = max(rel(r["predicted_d"], r["events_d"]) for r in long_rows)
    err_s = max(rel(r["predicted_s"], r["events_s"]) for r in long_rows)
    err_paper_d = max(rel(r["predicted_d"], PAPER_TABLE1[r["steps"]][1]) for r in long_rows
                      if PAPER_TABLE1[r["steps"]][1] is not None)
    # The rates the law allows with the stated alpha, beta, Gamma: they depend on the costs
    # only through the prices mu_j, so a cost draw is all an S-AIMD of the paper could differ in.
    rates = np.array([
        aimd.predict_events(q, "stochastic", optimum=aimd.optimum(q)).rate
        for q in (aimd.Scenario.paper(seed=seed) for seed in range(1, draws + 1))
    ])
    # The paper's S-AIMD rates (its 10,000-step row, counted from the first event) and the
    # alpha_j or Gamma_j that give them under the law: alpha = r (1 - beta) Gamma mu / (1 - r).
    k = 10_000
    paper_rate = np.asarray(PAPER_TABLE1[k][0], dtype=float) / (k - k0)
    mu = np.asarray(ref.prices)
    alpha_fit = paper_rate * (1 - beta) * gamma * mu / (1 - paper_rate)
    gamma_fit = alpha * (1 - paper_rate) / (paper_rate * (1 - beta) * mu)

    def saimd_with(values: Any, field: str) -> list[Any]:
        changed = [
            aimd.Resource(r.name, r.capacity, float(v) if field == "alpha" else r.alpha, r.beta,
                          float(v) if field == "gamma_norm" else r.gamma_norm, threshold=r.threshold)
            for r, v in zip(res, values)
        ]
        q = aimd.Scenario(changed, s.agents)
        return [aimd.simulate(q, "stochastic", steps=steps, seed=1, delay=1, record_every=steps, optimum=False).events
                for steps in TABLE_STEPS]

    return {
        "rate": p.rate,
        "prices": mu,
        "err_d": err_d,
        "err_s": err_s,
        "err_paper_d": err_paper_d,
        "draws": draws,
        "rate_min": rates.min(axis=0),
        "rate_max": rates.max(axis=0),
        "paper_rate_s": paper_rate,
        "alpha_fit": alpha_fit,
        "gamma_fit": gamma_fit,
        "events_alpha_fit": saimd_with(alpha_fit, "alpha"),
        "events_gamma_fit": saimd_with(gamma_fit, "gamma_norm"),
    }


def table1_md(rows: list[dict[str, Any]], repeats: int, law: dict[str, Any]) -> str:
    lines = [
        "# Table 1: capacity events and wall time",
        "",
        "Regenerated by `bash scripts/reproduce-paper.sh` (`scripts/reproduce_paper.py`) from",
        "`scenarios/paper.toml` (60 tourist agents, cost seed 1, S-AIMD seed 1, feedback delay 1).",
        "Each row is a separate run of that many steps from `x(0) = 0`; events are the 1-bits the",
        "control unit sent per resource (RAM, CPU, disk), `S_j(1) + ... + S_j(K)` ([model.md](../model.md) section 2.2).",
        f"Our seconds are the engine's `wall_seconds` (steps only; no optimum, one record), fastest of {repeats}",
        "runs, on " + machine() + " (a machine shared with other jobs).",
        "The paper's: MATLAB-era code on an Intel Core i5-6500, 3.2 GHz, 8 GB. The paper has no D-AIMD",
        "row at 30,000 steps.",
        "",
        "The column \"law\" is the event-rate law's prediction for both algorithms ([events.md](../events.md)),",
        "from the prices alone, nothing run.",
        "",
        "| steps | S-AIMD events, paper | S-AIMD events, ours | D-AIMD events, paper | D-AIMD events, ours "
        "| law (D- and S-AIMD) | S-AIMD s, paper | S-AIMD s, ours | D-AIMD s, paper | D-AIMD s, ours |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        ps, pd, pts, ptd = PAPER_TABLE1[row["steps"]]
        assert np.array_equal(row["predicted_d"], row["predicted_s"]), "the law is the same for D- and S-AIMD"
        lines.append(
            f"| {row['steps']:,} | {fmt(ps)} | {fmt(row['events_s'])} | {fmt(pd)} | {fmt(row['events_d'])} "
            f"| {fmt(np.round(row['predicted_d']).astype(int))} "
            f"| {fmt(pts, 4)} | {row['seconds_s']:.2e} | {fmt(ptd, 4)} | {row['seconds_d']:.2e} |"
        )
    last = rows[-1]
    ratio_s = PAPER_TABLE1[30_000][2] / last["seconds_s"]
    ten = next(r for r in rows if r["steps"] == 10_000)
    ratio_d = PAPER_TABLE1[10_000][3] / ten["seconds_d"]
    per_step = [float(np.sum(r["events_s"]) / np.sum(r["events_d"])) for r in rows]
    s_over_d = last["seconds_s"] / last["seconds_d"]
    if s_over_d > 1.05:
        speed = [
            f"  D-AIMD is faster than S-AIMD per step here as in the paper (S-AIMD takes {s_over_d:.2f}x D-AIMD's",
            "  time at 30,000 steps: it draws a uniform per agent and resource on every decrease).",
        ]
    else:
        speed = [
            f"  D-AIMD is not faster than S-AIMD here (S-AIMD takes {s_over_d:.2f}x D-AIMD's time at 30,000",
            "  steps): S-AIMD's counter-based draws (SplitMix64, docs/model.md) cost about what D-AIMD's",
            "  interpolation does, so the paper's difference, a property of its implementation, does not carry over.",
        ]
    lines += [
        "",
        f"- Speed: S-AIMD's 30,000 steps take {last['seconds_s']:.3g} s here against the paper's 989.6 s "
        f"({ratio_s:,.0f}x); D-AIMD's 10,000 steps {ten['seconds_d']:.3g} s against 50.62 s ({ratio_d:,.0f}x).",
        *speed,
        "- Events: D-AIMD's counts are close to the paper's (the paper's cost draw is not known, so only",
        "  close, not equal). Our S-AIMD sends about as many events as D-AIMD (S/D ratio of the totals "
        f"{min(per_step):.3f} to {max(per_step):.3f} over the rows), where the paper's sends about a",
        "  third fewer (0.69 at 500 steps, 0.65 at 10,000). See README.md, claim 9.",
        *law_md(law),
        "",
    ]
    return "\n".join(lines)


def law_md(law: dict[str, Any]) -> list[str]:
    """The event-rate law against the paper's S-AIMD column (table1.md)."""
    f3 = lambda v: ", ".join(f"{x:.3f}" for x in v)  # noqa: E731
    f4 = lambda v: ", ".join(f"{x:.4f}" for x in v)  # noqa: E731
    ten = TABLE_STEPS.index(10_000)
    return [
        "- The law: over a long run each agent's increases balance its decreases, and with averages",
        "  near `x*` the expected decrease per event is `(1 - beta_j) Gamma_j mu_j` for every agent and",
        "  for both algorithms, so `r_j = alpha_j / (alpha_j + (1 - beta_j) Gamma_j mu_j)` per step:",
        f"  {f3(law['rate'])} with the prices {f3(law['prices'])}. From 1,000 steps on it is within",
        f"  {100 * law['err_d']:.1f}% of our D-AIMD counts, {100 * law['err_s']:.1f}% of our S-AIMD counts and "
        f"{100 * law['err_paper_d']:.1f}% of the paper's D-AIMD counts.",
        "- Under the stated `alpha, beta, Gamma` the law leaves no room for fewer S-AIMD events: the rate depends on",
        "  the costs only through `mu_j`, and over the cost draws 1-"
        f"{law['draws']} the law's rates lie in {f3(law['rate_min'])}",
        f"  to {f3(law['rate_max'])}; the paper's S-AIMD rates (its 10,000-step row, counted from the first",
        f"  event) are {f3(law['paper_rate_s'])}, below every draw's.",
        "- What the paper's S-AIMD column needs instead: under the law, its 10,000-step row is",
        f"  `alpha = ({f4(law['alpha_fit'])})` with the stated `Gamma = 1/90`, or",
        f"  `Gamma = ({f4(law['gamma_fit'])})` (1/{', 1/'.join(f'{1 / g:.0f}' for g in law['gamma_fit'])}) with the "
        "stated `alpha`; neither is",
        "  stated in the paper. Running our S-AIMD with them (seed 1) gives "
        f"{fmt(law['events_alpha_fit'][ten])} and {fmt(law['events_gamma_fit'][ten])} events",
        "  in 10,000 steps against the paper's "
        f"{fmt(PAPER_TABLE1[10_000][0])}; at 30,000 steps {fmt(law['events_alpha_fit'][-1])} and "
        f"{fmt(law['events_gamma_fit'][-1])} against {fmt(PAPER_TABLE1[30_000][0])}.",
    ]


# --------------------------------------------------------------------------------------------
# threshold gamma < 1


def gamma_study(seeds: list[int], steps: int, window: int) -> dict[str, Any]:
    out: dict[str, Any] = {"gammas": list(GAMMAS), "seeds": seeds, "steps": steps, "window": window, "rows": []}
    example = None
    for seed in seeds:
        s = aimd.Scenario.paper(seed=seed)
        ref = aimd.optimum(s)
        for g in GAMMAS:
            for alg in ("deterministic", "stochastic"):
                r = aimd.simulate(with_threshold(s, g), alg, steps=steps, seed=seed, record_every=1, optimum=ref)
                tot = column(r, "total_demand")[-window:] / s.capacities
                row = {
                    "seed": seed,
                    "gamma": g,
                    "algorithm": alg,
                    "sum_over": r.average.sum(axis=0) / s.capacities - 1,
                    "frac_above": (tot > 1).mean(axis=0),
                    "mean_excess": np.maximum(tot - 1, 0).mean(axis=0),
                    "peak_excess": np.maximum(tot - 1, 0).max(axis=0),
                    "dist": at(r, "mean_rel_distance", steps),
                    "cost_ratio": float(at(r, "cost_ratio", steps)),
                    "shape": shape_distance(s, r)[0],
                }
                out["rows"].append(row)
                if seed == seeds[0] and alg == "deterministic" and g == 0.97:
                    example = r
    out["example"] = example
    return out


def gamma_summary(g: dict[str, Any], alg: str) -> list[dict[str, Any]]:
    res = []
    for gamma in g["gammas"]:
        rows = [r for r in g["rows"] if r["gamma"] == gamma and r["algorithm"] == alg]
        agg = {"gamma": gamma}
        for key in ("sum_over", "frac_above", "mean_excess", "peak_excess", "dist", "shape"):
            agg[key] = np.mean([r[key] for r in rows], axis=0)
            agg[key + "_range"] = (np.min([r[key] for r in rows]), np.max([r[key] for r in rows]))
        agg["cost_ratio"] = float(np.mean([r["cost_ratio"] for r in rows]))
        agg["cost_ratio_range"] = (min(r["cost_ratio"] for r in rows), max(r["cost_ratio"] for r in rows))
        res.append(agg)
    return res


def gamma_figure(g: dict[str, Any], names: list[str]) -> Any:
    fig, axes = aimd.plot._figure(3, width=4.2)
    summ = {alg: gamma_summary(g, alg) for alg in ("deterministic", "stochastic")}
    for alg, color, label in (("deterministic", "C0", "D-AIMD"), ("stochastic", "C1", "S-AIMD")):
        x = [a["gamma"] for a in summ[alg]]
        axes[0].plot(x, [100 * a["sum_over"].mean() for a in summ[alg]], "o-", color=color, label=label)
        axes[1].plot(x, [100 * a["frac_above"].mean() for a in summ[alg]], "o-", color=color, label=label)
        axes[2].plot(x, [100 * a["dist"].mean() for a in summ[alg]], "o-", color=color, label=f"{label}: to $x^*$")
        axes[2].plot(
            x,
            [100 * a["shape"].mean() for a in summ[alg]],
            "s:",
            color=color,
            label=f"{label}: to the optimum at the used capacity",
        )
    axes[0].axhline(0, color="k", ls="--", lw=0.8)
    axes[0].set_title("sum of averages vs capacity (mean over resources)")
    axes[0].set_ylabel(r"$\sum_i \bar x_{ij}(K) / C_j - 1$ [%]")
    axes[1].set_title(f"steps above capacity (last {g['window']:,})")
    axes[1].set_ylabel(r"steps with $\sum_i x_{ij}(k) > C_j$ [%]")
    axes[2].set_title("distance of the averages")
    axes[2].set_ylabel(r"$\sum_i |\bar x_{ij} - x^*_{ij}| / \sum_i x^*_{ij}$ [%]")
    for ax in axes:
        ax.set_xlabel(r"threshold $\gamma$ (events when $\sum_i x_{ij} > \gamma C_j$)")
        ax.invert_xaxis()
        ax.legend(fontsize="small")
    return fig


# --------------------------------------------------------------------------------------------
# agents leaving halfway


def population_supported() -> bool:
    try:
        return "population" in inspect.signature(aimd.simulate).parameters
    except (TypeError, ValueError):
        return "population=" in (aimd.simulate.__doc__ or "") or "population" in (
            getattr(aimd.simulate, "__text_signature__", "") or ""
        )


# --------------------------------------------------------------------------------------------
# the report


def verdict(ok: bool, differs: bool) -> str:
    if not ok:
        return "**not reproduced**"
    return "**reproduced with a difference**" if differs else "**reproduced**"


def claim9_row(t1: list[dict[str, Any]], law: dict[str, Any], cev_d: list[int], K: int) -> str:
    """Claim 9's row: the event counts, explained by the event-rate law (docs/events.md)."""
    t_last = t1[-1]
    ratio = float(np.sum(t_last["events_s"]) / np.sum(t_last["events_d"]))
    f3 = lambda v: ", ".join(f"{x:.3f}" for x in v)  # noqa: E731
    return (
        f"| 9 | Table 1: S-AIMD broadcasts fewer events than D-AIMD for a given number of steps (about a third "
        f"fewer), but D-AIMD needs fewer to reach consensus | S-AIMD / D-AIMD events at {K:,} steps "
        f"{ratio:.3f} (seed 1; [table1.md](table1.md)). The event-rate law ([events.md](../events.md)) gives both "
        f"algorithms the same rate, `alpha_j / (alpha_j + (1 - beta_j) Gamma_j mu_j)` = {f3(law['rate'])} events per "
        f"step, within {100 * max(law['err_d'], law['err_s']):.1f}% of both our counts from 1,000 steps on; the paper's "
        f"S-AIMD rates {f3(law['paper_rate_s'])} lie below the law's on every cost draw 1-{law['draws']} (smallest "
        f"{f3(law['rate_min'])}); its column fits `alpha = ({', '.join(f'{v:.4f}' for v in law['alpha_fit'])})` or "
        f"`Gamma = (1/{', 1/'.join(f'{1 / g:.0f}' for g in law['gamma_fit'])})`. Events until consensus D-AIMD "
        f"{rng(cev_d, lambda v: fmt(int(v)))} (all three resources), S-AIMD does not reach consensus in {K:,} steps "
        "| **not reproduced with the stated parameters; explained** for the per-step counts: under the same "
        "`alpha, beta, Gamma` no S-AIMD sends fewer bits than D-AIMD, and the paper's S-AIMD column matches S-AIMD "
        "with a smaller `alpha` or a larger `Gamma` that the paper does not state. The second half holds: D-AIMD reaches "
        "consensus on fewer bits |"
    )


def claim_rules(rows: list[dict[str, Any]], K: int) -> dict[int, bool]:
    """The verdict rules of claims 1-6 (the page lists them) applied to seed-study rows."""

    def allv(key: str, k: Any = None) -> np.ndarray:
        return np.asarray([r[key] if k is None else r[key][k] for r in rows], dtype=float)

    sp_dK = allv("spread_d", K)
    return {
        1: bool(np.all(sp_dK < CONSENSUS) and np.all(sp_dK < allv("spread_d", 500) / 3)),
        2: bool(np.all(allv("dist_d", K) < 0.05) and np.all(allv("shape_d") < 0.01)),
        3: bool(
            np.all(allv("spread_d", 5_000) < allv("spread_s", 5_000) / 3)
            and np.all(allv("dist_d", 1_000) < allv("dist_s", 1_000))
            and all(r["consensus_step_d"] is not None for r in rows)
        ),
        4: bool(np.all(allv("diff_median") < 1e-2)),
        5: bool(np.all(np.abs(np.concatenate([allv("sum_over_d"), allv("sum_over_s")])) < 0.05)),
        6: bool(np.all(allv("cost_gap") < 0.025)),
    }


def holdout_md(rows: list[dict[str, Any]], key: int, K: int) -> list[str]:
    """The hold-out paragraph: rules 1-6 and the main numbers on draws that chose nothing."""
    ok = claim_rules(rows, K)
    seeds = ", ".join(str(r["seed"]) for r in rows)

    def allv(key_: str, k: Any = None) -> np.ndarray:
        return np.asarray([r[key_] if k is None else r[key_][k] for r in rows], dtype=float)

    held = [c for c, v in ok.items() if v]
    failed = [c for c, v in ok.items() if not v]
    return [
        "## Which draws the numbers come from",
        "",
        "Every number above is of cost draws 1-5 (the choice set): the figures and Table 1 of draw 1,",
        "the claims, the gamma sweep and the leavers of draws 1-5. The bounds of the CI assertions",
        "(`crates/aimd-py/tests/test_paper_claims.py`, `crates/aimd-core/tests/engine_behaviour.rs`) were",
        "set from them with a margin; the same assertions also run on the hold-out draws",
        f"`hold_out_seeds({key}, {len(rows)})` (`scripts/holdout.py`), which played no part in setting anything.",
        f"On those draws ({seeds}), {K:,} steps, this script applies the verdict rules 1-6 again: "
        + (f"rules {', '.join(map(str, held))} hold" if held else "none holds")
        + (f", rules {', '.join(map(str, failed))} do not" if failed else "")
        + f". There: D-AIMD spread {rng(allv('spread_d', K))} at {K:,}, distance to `x*` D-AIMD "
        f"{rng(allv('dist_d', K), pct)}, S-AIMD {rng(allv('dist_s', K), pct)}, at the used capacity D-AIMD "
        f"{rng(allv('shape_d'), pct)}; sums of averages D-AIMD {rng(allv('sum_over_d'), pct)}, S-AIMD "
        f"{rng(allv('sum_over_s'), pct)} above `C_j`; median `abs(xbar_D - xbar_S)` {rng(allv('diff_median'))}; "
        f"social costs {rng(allv('cost_gap'), pct)} apart.",
        "",
    ]


def report(
    out: Path,
    figs: list[str],
    main: dict[str, Any],
    seeds: list[dict[str, Any]],
    t1: list[dict[str, Any]],
    law: dict[str, Any],
    gam: dict[str, Any],
    pop: dict[str, Any] | None,
    steps: int,
    command: str,
    holdout: list[dict[str, Any]],
) -> str:
    n = main["numbers"]
    K = steps
    seed_list = ", ".join(str(r["seed"]) for r in seeds)

    def allv(key: str, k: Any = None, tag: str = "") -> np.ndarray:
        vals = [r[key] if k is None else r[key][k] for r in seeds]
        return np.asarray(vals, dtype=float)

    sp_d500, sp_d5, sp_dK = allv("spread_d", 500), allv("spread_d", 5_000), allv("spread_d", K)
    sp_s5, sp_sK = allv("spread_s", 5_000), allv("spread_s", K)
    dist_dK, dist_sK = allv("dist_d", K), allv("dist_s", K)
    dist_d1, dist_s1 = allv("dist_d", 1_000), allv("dist_s", 1_000)
    shape_d, shape_s = allv("shape_d"), allv("shape_s")
    over_d, over_s = allv("sum_over_d"), allv("sum_over_s")
    cr_d = np.array([r["cost_ratio_d"][K] for r in seeds])
    cr_s = np.array([r["cost_ratio_s"][K] for r in seeds])
    shr_d, shr_s = allv("shape_ratio_d"), allv("shape_ratio_s")
    gap = allv("cost_gap")
    cons_d = [r["consensus_step_d"] for r in seeds]
    cons_s = [r["consensus_step_s"] for r in seeds]
    cev_d = [int(np.sum(r["consensus_events_d"])) for r in seeds if r["consensus_events_d"] is not None]
    med, p90, mx = allv("diff_median"), allv("diff_p90"), allv("diff_max")
    gd = gamma_summary(gam, "deterministic")
    gs = gamma_summary(gam, "stochastic")
    g1 = gd[0]

    def fig(name: str, alt: str) -> str:
        return f"![{alt}]({name})"

    L: list[str] = []
    add = L.append
    add("# The paper, reproduced")
    add("")
    add("Alam, Shorten, Wirth, Yu, *Derandomized Distributed Multi-resource Allocation with Little")
    add("Communication Overhead* (Allerton 2018), Section V, rerun with aimd. Everything on this page,")
    add("the figures, [Table 1](table1.md) and [results.json](results.json) (every number quoted) are")
    add("written by one command from a clean clone:")
    add("")
    add("```sh")
    add(command)
    add("```")
    add("")
    add("(it makes `.venv-paper`, installs `./crates/aimd-py[plot]` and runs `scripts/reproduce_paper.py`;")
    add(f"generated {datetime.date.today().isoformat()} on {machine()}).")
    add("")
    add("**Setup.** `scenarios/paper.toml`: 60 tourist agents (cost draw seed 1), RAM / CPU / disk with")
    add("`C = (32 GB, 20 GHz, 25 x 10 GB)`, `alpha = (0.025, 0.02, 0.0225)`, `beta = (0.7, 0.85, 0.75)`,")
    add(f"`Gamma = 1/90`, `gamma = 1`, feedback delay 1 ([model.md](../model.md) section 2.1), {K:,} steps, D-AIMD and S-AIMD (seed 1),")
    add(f"agent {n['agent']} traced. The figures are of that run, recorded at every step. Claims about")
    add(f"behaviour are checked on {len(seeds)} cost draws (seeds {seed_list}; S-AIMD's draws use the same")
    add("seed), so that no verdict rests on one lucky draw. `x*` is the centralized optimum (exact")
    add(f"separable price search); prices `mu = ({fmt(n['prices'], 4)})`, `sum_i f_i(x*_i) = {n['optimum_cost']:.4f}`.")
    add("Agents are numbered from 0 (the paper's \"ICD 42\" is our index 42, as in the shipped scenario).")
    add("")
    add("Two things to know before reading the numbers:")
    add("")
    add("- *The overshoot.* The averages' sums end a little above the capacities (claim 5). Because the")
    add("  costs increase, the averages then cost more than `x*` and sit a little away from it. To tell this")
    add("  apart from a misallocation among the agents, we also compare with the optimum for capacities")
    add("  equal to the final sums of the averages (\"the optimum at the used capacity\").")
    add(f"- *Consensus* below means a relative spread `(max_i - min_i) / mean_i` of the derivatives")
    add(f"  `d f_i / d x_ij (xbar_i)` under {CONSENSUS} on every resource.")
    add("")
    add("## The claims")
    add("")
    add("The paper's claims as [model.md](../model.md) section 5 lists them, each with our measurement and a verdict.")
    add("")
    add("| # | claim (paper) | measured here | verdict |")
    add("|---|---|---|---|")

    # 1 consensus
    ok = claim_rules(seeds, K)
    ok1 = ok[1]
    add(
        f"| 1 | derivatives reach consensus (Fig. 1a) | D-AIMD spread {rng(sp_d500)} at 500 steps, {rng(sp_d5)} at "
        f"5,000, {rng(sp_dK)} at {K:,} (all resources, seeds {seed_list}); it stops falling after about 5,000 "
        f"steps (and creeps up slightly) instead of going to 0 | {verdict(ok1, True)}: near-consensus (a few percent), not exact |"
    )
    # 2 averages approach x*
    ok2 = ok[2]
    add(
        f"| 2 | averages approach `x*` (Fig. 1b, 1c, 2a) | mean relative distance to `x*` at {K:,}: D-AIMD {rng(dist_dK, pct)}, "
        f"S-AIMD {rng(dist_sK, pct)}; to the optimum at the used capacity: D-AIMD {rng(shape_d, pct)}, S-AIMD "
        f"{rng(shape_s, pct)}; cost ratio D-AIMD {rng(cr_d, lambda v: f'{v:.4f}')}, S-AIMD "
        f"{rng(cr_s, lambda v: f'{v:.4f}')} (paper: about 1) | {verdict(ok2, True)}: within 1-3% of `x*`, and "
        "the cost ratio is 1.04-1.06, not 1; the gap is the overshoot of the capacities (claim 5): against the "
        f"optimum at the used capacity the cost ratio is {rng(np.concatenate([shr_d, shr_s]), lambda v: f'{v:.5f}')} |"
    )
    # 3 D faster than S
    ok3 = ok[3]
    s_cons = "never within the run" if all(c is None for c in cons_s) else ", ".join(fmt(c) for c in cons_s)
    add(
        f"| 3 | D-AIMD converges much faster than S-AIMD (Fig. 3, 4) | spread at 5,000 steps D-AIMD {rng(sp_d5)} vs "
        f"S-AIMD {rng(sp_s5)}; distance to `x*` at 1,000 steps D-AIMD {rng(dist_d1, pct)} vs S-AIMD "
        f"{rng(dist_s1, pct)}; consensus from step D-AIMD {', '.join(fmt(c) for c in cons_d)}, S-AIMD {s_cons} "
        f"(spread still {rng(sp_sK)} at {K:,}) | {verdict(ok3, False)} |"
    )
    # 4 same averages
    ok4 = ok[4]
    add(
        f"| 4 | both end near the same averages; most differences of order 1e-3 at step 30,000 (Fig. 5a, 5b) | "
        f"`abs(xbar_D - xbar_S)` at {K:,} over the 180 agent-resource pairs: median {rng(med)}, 90th percentile "
        f"{rng(p90)}, max {rng(mx)} | {verdict(ok4, True)}: the typical difference is of order 1e-3 as in the paper, "
        f"but a few pairs differ by up to {mx.max():.2g} (S-AIMD's averages are still moving: its spread is "
        f"{rng(sp_sK)} at {K:,}); the paper reports no maximum |"
    )
    # 5 sum of averages near C
    ok5 = ok[5]
    add(
        f"| 5 | `sum_i xbar_ij` ends near `C_j` (Fig. 2c) | `sum_i xbar_ij / C_j - 1` at {K:,}: D-AIMD "
        f"{rng(over_d, pct)}, S-AIMD {rng(over_s, pct)} | {verdict(ok5, True)}: always slightly above (the "
        "paper's Figure 2b shows the same overshoot of the instantaneous demand; with the paper's timing the "
        "bit acts one step late, and the demand is above `C_j` on "
        f"{pct(g1['frac_above'].min(), 0)}-{pct(g1['frac_above'].max(), 0)} of the steps) |"
    )
    # 6 same social cost
    ok6 = ok[6]
    add(
        f"| 6 | both reach the same social cost (Fig. 5c) | `sum f(xbar_D) / sum f(xbar_S) - 1` at {K:,}: "
        f"{rng(gap, pct)} in absolute value | {verdict(ok6, False)} |"
    )
    # 7 gamma
    reduce = [a for a in gd if a["gamma"] < 1]
    ok7 = all(np.all(a["sum_over"] < g1["sum_over"]) and np.all(a["frac_above"] < g1["frac_above"]) for a in reduce)
    g97 = next(a for a in gd if a["gamma"] == 0.97)
    add(
        f"| 7 | a threshold `gamma_j < 1` reduces the overshoot | D-AIMD, mean over seeds and resources: steps above "
        f"`C_j` {pct(g1['frac_above'].mean(), 0)} at `gamma = 1`, {pct(g97['frac_above'].mean(), 0)} at 0.97; sum "
        f"of averages {pct(g1['sum_over'].mean())} above `C_j` at 1, {pct(g97['sum_over'].mean())} at 0.97 "
        f"(section below) | {verdict(ok7, True)}: it reduces the overshoot monotonically but does not remove "
        "it; below about 0.98 the averages under-use the capacities instead |"
    )
    # 8 failure
    if pop is None:
        add(
            "| 8 | the failure of one agent does not disturb the rest | pending: the engine's support for agents "
            "leaving and joining is not in this build yet (section below) | **not checked yet** |"
        )
    else:
        add(
            f"| 8 | the failure of one agent does not disturb the rest | {pop['claim_measured']} | "
            f"{verdict(pop['ok'], pop['differs'])}{pop['claim_note']} |"
        )
    # 9 events
    add(claim9_row(t1, law, cev_d, K))
    t_last = t1[-1]
    ok10 = all(r["seconds_d"] < r["seconds_s"] for r in t1 if r["steps"] >= 3_000)
    add(
        f"| 10 | D-AIMD runs faster than S-AIMD (Table 1) | wall time at {K:,} steps: D-AIMD "
        f"{t_last['seconds_d'] * 1e3:.1f} ms, S-AIMD {t_last['seconds_s'] * 1e3:.1f} ms (4-5 orders of magnitude "
        f"below the paper's seconds) | {verdict(ok10, False)} |"
    )
    add("")
    add("Verdict rules (applied by the script to the numbers, all seeds): 1: spread under the consensus level")
    add(f"and a third of its 500-step value at {K:,}; 2: relative distance under 5% and under 1% at the used")
    add("capacity; 3: D-AIMD's spread under a third of S-AIMD's at 5,000 steps, D-AIMD nearer `x*` at 1,000 steps")
    add("and at consensus; 4: median difference under 1e-2; 5: sums within 5% of `C_j`; 6: social costs within")
    add("2.5%; 7: every `gamma < 1` lowers both the sums' overshoot and the steps above `C_j` on every resource;")
    add("10: D-AIMD faster from 3,000 steps on. \"With a difference\" is our judgement, explained in the row.")
    add("")

    # ---------------- figures
    add("## The figures")
    add("")
    add("D-AIMD is blue and S-AIMD orange in every figure. Units: RAM in GB, CPU in GHz, disk in units of")
    add("10 GB; costs are unitless, so derivatives are cost per unit of the resource.")
    add("")
    items = [
        ("Fig. 1a: derivatives of all agents per resource, D-AIMD: the band narrows to a few percent "
         "around the price `mu_j`.", ["fig1a_derivatives_d-aimd.png"]),
        ("Fig. 1b: average allocations of all 60 agents over time (log time axis), with `x*` at the right "
         "edge; then the final averages of every agent against `x*`.",
         ["fig1b_average_allocations.png", "fig1b_final_averages.png"]),
        ("Fig. 1c: `abs(xbar - x*)`: the largest over agents and the relative sum, per resource, D-AIMD.",
         ["fig1c_distance_to_optimum.png"]),
        ("Fig. 2a: the cost ratio `sum f(xbar) / sum f(x*)`: it settles near 1.04, above 1 because of the "
         "overshoot.", ["fig2a_cost_ratio.png"]),
        ("Fig. 2b: total demand over the last 50 steps against the capacity (D-AIMD, then S-AIMD): the "
         "sawtooth around `C_j`.", ["fig2b_total_demand_d-aimd.png", "fig2b_total_demand_s-aimd.png"]),
        ("Fig. 2c: sums of the averages against the capacities (D-AIMD, then S-AIMD).",
         ["fig2c_sum_of_averages_d-aimd.png", "fig2c_sum_of_averages_s-aimd.png"]),
        ("Fig. 3: derivatives, D-AIMD against S-AIMD: D-AIMD's band narrows much faster.",
         ["fig3_derivatives_d_vs_s.png"]),
        (f"Fig. 4: average allocations, D-AIMD against S-AIMD: distance to `x*` per resource, and agent "
         f"{n['agent']}'s averages (D-AIMD {fmt(n['agent_d'], 4)}, S-AIMD {fmt(n['agent_s'], 4)}, `x*` "
         f"{fmt(n['agent_opt'], 4)}).", ["fig4_distance_d_vs_s.png", f"fig4_agent{n['agent']}_d_vs_s.png"]),
        (f"Fig. 5a, 5b: `abs(xbar_D - xbar_S)`, over time for agent {n['agent']} and for every agent at the last "
         f"step, and its distribution at the last step (median {n['diff_median']:.2g}, 90th percentile "
         f"{n['diff_p90']:.2g}, max {n['diff_max']:.2g}; {pct(n['diff_frac_below_1e-2'], 0)} of the pairs under 1e-2).",
         ["fig5a_average_difference.png", "fig5b_difference_histogram.png"]),
        (f"Fig. 5c: social cost of the averages, both algorithms, against `sum f(x*)` (cost ratios at {K:,}: "
         f"D-AIMD {n['cost_ratio_d']:.4f}, S-AIMD {n['cost_ratio_s']:.4f}).", ["fig5c_social_cost.png"]),
    ]
    for caption, names in items:
        add(caption)
        add("")
        for name in names:
            add(fig(name, name))
            add("")

    # ---------------- seeds table
    add("## Per seed")
    add("")
    add(f"At {K:,} steps, per cost draw (values per resource RAM, CPU, disk).")
    add("")
    add("| seed | D spread | S spread | D dist. to `x*` | S dist. to `x*` | D sum/C - 1 | D cost ratio | S cost ratio "
        "| median, max abs(xbar_D - xbar_S) | D consensus step | D events |")
    add("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in seeds:
        add(
            f"| {r['seed']} | {fmt(r['spread_d'][K], 2)} | {fmt(r['spread_s'][K], 2)} | {pct(r['dist_d'][K], 1)} "
            f"| {pct(r['dist_s'][K], 1)} | {pct(r['sum_over_d'], 1)} | {r['cost_ratio_d'][K]:.4f} "
            f"| {r['cost_ratio_s'][K]:.4f} | {r['diff_median']:.1e}, {r['diff_max']:.2g} "
            f"| {fmt(r['consensus_step_d'])} | {fmt(r['events_d'])} |"
        )
    add("")
    clamps = sum(int(np.sum(r["clamped_d"])) + int(np.sum(r["clamped_s"])) for r in seeds)
    add(f"`lambda` was clamped into [0, 1] {clamps} times over all these runs (`Gamma = 1/90` keeps it inside).")
    add("")

    # ---------------- gamma
    add("## The threshold `gamma < 1`")
    add("")
    add("The control unit signals when `sum_i x_ij > gamma C_j` (same `gamma` on every resource). Measured at")
    add(f"{gam['steps']:,} steps on seeds {', '.join(map(str, gam['seeds']))}, mean over seeds (and, in the text, over")
    add(f"resources); steps above capacity are counted over the last {gam['window']:,} steps. Distances are to the")
    add("`x*` of the problem (capacities `C_j`), and to the optimum at the capacities the averages actually use.")
    add("")
    for label, summ in (("D-AIMD", gd), ("S-AIMD", gs)):
        add(f"**{label}**")
        add("")
        add("| gamma | sum of averages / C - 1 | steps above C | mean excess over C | peak excess over C "
            "| distance to `x*` | distance at the used capacity | cost ratio |")
        add("|---|---|---|---|---|---|---|---|")
        for a in summ:
            add(
                f"| {a['gamma']} | {pct(a['sum_over'])} | {pct(a['frac_above'], 0)} | {pct(a['mean_excess'], 3)} "
                f"| {pct(a['peak_excess'], 2)} | {pct(a['dist'])} | {pct(a['shape'])} | {a['cost_ratio']:.4f} |"
            )
        add("")
    best = min(gd, key=lambda a: a["dist"].mean())
    add(fig("gamma_sweep.png", "gamma sweep"))
    add("")
    add(fig("gamma_total_demand_d-aimd.png", "total demand, gamma = 0.97"))
    add("")
    add("What it buys and what it costs:")
    add("")
    add(f"- It reduces the overshoot, monotonically: the share of steps with the demand above `C_j` falls from")
    add(f"  {pct(g1['frac_above'].mean(), 0)} (`gamma = 1`) to {pct(gd[-1]['frac_above'].mean(), 0)} (`gamma = "
        f"{gd[-1]['gamma']}`) for D-AIMD, and the averages' sums")
    add(f"  from {pct(g1['sum_over'].mean())} above `C_j` to {pct(gd[-1]['sum_over'].mean())}. It does not remove it:")
    add("  the demand still crosses `C_j` on part of the steps, because the bit acts one step late and the")
    add("  sawtooth's amplitude is larger than the margin.")
    add(f"- Distance to `x*`: the smallest on average at `gamma = {best['gamma']}` ({pct(best['dist'].mean())}, against")
    add(f"  {pct(g1['dist'].mean())} at 1). Further down the averages under-use the capacities, so they move away from")
    add(f"  `x*` again ({pct(gd[-1]['dist'].mean())} at {gd[-1]['gamma']}) and the cost ratio falls below 1")
    add(f"  ({gd[-1]['cost_ratio']:.3f}): cheaper than `x*` only because less is allocated than the problem requires.")
    add("- The split among the agents does not change: the distance to the optimum at the used capacity is")
    add(f"  {rng([a['shape'].mean() for a in gd], pct)} for every `gamma`. The threshold moves the total, not the")
    add("  allocation's shape, so the right `gamma` is the one whose total lands on `C_j`; it depends on")
    add("  `alpha`, `beta` and the costs, and differs per resource (CPU overshoots most).")
    add("")

    # ---------------- population
    add("## Agents that stop participating halfway")
    add("")
    if pop is None:
        add("**Pending.** The engine's support for agents leaving and joining at given steps")
        add("(`RunConfig.population`, `crates/aimd-core/src/population.rs`) was not available through the Python")
        add("module when this page was generated, so claim 8 is not checked yet. The planned experiment: 15 of")
        add("the 60 agents leave at step 15,000 of 30,000; compare the remaining 45 agents' averages and")
        add("derivatives with a run of those 45 agents alone and with the new optimum for them.")
    else:
        L.extend(pop["text"])
    add("")
    add("## Reproducing one number by hand")
    add("")
    add("```python")
    add("import aimd, numpy as np")
    add('s = aimd.Scenario.from_toml("scenarios/paper.toml")')
    add('d = aimd.simulate(s, run="d-aimd"); st = aimd.simulate(s, run="s-aimd", optimum=d.reference)')
    add("print(d.events, st.events, np.median(np.abs(d.average - st.average)))")
    add("```")
    add("")
    add("The assertions behind the verdicts marked reproduced run in CI on shorter runs:")
    add("`crates/aimd-py/tests/test_paper_claims.py` (and `crates/aimd-core/tests/engine_behaviour.rs`,")
    add("`paper_claims_hold_on_several_seeds`).")
    add("")
    L.extend(holdout_md(holdout, HOLD_OUT_KEY, K))
    return "\n".join(L)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(ROOT / "docs" / "paper"), help="output directory (default docs/paper)")
    p.add_argument("--seeds", default="1,2,3,4,5", help="cost draws for the claims (default 1,2,3,4,5)")
    p.add_argument("--repeats", type=int, default=5, help="timing repetitions per Table 1 cell (the fastest is reported)")
    args = p.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("*.png"):
        old.unlink()
    seeds = [int(x) for x in args.seeds.split(",") if x.strip()]
    scenario = aimd.Scenario.from_toml(ROOT / "scenarios" / "paper.toml")
    steps = scenario.runs["d-aimd"].steps
    figs = Figures(out)

    print("paper run and figures ...", flush=True)
    main_res = main_run(scenario, figs)
    print("seeds ...", flush=True)
    seed_rows = seed_study(seeds, steps)
    print("hold-out draws ...", flush=True)
    from holdout import hold_out_seeds  # type: ignore[import-not-found]

    hold_rows = seed_study(hold_out_seeds(HOLD_OUT_KEY, 5), steps)
    print("Table 1 ...", flush=True)
    t1 = table1(scenario, args.repeats)
    law = law_study(scenario, t1)
    (out / "table1.md").write_text(table1_md(t1, args.repeats, law))
    print("threshold gamma ...", flush=True)
    gam = gamma_study(seeds, steps, window=5_000)
    figs.save(gamma_figure(gam, list(main_res["d"].resources)), "gamma_sweep.png")
    f = aimd.plot.total_demand(gam["example"], last=50)
    for ax in f.axes:
        ax.set_title(ax.get_title() + r", $\gamma = 0.97$")
    figs.save(f, "gamma_total_demand_d-aimd.png")

    pop = None
    if population_supported():
        print("agents leaving ...", flush=True)
        from population_study import population_study  # type: ignore[import-not-found]

        pop = population_study(seeds, steps, figs)
    else:
        print("agents leaving: not supported by this build of aimd (pending)", flush=True)

    command = "bash scripts/reproduce-paper.sh"
    (out / "README.md").write_text(report(out, figs.made, main_res, seed_rows, t1, law, gam, pop, steps, command, hold_rows))
    results = {
        "machine": machine(),
        "main": main_res["numbers"],
        "seeds": seed_rows,
        "hold_out_seeds": hold_rows,
        "table1": t1,
        "event_law": law,
        "gamma": [
            {k: v for k, v in r.items()} for r in gam["rows"]
        ],
        "population": None if pop is None else pop["numbers"],
    }
    (out / "results.json").write_text(json.dumps(tolist(results), indent=1) + "\n")
    print(f"wrote {out}: {len(figs.made)} figures, table1.md, README.md, results.json")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.exit(main())
