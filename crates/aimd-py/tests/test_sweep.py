"""aimd.sweep: many runs in parallel, the same numbers as the runs alone, one long table;
and the CLI's Parquet tables read by pandas (pyarrow) and polars."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import aimd


def with_threshold(s: aimd.Scenario, gamma: float) -> aimd.Scenario:
    res = [aimd.Resource(r.name, r.capacity, r.alpha, r.beta, r.gamma_norm, threshold=gamma) for r in s.resources]
    return aimd.Scenario(res, s.agents)


def test_a_sweep_run_equals_simulate_alone(paper: aimd.Scenario) -> None:
    r = aimd.sweep(
        paper,
        {"threshold": [1.0, 0.97], "delay": [1, 2]},
        seeds=[5, 6],
        algorithm="stochastic",
        steps=600,
        record_every=300,
    )
    assert (r.n_runs, r.runs_done, r.complete) == (8, 8, True)
    assert r.settings == ["threshold", "delay", "seed"]
    assert r.setting_columns == ["threshold_set", "delay", "seed"]
    t = r.table
    assert len(t["run"]) == 8 * 2 * 3
    # Run 5: threshold 0.97, delay 1, seed 6 (first setting slowest, seeds innermost).
    rows = t["run"] == 5
    assert set(t["threshold_set"][rows]) == {0.97}
    assert set(t["delay"][rows]) == {1} and set(t["seed"][rows]) == {6}
    alone = aimd.simulate(with_threshold(paper, 0.97), "stochastic", steps=600, seed=6, record_every=300)
    for col in ["step", "total_demand", "events", "cost_average", "mean_rel_distance", "threshold"]:
        np.testing.assert_array_equal(t[col][rows], alone.timeseries[col], err_msg=col)
    assert r.reference is not None
    np.testing.assert_array_equal(r.reference.prices, alone.prices)


def test_thread_count_does_not_change_the_numbers(paper: aimd.Scenario) -> None:
    kw = dict(seeds=6, algorithm="stochastic", steps=400, record_every=400, optimum=False)
    a = aimd.sweep(paper, {"loss_rate": [0.0, 0.1]}, threads=1, **kw)
    b = aimd.sweep(paper, {"loss_rate": [0.0, 0.1]}, threads=2, **kw)
    for col in aimd.TIMESERIES_COLUMNS:
        if col == "resource":
            assert list(a.table[col]) == list(b.table[col])
        else:
            np.testing.assert_array_equal(a.table[col], b.table[col], err_msg=col)
    assert np.isnan(a.table["mean_rel_distance"]).all(), "no optimum: no distances"
    assert a.reference is None


def test_points_progress_and_pandas(paper: aimd.Scenario) -> None:
    calls: list[tuple[int, int]] = []
    r = aimd.sweep(
        paper,
        points=[{"algorithm": "d-aimd", "alpha.RAM": 0.02}, {"alpha.RAM": 0.03, "algorithm": "s-aimd"}],
        seeds=3,
        steps=300,
        record_every=300,
        progress=lambda done, total: calls.append((done, total)),
    )
    assert calls and calls[-1] == (6, 6)
    assert all(t == 6 for _, t in calls) and [d for d, _ in calls] == sorted(d for d, _ in calls)
    df = r.to_pandas()
    assert list(df.columns[:4]) == ["run", "algorithm", "alpha.RAM", "seed"]
    assert df.groupby("algorithm")["run"].nunique().to_dict() == {"deterministic": 3, "stochastic": 3}
    assert len(df) == 6 * 3


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"grid": {"gamma": [1.0]}}, "sweep setting = \"gamma\""),
        ({"grid": {"delay": [1.5]}}, "sweep.grid.delay = 1.5"),
        ({"grid": {"threshold": [1.0, 2.0]}}, "resources[0].threshold = 2"),
        ({"grid": {"delay": [1]}, "points": [{"delay": 1}]}, "not both"),
        ({"points": [{"delay": 1}, {"seed": 1}]}, "points[1]"),
        ({"seeds": 0}, "seeds = 0"),
        # A count is checked before its seeds are made (10**12 of them would abort the process).
        ({"seeds": 10**12}, "seeds = 1000000000000 is out of range: expected a count of at most 10000000 (a sweep has "
         "at most 10000000 runs)"),
        ({"grid": {"delay": [1, 2]}, "seeds": 6_000_000}, "sweep = 12000000 runs (2 delay x 6000000 seed) is out of "
         "range"),
        ({}, "nothing to sweep"),
        ({"seeds": 2, "progress": 3}, "progress must be"),
    ],
)
def test_bad_sweeps_raise_scenario_errors(paper: aimd.Scenario, kwargs: dict, message: str) -> None:
    with pytest.raises(aimd.ScenarioError, match=None) as e:
        aimd.sweep(paper, steps=10, **kwargs)
    assert message in str(e.value)


def test_optimum_argument_is_read_as_simulate_reads_it(paper: aimd.Scenario) -> None:
    # One reader of optimum= for simulate, sweep and predict_events: the same errors.
    other = aimd.optimum(aimd.Scenario(aimd.Resource.paper(), aimd.Agents.tourist(10)))
    for call in (aimd.simulate, aimd.sweep, aimd.predict_events):
        kw = {"seeds": 1} if call is aimd.sweep else {}
        with pytest.raises(aimd.ScenarioError, match="optimum was computed for 10 agents and 3 resources"):
            call(paper, steps=10, optimum=other, **kw)
        with pytest.raises(aimd.ScenarioTypeError, match=r"optimum = 3\.0 \(float\) has the wrong type"):
            call(paper, steps=10, optimum=3.0, **kw)
        with pytest.raises(aimd.ScenarioError, match='optimum = "best" is out of range'):
            call(paper, steps=10, optimum="best", **kw)
    # A given optimum is the sweep's reference, not solved again.
    mine = aimd.optimum(paper)
    r = aimd.sweep(paper, seeds=1, steps=10, optimum=mine)
    assert r.reference is mine


def test_cli_parquet_reads_in_pandas_and_polars(cli: str, repo, tmp_path) -> None:
    pd = pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    scenario = repo / "tests" / "data" / "small.toml"
    for fmt in ["csv", "parquet"]:
        subprocess.run([cli, "run", str(scenario), "-o", str(tmp_path / fmt), "-q", "--format", fmt], check=True)
    for table in ["agents", "timeseries", "traces"]:
        a = pd.read_csv(tmp_path / "csv" / "det" / f"{table}.csv")
        b = pd.read_parquet(tmp_path / "parquet" / "det" / f"{table}.parquet")
        assert list(a.columns) == list(b.columns)
        pd.testing.assert_frame_equal(a, b, check_dtype=False, check_exact=True)
    subprocess.run([cli, "run", str(repo / "tests" / "data" / "sweep.toml"), "-o", str(tmp_path / "sw"), "-q",
                    "--format", "parquet"], check=True)
    sw = pd.read_parquet(tmp_path / "sw" / "sweep.parquet")
    assert sw["run"].nunique() == 12 and "threshold_set" in sw.columns
    pl = pytest.importorskip("polars")
    p = pl.read_parquet(tmp_path / "sw" / "sweep.parquet")
    assert p.height == len(sw) and p.columns == list(sw.columns)
    assert p["total_demand"].to_list() == sw["total_demand"].tolist()


def test_the_sweep_example_runs(repo) -> None:
    out = subprocess.run(
        [sys.executable, str(repo / "examples" / "sweep.py"), "--steps", "1000"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    assert out.startswith("50 runs of 1000 steps in "), out
    assert "stochastic" in out and "0.95" in out
