"""One worker of the CPU-sharing example (run.py): an agent of a live run whose allocation is
its share of one CPU core. After each step's bits it spins until the whole process (every
thread: the spinning, the agent's check of the bits and its report) has used its allocation
of the period, measured on the process's CPU clock (``time.process_time``), then waits for
the next bits. It stops spinning in time for them whatever it has used: a worker that spun
past the next step's bits would take them as lost, hear no event and grow without bound.
So what it uses is what it was allocated, overhead included, and what the meter reads in
``/proc`` is its allocation unless other processes take the cores it needs. Its cost
``w * x^2`` stays in this process; it logs its allocations to a CSV."""

from __future__ import annotations

import argparse
import csv
import time

import aimd
import aimd.live


def burn(budget: float, end: float) -> None:
    """Spins until this process's CPU clock reaches ``budget`` or the wall clock ``end``.

    In one go: spread over the period in slices with sleeps between them, the largest worker
    got less than its share on this busy machine, each wake-up waiting for a core."""
    x = 0
    while time.process_time() < budget and time.monotonic() < end:
        x += 1


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--id", type=int, required=True)
    p.add_argument("--connect", required=True, help="the control unit's HOST:PORT")
    p.add_argument("--keys", required=True, help="the agents' key directory")
    p.add_argument("--terms", required=True, help="the costs' CSV (this worker reads only its own row)")
    p.add_argument("--period", type=float, required=True, help="the step period in seconds")
    p.add_argument("--log", required=True, help="the CSV of this worker's allocations")
    a = p.parse_args()
    costs = aimd.Agents.from_csv(a.terms)
    # The engine's first run in a process does one-time work (about 0.15 s of CPU here with
    # a debug build of the module): done now, it is not a burst in the run's first step,
    # which the meter would see and the spinning would not count.
    resource = aimd.Resource("cpu", capacity=1.0, alpha=0.01, beta=0.5, gamma_norm=0.1)
    aimd.simulate(aimd.Scenario([resource], costs), steps=1)
    agent = aimd.live.Agent(costs, a.id, a.connect, a.keys, bind="127.0.0.1:0")
    # The CPU time the process may have used by the end of the current step; it starts at
    # the first step, so that starting Python and joining are not counted against it.
    budget: float | None = None
    origin: float | None = None
    with open(a.log, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["step", "allocation", "average", "cpu_seconds", "late_seconds"])
        for step, x in agent:
            share = max(0.0, float(x[0]))
            now = time.process_time()
            if budget is None:
                budget = now
            # Overhead beyond the budget is paid back from the next steps (at most one
            # period's worth is carried); CPU a step could not get (the cores were busy) is
            # not made up later, which would exceed the allocation then.
            budget = max(min(budget, now), now - a.period) + share * a.period
            # Bits come at the control unit's ticks, late but never early: the earliest
            # arrival seen, less the steps since, is when this step's bits were due. Spinning
            # ends 85% of a period after that however late they came, so that lateness never
            # carries over to the next step; the rest is for the report and the next bits.
            t = time.monotonic()
            origin = t - step * a.period if origin is None else min(origin, t - step * a.period)
            burn(budget, origin + (step + 0.85) * a.period)
            used = time.process_time() - now
            out.writerow([step, repr(share), repr(float(agent.average[0])), f"{used:.6f}", f"{t - origin - step * a.period:.6f}"])
    if not agent.completed:
        raise SystemExit(f"worker {a.id}: the run did not complete")


if __name__ == "__main__":
    main()
