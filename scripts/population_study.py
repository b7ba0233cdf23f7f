"""Agents that stop participating halfway (the paper: "failure of an ICD does not affect the
performance of the system"), for ``scripts/reproduce_paper.py``.

For each cost draw: run the 60 agents with some leaving at half time (``simulate(...,
population=[(step, agent, "leave"), ...])``), and the remaining agents alone from the start
(a scenario of only them). Compare the remaining agents' allocations after the leave with that
run and with the optimum for them (which the engine re-solves for the participants).
"""

from __future__ import annotations

from typing import Any

import numpy as np

import aimd
import aimd.plot


def spread(g: np.ndarray) -> np.ndarray:
    return (g.max(axis=0) - g.min(axis=0)) / np.abs(g.mean(axis=0))


def one(s: Any, algorithm: str, seed: int, leavers: list[int], leave: int, steps: int, window: int) -> dict[str, Any]:
    """Numbers of one leave experiment. ``window``: the last steps over which the remaining
    agents' demand is averaged (their allocation after the change; their running averages
    ``xbar`` also remember the first half)."""
    keep = [i for i in range(s.n_agents) if i not in set(leavers)]
    alone = s.subset(keep)
    a = aimd.simulate(s, algorithm, steps=steps, seed=seed, record_every=10, trace=keep,
                      population=[(leave, i, "leave") for i in leavers])
    b = aimd.simulate(alone, algorithm, steps=steps, seed=seed, record_every=10, trace=list(range(len(keep))))
    x_new = b.optimum  # the optimum of the remaining agents (the same the engine re-solves in run a)
    x_old = aimd.optimum(s).x[keep]
    wa = np.array([a.traces[i].demand[-window:].mean(axis=0) for i in keep])
    wb = np.array([b.traces[i].demand[-window:].mean(axis=0) for i in range(len(keep))])
    cap = s.capacities
    tot = a.series["total_demand"]
    ks = a.series["step"]
    after = ks >= leave
    # First recorded step after the leave at which the total demand is back at the capacity.
    back = [int(ks[after][np.argmax(tot[after][:, j] >= cap[j])] - leave) for j in range(s.n_resources)]

    def rel(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.abs(x - y).sum(axis=0) / np.abs(y).sum(axis=0)

    return {
        "a": a,
        "b": b,
        "keep": keep,
        "recovery_steps": back,
        "window_dist_new_a": rel(wa, x_new),
        "window_dist_new_b": rel(wb, x_new),
        "window_dist_old_a": rel(wa, x_old),
        "window_a_vs_b": rel(wa, wb),
        "optimum_shift": rel(x_new, x_old),
        "window_spread_a": spread(alone.agents.gradient(wa)),
        "window_spread_b": spread(alone.agents.gradient(wb)),
        "xbar_dist_new_a": rel(a.average[keep], x_new),
        "xbar_dist_new_b": rel(b.average, x_new),
        "window_sum_over_a": wa.sum(axis=0) / cap - 1,
        "window_sum_over_b": wb.sum(axis=0) / cap - 1,
    }


def figure(e: dict[str, Any], s: Any, leave: int, agent: int) -> Any:
    """Agent ``agent``'s demand (window means) and running average, with and without the leavers."""
    fig, axes = aimd.plot._figure(s.n_resources)
    a, b, keep = e["a"], e["b"], e["keep"]
    ib = keep.index(agent)
    block = 250
    for j, ax in enumerate(axes):
        for r, i, color, label in ((a, agent, "C0", "15 of 60 leave at step 15,000"), (b, ib, "C2", "the 45 alone")):
            d = r.traces[i].demand[1:, j]
            n = d.size // block
            means = d[: n * block].reshape(n, block).mean(axis=1)
            ax.plot((np.arange(n) + 0.5) * block, means, color=color, lw=0.9, label=f"{label}: demand, {block}-step mean")
            ax.plot(np.arange(r.traces[i].average.shape[0]), r.traces[i].average[:, j], color=color, ls="--", lw=0.9,
                    label=f"{label}: running average")
        ax.axhline(b.optimum[ib, j], color="k", ls=":", lw=0.8, label="optimum of the 45")
        ax.axhline(aimd.optimum(s).x[agent, j], color="0.5", ls=":", lw=0.8, label="optimum of the 60")
        ax.axvline(leave, color="r", lw=0.6)
        ax.set_title(f"agent {agent}, {s.resources[j].name}")
        ax.set_xlabel("step k")
        ax.set_ylabel(f"allocation [{aimd.plot.UNITS.get(s.resources[j].name, 'units')}]")
        ax.legend(fontsize="x-small")
    return fig


def population_study(seeds: list[int], steps: int, figs: Any) -> dict[str, Any]:
    leave = steps // 2
    window = steps // 3
    fifteen = list(range(0, 60, 4))  # 15 of the 60
    rows: list[dict[str, Any]] = []
    for seed in seeds:
        s = aimd.Scenario.paper(seed=seed)
        for alg in ("deterministic", "stochastic"):
            for label, leavers in (("15 leave", fifteen), ("agent 42 leaves", [42])):
                e = one(s, alg, seed, leavers, leave, steps, window)
                if seed == seeds[0] and alg == "deterministic" and label == "15 leave":
                    figs.save(figure(e, s, leave, agent=41), "population_agent41.png")
                rows.append({"seed": seed, "algorithm": alg, "case": label,
                             **{k: v for k, v in e.items() if k not in ("a", "b", "keep")}})

    def agg(case: str, alg: str, key: str) -> np.ndarray:
        return np.array([r[key] for r in rows if r["case"] == case and r["algorithm"] == alg], dtype=float)

    def r2(v: np.ndarray) -> str:
        return f"{100 * v.min():.2f}% to {100 * v.max():.2f}%"

    text = [
        f"At step {leave:,} of {steps:,}, 15 of the 60 agents (every fourth, 0, 4, ..., 56) leave (and, separately,",
        "agent 42 alone leaves): their demand is released at once and they stop updating. We compare the 45",
        "(59) remaining agents with a run of only them from the start, and with the optimum of the",
        f"remaining agents for the same capacities. Seeds {', '.join(map(str, seeds))}, both algorithms. The allocation",
        f"after the change is the remaining agents' mean demand over the last {window:,} steps (their running",
        "averages also remember the first half, see below).",
        "",
        "| case | algorithm | demand back at `C_j` after (steps) | distance to the new optimum: with leavers "
        "| the same: agents alone | with leavers vs alone | shift of the optimum itself | derivative spread: with leavers, alone |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for case in ("15 leave", "agent 42 leaves"):
        for alg, name in (("deterministic", "D-AIMD"), ("stochastic", "S-AIMD")):
            rec = agg(case, alg, "recovery_steps")
            text.append(
                f"| {case} | {name} | {int(rec.min())} to {int(rec.max())} | {r2(agg(case, alg, 'window_dist_new_a'))} "
                f"| {r2(agg(case, alg, 'window_dist_new_b'))} | {r2(agg(case, alg, 'window_a_vs_b'))} "
                f"| {r2(agg(case, alg, 'optimum_shift'))} | {agg(case, alg, 'window_spread_a').max():.3f}, "
                f"{agg(case, alg, 'window_spread_b').max():.3f} (max) |"
            )
    d15a = agg("15 leave", "deterministic", "window_dist_new_a")
    d15b = agg("15 leave", "deterministic", "window_dist_new_b")
    d15old = agg("15 leave", "deterministic", "window_dist_old_a")
    shift = agg("15 leave", "deterministic", "optimum_shift")
    xa = agg("15 leave", "deterministic", "xbar_dist_new_a")
    xb = agg("15 leave", "deterministic", "xbar_dist_new_b")
    sp_a = agg("15 leave", "deterministic", "window_spread_a")
    sp_b = agg("15 leave", "deterministic", "window_spread_b")
    one_a = agg("agent 42 leaves", "deterministic", "window_dist_new_a")
    one_b = agg("agent 42 leaves", "deterministic", "window_dist_new_b")
    rec = agg("15 leave", "deterministic", "recovery_steps")
    text += [
        "",
        "![agent 41 with and without the leavers](population_agent41.png)",
        "",
        f"- The system keeps working: the released capacity is taken up within {int(rec.max())} steps (D-AIMD, every",
        "  resource, every seed), with no message beyond the usual one bit, and the remaining agents move to the",
        f"  new optimum: their allocation is {r2(d15old)} from the old optimum of these agents and {r2(d15a)} from",
        f"  the new one (which lies {r2(shift)} from the old).",
        f"- But they are not yet where they would have been without the leavers: the 45 alone are {r2(d15b)} from",
        f"  the same optimum, and the derivatives at the allocation after the change spread by {sp_a.min():.2f} to",
        f"  {sp_a.max():.2f} against {sp_b.min():.2f} to {sp_b.max():.2f} alone. The likely cause is `lambda = Gamma grad f(xbar) / xbar`:",
        "  it is computed from the running average over the whole life, which still holds the first half's",
        f"  allocations, so the back-off is biased. The running averages themselves are {r2(xa)} from the new",
        f"  optimum at step {steps:,} (alone: {r2(xb)}).",
        f"- One agent leaving (agent 42) barely matters: the remaining 59 end {r2(one_a)} from their new optimum,",
        f"  against {r2(one_b)} for the 59 alone.",
    ]
    ok = bool(np.all(rec <= 100) and np.all(d15a < 0.25 * d15old))
    numbers = {"leave_step": leave, "window": window, "rows": rows}
    return {
        "ok": ok,
        "differs": True,
        "claim_measured": (
            f"15 of 60 leave at step {leave:,} (D-AIMD, seeds {', '.join(map(str, seeds))}): capacity taken up again "
            f"within {int(rec.max())} steps; the remaining agents' allocation over the last {window:,} steps is "
            f"{r2(d15a)} from their new optimum (from the old: {r2(d15old)}), against {r2(d15b)} for them alone; "
            f"agent 42 alone leaving: {r2(one_a)} (alone: {r2(one_b)})"
        ),
        "claim_note": (
            ": the rest carry on and move to the new optimum, but more slowly than agents that never shared: "
            "`lambda` uses running averages that remember the departed agents' time; one agent leaving is "
            "hardly visible"
        ),
        "text": text,
        "numbers": numbers,
    }
