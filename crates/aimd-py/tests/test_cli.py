"""The module gives the same numbers as the aimd-cli binary for the same scenario file."""

from __future__ import annotations

import csv
import json
import subprocess

import numpy as np
import pytest

import aimd

SCENARIO = """
[[resources]]
name = "RAM"
capacity = 32
alpha = 0.025
beta = 0.7
gamma_norm = 0.011111111111111112

[[resources]]
name = "CPU"
capacity = 20
alpha = 0.02
beta = 0.85
gamma_norm = 0.011111111111111112

[[resources]]
name = "disk"
capacity = 25
alpha = 0.0225
beta = 0.75
gamma_norm = 0.011111111111111112
threshold = 0.95

[agents]
tourist = { count = 30, seed = 3 }

[defaults]
steps = 1500
record_every = 50
trace = [4, 17]

[[runs]]
name = "d"
algorithm = "deterministic"

[[runs]]
name = "s"
algorithm = "stochastic"
seed = 7
delay = 2

[[runs]]
name = "c"
algorithm = "classic"
optimum = false
"""


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: [r[k] for r in rows] for k in rows[0]}


def as_float(values):
    return np.array([float(v) if v != "" else np.nan for v in values])


@pytest.fixture(scope="module")
def cli_run(cli, tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    path = d / "scenario.toml"
    path.write_text(SCENARIO)
    out = d / "out"
    proc = subprocess.run([cli, "run", str(path), "--out", str(out), "--quiet"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return path, out


@pytest.mark.parametrize("run", ["d", "s", "c"])
def test_identical_to_cli(cli_run, run):
    path, out = cli_run
    scenario = aimd.Scenario.from_toml(path)
    assert list(scenario.runs) == ["d", "s", "c"]
    r = aimd.simulate(scenario, run=run)
    summary = json.loads((out / run / "summary.json").read_text())
    assert summary["algorithm"] == r.algorithm and summary["steps"] == r.steps
    assert summary["events"] == r.events.tolist()
    assert summary["lambda_clamped"] == r.lambda_clamped.tolist()
    if run == "c":
        assert summary["optimum"] is None and r.reference is None
    else:
        assert summary["optimum"]["objective"] == r.reference.objective
        assert summary["optimum"]["prices"] == r.prices.tolist()

    ts = read_csv(out / run / "timeseries.csv")
    assert list(ts) == aimd.TIMESERIES_COLUMNS
    assert ts["resource"] == r.timeseries["resource"].tolist()
    for col in aimd.TIMESERIES_COLUMNS:
        if col == "resource":
            continue
        np.testing.assert_array_equal(as_float(ts[col]), r.timeseries[col].astype(float), err_msg=col)

    ag = read_csv(out / run / "agents.csv")
    n, m = r.average.shape
    idx = (np.array(ag["agent"], dtype=int), np.array([r.resources.index(x) for x in ag["resource"]]))
    assert len(idx[0]) == n * m
    for col, arr in [("demand", r.demand), ("average", r.average), ("gradient", r.gradient)]:
        np.testing.assert_array_equal(as_float(ag[col]), arr[idx], err_msg=col)
    if r.optimum is not None:
        np.testing.assert_array_equal(as_float(ag["optimum"]), r.optimum[idx])

    tr = read_csv(out / run / "traces.csv")
    agents = np.array(tr["agent"], dtype=int)
    for a in (4, 17):
        rows = agents == a
        steps = np.array(tr["step"], dtype=int)[rows]
        res = np.array([r.resources.index(x) for x in np.array(tr["resource"])[rows]])
        t = r.traces[a]
        np.testing.assert_array_equal(as_float(np.array(tr["average"])[rows]), t.average[steps, res])
        np.testing.assert_array_equal(as_float(np.array(tr["demand"])[rows]), t.demand[steps, res])


def test_cli_and_module_reject_the_same_file(cli, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(SCENARIO.replace("beta = 0.85", "beta = 1.85"))
    proc = subprocess.run([cli, "validate", str(path)], capture_output=True, text=True)
    assert proc.returncode != 0
    with pytest.raises(aimd.ScenarioError) as e:
        aimd.Scenario.from_toml(path)
    assert str(e.value) in proc.stderr
