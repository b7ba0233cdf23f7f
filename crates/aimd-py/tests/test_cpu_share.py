"""examples/cpu_share/run.py, briefly: workers share this machine's CPU as agents of a live
periodic run, and the control unit senses their total from /proc through its meter, not from
their reports. The full run and its figure are in docs/live.md; this checks what a short one
writes, that the control unit's totals are the meter's, and that the meter saw the CPU the
workers spent."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the meter reads /proc")

WORKERS, STEPS, PERIOD, CAPACITY = 3, 40, 0.1, 0.4


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_a_short_cpu_share_run_is_metered_from_proc(cli: str, repo: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    figure = tmp_path / "cpu.png"
    proc = subprocess.run(
        [sys.executable, str(repo / "examples" / "cpu_share" / "run.py"), "--workers", str(WORKERS),
         "--steps", str(STEPS), "--period", str(PERIOD), "--capacity", str(CAPACITY), "--out", str(out),
         "--figure", str(figure)],
        capture_output=True, text=True, timeout=300, env={**os.environ, "AIMD_CLI": cli},
    )
    assert proc.returncode == 0, proc.stderr
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    measured = rows(out / "measured.csv")
    assert list(measured[0]) == ["step", "seconds", *(f"worker_{i}" for i in range(WORKERS)), "total"]
    assert [int(r["step"]) for r in measured] == list(range(STEPS + 1))
    # One reading per tick of the control unit's clock, on average.
    assert float(measured[-1]["seconds"]) == pytest.approx(STEPS * PERIOD, rel=0.25)
    shares = np.array([[float(r[f"worker_{i}"]) for i in range(WORKERS)] for r in measured])
    assert np.all(np.isfinite(shares)) and np.all(shares >= 0)
    assert np.allclose(shares.sum(axis=1), [float(r["total"]) for r in measured], atol=1e-5)

    # The control unit's totals are the meter's answers, step for step.
    control = rows(out / "control" / "share" / "timeseries.csv")
    sensed = {int(r["step"]): float(r["total_demand"]) for r in control}
    assert sorted(sensed) == list(range(1, STEPS + 1))
    for r in measured[1:]:
        assert sensed[int(r["step"])] == pytest.approx(float(r["total"]), abs=1e-6), r

    # What /proc shows each worker spent covers what its own CPU clock counted while it spun
    # (the rest is its overhead), and no single-threaded worker used more than a core.
    for i in range(WORKERS):
        spun = sum(float(r["cpu_seconds"]) for r in rows(out / f"worker_{i}.csv"))
        seen = shares[1:, i].sum() * PERIOD
        assert spun > 0.01, (i, spun)
        assert 0.8 * spun <= seen <= 1.2 * STEPS * PERIOD, (i, spun, seen)

    report = json.loads((out / "report.json").read_text())
    assert report["steps"] == STEPS and report["capacity"] == CAPACITY
    x_star = np.array(report["x_star"])
    assert x_star.shape == (WORKERS,) and x_star.sum() == pytest.approx(CAPACITY)
    # Costs w_i x^2 with w_i = i + 1: x*_i is proportional to 1 / w_i.
    assert x_star[0] / x_star[1] == pytest.approx(2.0) and x_star[0] / x_star[2] == pytest.approx(3.0)
    assert np.allclose(report["measured_average"], shares[1:].mean(axis=0))
    for i, line in enumerate(proc.stdout.splitlines()[1 : 1 + WORKERS]):
        assert line.split()[0] == str(i), proc.stdout
