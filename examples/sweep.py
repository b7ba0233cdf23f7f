"""The threshold study of docs/paper as sweeps: D-AIMD and S-AIMD at gamma = 1, 0.99, 0.98,
0.97, 0.95 on the five tourist populations of seeds 1 to 5 (each run with its population's
S-AIMD seed), one aimd.sweep per population, the optimum solved once per population.

    python examples/sweep.py             # the paper's 30,000 steps
    python examples/sweep.py --steps 3000

Prints, per algorithm and gamma, the mean over populations and resources of the sum of
averages relative to the capacity and of the distance to the optimum at the last step.
"""

from __future__ import annotations

import argparse

import pandas as pd

import aimd

THRESHOLDS = [1.0, 0.99, 0.98, 0.97, 0.95]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=30_000)
    args = ap.parse_args()

    frames, runs, seconds = [], 0, 0.0
    for seed in [1, 2, 3, 4, 5]:
        scenario = aimd.Scenario.paper(seed=seed)
        result = aimd.sweep(
            scenario,
            grid={"algorithm": ["deterministic", "stochastic"], "threshold": THRESHOLDS},
            seeds=[seed],
            steps=args.steps,
            record_every=args.steps,  # one record per run, at the last step
        )
        runs += result.n_runs
        seconds += result.wall_seconds
        frames.append(result.to_pandas())
    df = pd.concat(frames, ignore_index=True)
    capacity = {r.name: r.capacity for r in scenario.resources}
    df["sum_over_capacity"] = df["sum_average"] / df["resource"].map(capacity) - 1
    table = df.groupby(["algorithm", "threshold_set"], sort=False)[["sum_over_capacity", "mean_rel_distance"]].mean()
    print(f"{runs} runs of {args.steps} steps in {seconds:.2f} s")
    print(table.to_string(float_format=lambda v: f"{100 * v:+.2f}%"))


if __name__ == "__main__":
    main()
