"""Shares this machine's CPU among worker processes with the live protocol, sensed by a real
meter (docs/live.md, "A real meter: sharing this machine's CPU").

Worker ``i`` is an agent whose allocation is its share of a CPU core and whose private cost
is ``w_i x^2`` (``w_i = i + 1``); it burns its allocation of every period and nothing more
(worker.py). The control unit (``aimd serve --period``) senses the total not from the
workers' reports but from ``/proc``, through ``--meter`` (meter.py), and broadcasts one bit
per step: over capacity or not. The workers' long-run shares approach the optimum of their
costs, ``x_i* = C (1/w_i) / sum_k (1/w_k)``, while the total stays at the capacity ``C``.

    python3 examples/cpu_share/run.py                      # 4 workers, 0.5 cores, 600 steps of 100 ms
    python3 examples/cpu_share/run.py --figure docs/cpu_share.png

Needs the ``aimd`` package with its command line (``pip install ./crates/aimd-py[plot]``;
matplotlib for ``--figure``). ``AIMD_CLI=path/to/aimd-cli`` runs that binary's ``keygen`` and
``serve`` instead of the package's.

The period must leave the workers time to spin and still be back for the next bits: on this
machine of two cores shared with builds, at 100 ms what they used and what they were
allocated agree to 0.0003 cores; at 50 ms they used about 3% less. Writes, under ``--out``: each worker's allocations
(``worker_I.csv``), what the meter read (``measured.csv``), the control unit's files
(``control/``) and the numbers printed (``report.json``).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np

import aimd

HERE = Path(__file__).resolve().parent


def cli() -> list[str]:
    """The command line that runs aimd-cli: $AIMD_CLI, else the package's (``python -m aimd``)."""
    binary = os.environ.get("AIMD_CLI")
    return [binary] if binary else [sys.executable, "-m", "aimd"]


