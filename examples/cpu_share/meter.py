"""The control unit's meter of the CPU-sharing example (run.py), started by ``aimd serve
--meter``: for each step number it reads on its standard input, it prints the CPU the workers
used since the step before, in cores, read from ``/proc/<pid>/task/*/schedstat`` (the
nanoseconds every thread of a worker spent on a CPU), not from what the workers report.
Each reading's time (seconds since the first) and each worker's share go to a CSV."""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time


def cpu_ns(pid: int) -> int:
    """Nanoseconds on a CPU of every live thread of ``pid`` (0 once it is gone)."""
    total = 0
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except FileNotFoundError:
        return 0
    for t in tasks:
        try:
            with open(f"/proc/{pid}/task/{t}/schedstat") as f:
                total += int(f.read().split()[0])
        except (FileNotFoundError, ProcessLookupError):
            pass  # a thread that just ended
    return total


def pids(path: str, wait: float) -> list[int]:
    """The workers' process ids, one per line, from ``path`` (written once they started)."""
    deadline = time.monotonic() + wait
    while not os.path.exists(path):
        if time.monotonic() > deadline:
            raise SystemExit(f"meter: no {path} after {wait} s")
        time.sleep(0.01)
    with open(path) as f:
        return [int(line) for line in f if line.strip()]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--pids", required=True, help="file of the workers' process ids, one per line")
    p.add_argument("--log", required=True, help="CSV of each step's measured shares")
    a = p.parse_args()
    workers: list[int] | None = None
    before: tuple[int, list[int]] | None = None
    first = 0
    with open(a.log, "w", newline="") as f:
        out = csv.writer(f)
        for line in sys.stdin:
            step = int(line)
            if workers is None:
                workers = pids(a.pids, 10.0)
                out.writerow(["step", "seconds", *(f"worker_{i}" for i in range(len(workers))), "total"])
                first = time.monotonic_ns()
            now, used = time.monotonic_ns(), [cpu_ns(w) for w in workers]
            if before is None:
                shares = [0.0] * len(workers)
            else:
                wall = max(1, now - before[0])
                shares = [max(0, u - b) / wall for u, b in zip(used, before[1])]
            before = (now, used)
            total = sum(shares)
            print(f"{total:.6f}", flush=True)
            out.writerow([step, f"{(now - first) * 1e-9:.6f}", *(f"{s:.6f}" for s in shares), f"{total:.6f}"])


if __name__ == "__main__":
    main()
