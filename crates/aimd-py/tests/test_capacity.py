"""Capacities that move: the module and aimd-cli give the same numbers and the same settling
measures, the Engine follows the same schedule, results pickle with their tracking, and a
constant schedule is no schedule."""

from __future__ import annotations

import csv
import json
import pickle
import subprocess

import numpy as np
import pytest

import aimd

HEAD = "".join(
    f"[[resources]]\nname = {r.name!r}\ncapacity = {r.capacity!r}\nalpha = {r.alpha!r}\nbeta = {r.beta!r}\n"
    f"gamma_norm = {r.gamma_norm!r}\n\n"
    for r in aimd.Resource.paper()
) + "[agents]\ntourist = { count = 60, seed = 2 }\n\n[defaults]\nsteps = 3000\nrecord_every = 20\n"

SCENARIO = HEAD + """
[capacity]
change = [{ step = 1000, scale = 0.7 }]
ramp = [{ from = 2000, to = 2500, value = [30, 18, 24] }]
periodic = { period = 400, amplitude = [0.1, 0.0, 0.05] }
band = 0.15

[[runs]]
name = "d"
averaging = { kind = "exponential", weight = 0.01 }

[[runs]]
name = "s"
algorithm = "stochastic"
seed = 4
delay = 2
control = { policy = "integral", gain = 0.01 }
"""


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: [r[k] for r in rows] for k in rows[0]}


@pytest.fixture(scope="module")
def cli_out(cli, tmp_path_factory):
    d = tmp_path_factory.mktemp("capacity")
    path = d / "s.toml"
    path.write_text(SCENARIO)
    out = d / "out"
    proc = subprocess.run([cli, "run", str(path), "--out", str(out), "--quiet"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return path, out


@pytest.mark.parametrize("run", ["d", "s"])
def test_the_module_and_the_cli_agree(cli_out, run):
    path, out = cli_out
    r = aimd.simulate(aimd.Scenario.from_toml(path), run=run)
    ts = read_csv(out / run / "timeseries.csv")
    assert list(ts) == aimd.TIMESERIES_COLUMNS + aimd.CAPACITY_COLUMNS
    for col in list(ts):
        if col != "resource":
            np.testing.assert_array_equal(np.array(ts[col], dtype=float), r.timeseries[col].astype(float), err_msg=col)
    summary = json.loads((out / run / "summary.json").read_text())
    cap, t = summary["capacity"], r.tracking
    assert cap["band"] == t["band"] == 0.15
    assert cap["mean_distance"] == t["mean_distance"]
    assert [c["start"] for c in cap["changes"]] == t["start"].tolist() == [1000, 2000]
    assert [c["end"] for c in cap["changes"]] == t["end"].tolist() == [1000, 2500]
    settle = [np.nan if c["settle_steps"] is None else c["settle_steps"] for c in cap["changes"]]
    np.testing.assert_array_equal(settle, t["settle_steps"])
    np.testing.assert_array_equal([c["overshoot"] for c in cap["changes"]], t["overshoot"])
    steps = [[np.nan if s is None else s for s in c["overshoot_steps"]] for c in cap["changes"]]
    np.testing.assert_array_equal(steps, t["overshoot_steps"])
    assert cap["last"] == r.series["capacity"][-1].tolist()
    # The capacity in force: the drop, the profile on top, the ramp's end.
    c = r.series["capacity"]
    k = r.series["step"]
    i = int(np.flatnonzero(k == 1200)[0])
    phase = np.sin(2 * np.pi * (1200 % 400) / 400)
    np.testing.assert_allclose(c[i], [32 * 0.7 * (1 + 0.1 * phase), 20 * 0.7, 25 * 0.7 * (1 + 0.05 * phase)], rtol=1e-15)
    assert c[int(np.flatnonzero(k == 2600)[0])][1] == 18.0


def test_an_engine_follows_the_same_schedule_as_simulate(paper):
    cap = {"change": [{"step": 50, "scale": 0.6}], "periodic": {"period": 30, "amplitude": 0.2}}
    r = aimd.simulate(paper, steps=200, optimum=False, capacity=cap, trace=[5])
    e = aimd.Engine(paper, capacity=cap)
    e.step(200)
    np.testing.assert_array_equal(e.average, r.average)
    np.testing.assert_array_equal(e.events, r.events)
    # An engine has no last step: a change past any run's length is fine there.
    far = aimd.Engine(paper, capacity={"change": [{"step": 10**12, "scale": 0.5}]})
    assert far.step(10) == 10


def test_a_result_pickles_with_its_tracking(paper):
    r = aimd.simulate(paper, steps=600, record_every=10, capacity={"change": [{"step": 300, "scale": 0.8}]})
    back = pickle.loads(pickle.dumps(r))
    assert back.tracking.keys() == r.tracking.keys()
    for k, v in r.tracking.items():
        np.testing.assert_array_equal(back.tracking[k], v)
    assert not back.tracking["overshoot"].flags.writeable
    np.testing.assert_array_equal(back.series["capacity"], r.series["capacity"])


def test_a_constant_schedule_is_no_schedule(paper):
    plain = aimd.simulate(paper, steps=500, record_every=10)
    held = aimd.simulate(paper, steps=500, record_every=10, capacity={"change": [{"step": 100, "scale": 1.0}]})
    assert held.tracking is None and plain.tracking is None
    assert list(held.timeseries) == list(plain.timeseries)
    for k in plain.timeseries:
        np.testing.assert_array_equal(held.timeseries[k], plain.timeseries[k])
    np.testing.assert_array_equal(held.average, plain.average)


def test_a_trace_is_read_relative_to_the_current_directory(paper, tmp_path, monkeypatch):
    (tmp_path / "c.csv").write_text("step,RAM,CPU,disk\n0,32,20,25\n100,16,10,12.5\n")
    monkeypatch.chdir(tmp_path)
    r = aimd.simulate(paper, steps=200, record_every=50, capacity={"trace": "c.csv"})
    assert r.series["capacity"][-1].tolist() == [16.0, 10.0, 12.5]
    (tmp_path / "bad.csv").write_text("step,RAM,CPU,disk\n0,32,20,25\n100,16,0,12.5\n")
    with pytest.raises(aimd.ScenarioError, match=r"bad.csv:3: column 3 \(CPU\): 0 is not a finite capacity > 0"):
        aimd.simulate(paper, steps=200, capacity={"trace": "bad.csv"})
