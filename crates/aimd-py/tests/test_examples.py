"""The quickstart scripts in examples/ run as documented and print what they promise.

examples/sweep.py is run by test_sweep.py.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np


def run(script: Path, *args: str) -> str:
    out = subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_paper_comparison(repo: Path) -> None:
    out = run(repo / "examples" / "paper_comparison.py", "--steps", "3000")
    assert out.startswith("Optimum(method='separable'")
    rows = re.findall(r"^(deterministic|stochastic)\s+(RAM|CPU|disk)\s+(\d+)\s+([+-][\d.]+)%\s+([\d.]+)$", out, re.M)
    assert len(rows) == 6, out
    for _, _, events, over, distance in rows:
        assert 0 < int(events) < 3000
        assert abs(float(over)) < 5.0  # sum of averages within 5% of capacity after 3,000 steps
        assert float(distance) < 0.1
    ratios = [float(v) for v in re.findall(r"cost ratio ([\d.]+)", out)]
    assert len(ratios) == 2 and all(0.9 < v < 1.1 for v in ratios), out


def test_custom_cost(repo: Path) -> None:
    out = run(repo / "examples" / "custom_cost.py", "--steps", "3000")
    distance = re.search(r"relative distance to x\* per resource: \[([^\]]+)\]", out)
    assert distance, out
    assert np.all(np.array(distance.group(1).split(), dtype=float) < 0.1), out
    x = re.search(r"x\* of agents 0, 1, 59 \(RAM\): \[([^\]]+)\]", out)
    assert x, out
    x0, x1, x59 = np.array(x.group(1).split(), dtype=float)
    # x*_ij is proportional to 1 / w_i, w_i = i + 1 (4 significant digits printed).
    assert abs(x0 / x1 - 2.0) < 1e-3 and abs(x0 / x59 - 60.0) < 0.1
    own = re.search(r"x\* of the Python cost \(dual, optimal\): relative difference from the twin's (\S+)", out)
    assert own and float(own.group(1)) < 1e-6, out