def scenario(out: Path, workers: int, capacity: float, steps: int) -> Path:
    """The scenario: one resource (CPU cores), the workers' costs ``w_i x^2``."""
    with open(out / "costs.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["agent", "resource", "coef", "power"])
        for i in range(workers):
            w.writerow([i, 0, float(i + 1), 2])
    path = out / "cpu_share.toml"
    path.write_text(
        f"""# Written by examples/cpu_share/run.py.
[[resources]]
name = "cpu"
capacity = {capacity!r}
alpha = 0.02
beta = 0.7
gamma_norm = 0.1

[agents]
csv = "costs.csv"

[[runs]]
name = "share"
algorithm = "deterministic"
steps = {steps}
record_every = 1
"""
    )
    return path


def serve(toml: Path, out: Path, period: float) -> tuple[subprocess.Popen, str]:
    """Starts the control unit with the /proc meter; returns it and its address."""
    meter = " ".join(
        shlex.quote(a)
        for a in [sys.executable, str(HERE / "meter.py"), "--pids", str(out / "pids"), "--log", str(out / "measured.csv")]
    )
    cmd = [*cli(), "serve", str(toml), "--listen", "127.0.0.1:0", "--keys", str(out / "keys"),
           "--period", f"{period * 1000:g}ms", "--meter", meter, "--out", str(out / "control"), "--quiet"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    while True:
        line = proc.stderr.readline()
        if not line:
            raise SystemExit(f"aimd serve ended before it listened: {' '.join(cmd)}")
        if "listening on udp " in line:
            return proc, line.split("listening on udp ")[1].split()[0]


def run(args: argparse.Namespace) -> None:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "pids").unlink(missing_ok=True)
    toml = scenario(out, args.workers, args.capacity, args.steps)
    subprocess.run([*cli(), "keygen", "--out", str(out / "keys"), "--agents", f"0..{args.workers}", "--force"],
                   check=True, capture_output=True)
    control, addr = serve(toml, out, args.period)
    workers: list[subprocess.Popen] = []
    try:
        for i in range(args.workers):
            workers.append(subprocess.Popen(
                [sys.executable, str(HERE / "worker.py"), "--id", str(i), "--connect", addr,
                 "--keys", str(out / "keys" / "agents"), "--terms", str(out / "costs.csv"),
                 "--period", str(args.period), "--log", str(out / f"worker_{i}.csv")]))
        # The meter reads the workers' ids when the first step is asked for (once all joined).
        (out / "pids.tmp").write_text("".join(f"{w.pid}\n" for w in workers))
        (out / "pids.tmp").rename(out / "pids")
        failed = [i for i, w in enumerate(workers) if w.wait() != 0]
        _, err = control.communicate()
    finally:
        # A failure (or Ctrl-C) here must not leave spinning workers or a control unit behind.
        for proc in [*workers, control]:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    if control.returncode != 0 or failed:
        raise SystemExit(f"the run failed: serve exited {control.returncode} ({err.strip()}); workers {failed}")


def report(args: argparse.Namespace) -> dict:
    """What the run shows: per worker x*, its own average allocation and its measured share."""
    out = Path(args.out)
    s = aimd.Scenario.from_toml(out / "cpu_share.toml")
    x_star = aimd.optimum(s).x[:, 0]
    measured = np.loadtxt(out / "measured.csv", delimiter=",", skiprows=1)
    # Row k holds the CPU used while x(k) was the allocation; step 0 is before any work.
    shares = measured[1:, 2:-1]
    total = measured[1:, -1]
    allocated = [np.loadtxt(out / f"worker_{i}.csv", delimiter=",", skiprows=1, ndmin=2) for i in range(args.workers)]
    print(f"{'worker':>6} {'cost':>8} {'x*':>7} {'allocated':>10} {'measured':>9}")
    for i in range(args.workers):
        print(f"{i:>6} {f'{i + 1}x^2':>8} {x_star[i]:7.4f} {allocated[i][-1, 2]:10.4f} {shares[:, i].mean():9.4f}")
    half = len(total) // 2
    print(f"total: measured {total.mean():.4f} cores on average ({total[half:].mean():.4f} over the second half), "
          f"capacity {args.capacity}")
    rel = np.abs(shares.mean(axis=0) - x_star).sum() / x_star.sum()
    print(f"relative distance of the measured averages to x*: {rel:.4f}")
    summary = {
        "x_star": x_star.tolist(),
        "measured_average": shares.mean(axis=0).tolist(),
        "allocated_average": [float(a[-1, 2]) for a in allocated],
        "total_average": float(total.mean()),
        "total_average_second_half": float(total[half:].mean()),
        "capacity": args.capacity,
        "distance": float(rel),
        "steps": int(len(total)),
        "period_seconds": args.period,
    }
    (out / "report.json").write_text(json.dumps(summary, indent=1) + "\n")
    return {"x_star": x_star, "shares": shares, "total": total}


def figure(args: argparse.Namespace, r: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shares, total, x_star = r["shares"], r["total"], r["x_star"]
    steps = np.arange(1, len(total) + 1)
    average = np.cumsum(shares, axis=0) / steps[:, None]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 6.2), sharex=True, height_ratios=[3, 2])
    for i in range(shares.shape[1]):
        line, = top.plot(steps, average[:, i], label=f"worker {i} (cost {i + 1}x²)")
        top.axhline(x_star[i], color=line.get_color(), linestyle="--", linewidth=0.9)
    top.set_ylabel("average CPU share (cores)")
    top.set_title("measured in /proc: running averages (solid) and the optimum x* (dashed)", fontsize=10)
    top.legend(fontsize=8, loc="upper right")
    bottom.plot(steps, total, linewidth=0.5, color="0.6", label="total, each step")
    bottom.plot(steps, np.cumsum(total) / steps, color="C3", label="total, running average")
    bottom.axhline(args.capacity, color="k", linestyle="--", linewidth=0.9, label=f"capacity {args.capacity}")
    bottom.set_xlabel(f"step ({args.period * 1000:g} ms each)")
    bottom.set_ylabel("CPU used (cores)")
    bottom.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(args.figure, dpi=110)
    print(f"figure: {args.figure}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--workers", type=int, default=4)
    p.add_argument("--capacity", type=float, default=0.5, help="CPU cores the workers share")
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--period", type=float, default=0.1, help="seconds per step")
    p.add_argument("--out", default="out/cpu_share")
    p.add_argument("--figure", help="write the figure (PNG) here")
    args = p.parse_args()
    run(args)
    r = report(args)
    if args.figure:
        figure(args, r)


if __name__ == "__main__":
    main()
