"""The scripts behind the README's performance numbers: `benches/python/table.py` takes the
medians and ranges over runs and pairs each ratio within its run, and
`benches/python/through_python.py` runs and reports what it says."""

from __future__ import annotations

import re
import subprocess
import sys

HEADER = ("kind,algorithm,n,threads,ns_per_update,bytes_per_update,gbytes_per_s,floor_ns_per_update,"
          "engine_over_floor,fraction_of_floor")


def engine_run(d60, s60, sd60, one, two, speedup, d1, d4, ratio, triad):
    return "\n".join([
        HEADER,
        f"triad,-,-,2,-,24,{triad},-,-,-",
        f"step,deterministic,60,2,{d60},47.0,20.0,0.600,3.90,0.40",
        f"step,stochastic,60,2,{s60},47.1,13.0,0.600,6.00,0.25",
        f"stochastic_over_deterministic,-,60,2,{sd60},-,-,-,-,-",
        f"threads,deterministic,1000000,1,{one},34.6,11.0,2.000,1.60,0.67",
        f"threads,deterministic,1000000,2,{two},34.6,20.0,1.200,1.40,0.75",
        f"threads_speedup,-,1000000,2,{speedup},-,-,-,-,-",
        f"delay_1,deterministic,1000000,2,{d1},34.6,23.0,1.200,1.20,0.90",
        f"delay_4,deterministic,1000000,2,{d4},34.4,41.0,1.200,0.70,1.60",
        f"delay_ratio,-,1000000,2,{ratio},-,-,-,-,-",
    ])


def table(repo, engine, baseline):
    out = subprocess.run([sys.executable, str(repo / "benches" / "python" / "table.py"), engine, baseline],
                         check=True, capture_output=True, text=True)
    return out.stdout


def test_one_run_prints_its_numbers_without_ranges(repo):
    out = table(repo, engine_run(2.0, 3.0, 1.5, 3.2, 1.7, 1.88, 1.5, 0.8, 0.533, 20.6),
                "n,ns_per_update\n60,140.0")
    assert "1 run(s)" in out and "STREAM triad (all threads) 20.6 GB/s" in out
    assert "| deterministic | 60 | 2.000 | 0.600 | 3.90 | 47.0 | 20.0 | 0.40 | 140.00 | 70x | - |" in out
    assert "| stochastic | 60 | 3.000 | 0.600 | 6.00 | 47.1 | 13.0 | 0.25 | - | - | 1.50 |" in out
    assert "speed-up 1.88x" in out
    assert "d = 4 / d = 1 0.533" in out


def test_runs_give_medians_ranges_and_ratios_paired_within_a_run(repo):
    runs = [
        engine_run(2.0, 3.0, 1.2, 3.0, 1.5, 2.0, 1.4, 0.7, 0.50, 20.0),
        engine_run(4.0, 5.0, 1.3, 3.3, 1.8, 1.9, 1.6, 0.9, 0.56, 18.0),
        engine_run(1.0, 1.5, 1.4, 3.6, 2.0, 1.7, 1.5, 0.85, 0.57, 24.0),
    ]
    # numpy's runs ran in turn with the engine's: run i against run i.
    baseline = "\n".join(["n,ns_per_update\n60,200.0", "n,ns_per_update\n60,100.0", "n,ns_per_update\n60,90.0"])
    out = table(repo, "\n".join(runs), baseline)
    assert "3 run(s)" in out and "20.0 (18.0-24.0) GB/s" in out
    # Engine 2.0 (1.0-4.0); numpy 100 (90-200); speed-ups per run 100, 25, 90: median 90,
    # not median(numpy) / median(engine) = 50.
    assert "| deterministic | 60 | 2.000 (1.000-4.000) | 0.600 (0.600-0.600) |" in out
    assert "| 100.00 (90.00-200.00) | 90x (25-100) | - |" in out
    assert "| 1.30 (1.20-1.40) |" in out  # S/D from the paired rows, not 3.0 / 2.0 = 1.50
    assert "speed-up 1.90x (1.70-2.00)" in out  # not 3.3 / 1.8 = 1.83
    assert "d = 1 1.500 (1.400-1.600) ns/update, d = 4 0.850 (0.700-0.900)" in out
    assert "d = 4 / d = 1 0.560 (0.500-0.570)" in out  # not 0.85 / 1.5 = 0.567


def test_through_python_reports_both_sizes(repo):
    """The shape of the output, not the machine's speed: every cell a positive number with its
    range, or, for the engine's time and the ratio, the words ``too noisy`` (which a loaded
    machine may print); never a negative time."""
    out = subprocess.run(
        [sys.executable, str(repo / "benches" / "python" / "through_python.py"), "--rounds", "2", "--steps", "100",
         "60", "257"],
        check=True, capture_output=True, text=True).stdout.splitlines()
    assert out[0].startswith("n,engine_ns_per_update,numpy_ns_per_update,numpy_over_engine")
    rows = [line.split(",") for line in out[1:]]
    assert [r[0] for r in rows] == ["60", "257"]
    cell = re.compile(r"^(\d+(\.\d+)?)( \((\d+(\.\d+)?)-(\d+(\.\d+)?)\))?$")
    for r in rows:
        assert len(r) == 4, r
        engine, numpy, ratio = r[1:]
        assert cell.match(numpy) and float(numpy.split(" ")[0]) > 0, r
        if engine == "too noisy":
            assert ratio == "too noisy", r
        else:
            for c in (engine, ratio):
                m = cell.match(c)
                assert m, r
                assert float(m.group(1)) > 0, r


def test_through_python_rejects_bad_arguments(repo):
    script = str(repo / "benches" / "python" / "through_python.py")
    for args in (["--rounds", "0", "60"], ["0"]):
        r = subprocess.run([sys.executable, script, *args], capture_output=True, text=True)
        assert r.returncode == 2, args
        assert "must be at least 1" in r.stderr
