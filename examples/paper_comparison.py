"""The paper's experiment in a few lines: D-AIMD and S-AIMD on the 60 tourist agents sharing
RAM, CPU and disk (docs/model.md section 5), each compared with the social optimum x*.

    python examples/paper_comparison.py               # the paper's 30,000 steps
    python examples/paper_comparison.py --steps 3000

Prints, per algorithm and resource, the events (steps with "capacity exceeded"), the sum of
the agents' long-run averages against the capacity, and their relative distance to x*; then
the cost ratio sum_i f_i(xbar_i) / sum_i f_i(x*_i) and how far D-AIMD and S-AIMD end apart.
"""

from __future__ import annotations

import argparse

import numpy as np

import aimd


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30_000)
    ap.add_argument("--seed", type=int, default=1, help="the tourist draw and S-AIMD's seed")
    args = ap.parse_args()

    scenario = aimd.Scenario.paper(seed=args.seed)
    d = aimd.simulate(scenario, "deterministic", steps=args.steps, record_every=args.steps)
    # One solve of x* serves both runs.
    s = aimd.simulate(scenario, "stochastic", steps=args.steps, seed=args.seed,
                      record_every=args.steps, optimum=d.reference)
    print(d.reference)
    print(f"{'algorithm':13s} {'resource':8s} {'events':>7s} {'sum/C - 1':>10s} {'rel. dist.':>10s}")
    for r in (d, s):
        ts = r.timeseries
        last = ts["step"] == ts["step"].max()
        for j, name in enumerate(r.resources):
            row = np.flatnonzero(last & (ts["resource_index"] == j))[0]
            over = ts["sum_average"][row] / r.capacities[j] - 1
            print(f"{r.algorithm:13s} {name:8s} {r.events[j]:7d} {100 * over:+9.2f}% "
                  f"{ts['mean_rel_distance'][row]:10.4f}")
        print(f"{r.algorithm:13s} cost ratio {ts['cost_ratio'][last][0]:.5f}  ({r.wall_seconds:.3f} s)")
    print(f"max |xbar_D - xbar_S| = {np.abs(d.average - s.average).max():.4f}")


if __name__ == "__main__":
    main()
