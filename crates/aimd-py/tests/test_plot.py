"""aimd.plot: every figure type draws the expected axes and lines (Agg backend)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import aimd  # noqa: E402
import aimd.plot  # noqa: E402


@pytest.fixture(scope="module")
def pair():
    s = aimd.Scenario.paper(seed=1)
    d = aimd.simulate(s, "deterministic", steps=1200, record_every=1, trace=[42, 7])
    st = aimd.simulate(s, "stochastic", steps=1200, record_every=1, trace=[42, 7], optimum=d.reference)
    return d, st


def lines(ax):
    return ax.get_lines()


def check_saves(fig, tmp_path):
    path = tmp_path / "fig.png"
    fig.savefig(path)
    assert path.stat().st_size > 1000


def test_derivative_profiles(pair, tmp_path):
    d, _ = pair
    fig = aimd.plot.derivative_profiles(d)
    assert len(fig.axes) == 3
    for j, ax in enumerate(fig.axes):
        assert ax.get_title().startswith(d.resources[j])
        ls = lines(ax)
        assert len(ls) == 4  # mean, two traced agents, price
        np.testing.assert_array_equal(ls[1].get_ydata(), d.traces[42].gradient[:, j])
        assert ls[-1].get_ydata()[0] == d.prices[j]
        assert len(ax.collections) == 1  # the min-max band
    check_saves(fig, tmp_path)


def test_average_allocations(pair):
    d, _ = pair
    fig = aimd.plot.average_allocations(d)
    assert len(fig.axes) == 3
    ls = lines(fig.axes[1])
    assert len(ls) == 4  # two agents + two x* levels
    np.testing.assert_array_equal(ls[0].get_ydata(), d.traces[42].average[:, 1])
    untraced = aimd.simulate(aimd.Scenario.paper(1), steps=200)
    fig = aimd.plot.average_allocations(untraced)
    assert [len(lines(ax)) for ax in fig.axes] == [2, 2, 2]
    assert len(lines(fig.axes[0])[0].get_xdata()) == 60


def test_distance_and_cost_ratio(pair):
    d, st = pair
    fig = aimd.plot.distance_to_optimum(d)
    assert len(fig.axes) == 2 and all(len(lines(ax)) == 3 for ax in fig.axes)
    assert fig.axes[0].get_yscale() == "log"
    fig = aimd.plot.cost_ratio(d, st)
    (ax,) = fig.axes
    labels = [line.get_label() for line in lines(ax)]
    assert labels == ["D-AIMD", "S-AIMD", "optimum"]
    np.testing.assert_array_equal(lines(ax)[0].get_ydata(), d.timeseries["cost_ratio"][::3])
    with pytest.raises(ValueError, match="needs a run with the reference optimum"):
        aimd.plot.cost_ratio(aimd.simulate(aimd.Scenario.paper(1), steps=100, optimum=False))


def test_total_demand_and_sum_of_averages(pair):
    d, _ = pair
    fig = aimd.plot.total_demand(d, last=50)
    assert len(fig.axes) == 3
    demand, cap = lines(fig.axes[0])
    assert len(demand.get_xdata()) == 50 and demand.get_xdata()[-1] == 1200
    assert cap.get_ydata()[0] == 32.0
    fig = aimd.plot.sum_of_averages(d)
    assert [len(lines(ax)) for ax in fig.axes] == [2, 2, 2]
    assert lines(fig.axes[2])[1].get_ydata()[0] == 25.0
    with pytest.raises(ValueError, match="last = 0"):
        aimd.plot.total_demand(d, last=0)


def test_a_moving_capacity_is_drawn_as_it_moved(paper):
    r = aimd.simulate(paper, steps=400, record_every=1, capacity={"change": [{"step": 200, "scale": 0.5}]})
    demand, cap = lines(aimd.plot.total_demand(r, last=300).axes[0])
    np.testing.assert_array_equal(cap.get_xdata(), demand.get_xdata())
    assert cap.get_ydata()[0] == 32.0 and cap.get_ydata()[-1] == 16.0
    soa, cap = lines(aimd.plot.sum_of_averages(r).axes[1])
    np.testing.assert_array_equal(cap.get_ydata(), r.series["capacity"][:, 1])
    assert "C_j(k)" in cap.get_label()


def test_comparisons(pair):
    d, st = pair
    fig = aimd.plot.compare_resources(d, st)
    assert len(fig.axes) == 3 and all(len(lines(ax)) == 2 for ax in fig.axes)
    fig = aimd.plot.compare_agent(d, st, agent=42)
    assert len(fig.axes) == 3 and all(len(lines(ax)) == 3 for ax in fig.axes)
    np.testing.assert_array_equal(lines(fig.axes[0])[1].get_ydata(), st.traces[42].average[:, 0])
    with pytest.raises(ValueError, match="agent 5 was not traced"):
        aimd.plot.compare_agent(d, st, agent=5)
    fig = aimd.plot.average_difference(d, st)
    left, right = fig.axes
    assert len(lines(left)) == 2 * 3 and len(lines(right)) == 3
    np.testing.assert_array_equal(lines(right)[0].get_ydata(), np.abs(d.average - st.average)[:, 0])
    fig = aimd.plot.social_cost(d, st)
    assert [line.get_label() for line in lines(fig.axes[0])][:2] == ["D-AIMD", "S-AIMD"]
    other = aimd.simulate(aimd.Scenario(aimd.Resource.paper(), aimd.Agents.tourist(5)), steps=10)
    with pytest.raises(ValueError, match="different scenarios"):
        aimd.plot.compare_resources(d, other)


FUNCTIONS = [name for name in aimd.plot.__all__ if callable(getattr(aimd.plot, name))]


def test_figures_are_managed_by_pyplot(pair):
    import matplotlib.pyplot as plt

    d, st = pair
    fig = aimd.plot.cost_ratio(d, st)
    assert plt.fignum_exists(fig.number) and plt.gcf() is fig
    # A figure outside pyplot has no manager: its show() raises AttributeError.
    fig.show()  # Agg shows nothing, without error
    plt.close(fig)
    assert not plt.fignum_exists(fig.number)


@pytest.mark.parametrize("name", FUNCTIONS)
def test_every_function_takes_ax(name):
    import inspect

    assert "ax" in inspect.signature(getattr(aimd.plot, name)).parameters


def test_ax_composes_figures(pair):
    import matplotlib.pyplot as plt

    d, st = pair
    fig, grid = plt.subplots(3, 3)
    assert aimd.plot.derivative_profiles(d, ax=grid[0]) is fig
    assert aimd.plot.compare_agent(d, st, agent=42, ax=grid[1]) is fig
    assert aimd.plot.cost_ratio(d, st, ax=grid[2, 0]) is fig
    assert aimd.plot.distance_to_optimum(d, ax=grid[2, 1:]) is fig
    assert len(fig.axes) == 9
    np.testing.assert_array_equal(lines(grid[1, 2])[1].get_ydata(), st.traces[42].average[:, 2])
    assert [line.get_label() for line in lines(grid[2, 0])] == ["D-AIMD", "S-AIMD", "optimum"]
    assert len(lines(grid[2, 2])) == 3  # the right panel of distance_to_optimum
    # One resource into one axes, by name or index; subfigures return their root figure.
    sub = plt.figure().subfigures(1, 2)
    ax = sub[1].subplots()
    root = aimd.plot.sum_of_averages(d, resource="CPU", ax=ax)
    assert root is sub[1].figure and ax.get_title() == "CPU"
    assert lines(ax)[1].get_ydata()[0] == 20.0
    ax = plt.figure().subplots()
    aimd.plot.compare_derivatives(d, st, resource=2, ax=ax)
    assert ax.get_title().startswith("disk")
    with pytest.raises(ValueError, match=r"ax= has 2 item\(s\): expected 3"):
        aimd.plot.derivative_profiles(d, ax=grid[0, :2])
    with pytest.raises(ValueError, match="resource = 'GPU' is not one of"):
        aimd.plot.total_demand(d, resource="GPU")
    with pytest.raises(ValueError, match="resource = 3 is out of range"):
        aimd.plot.average_allocations(d, resource=3)


def test_axes_carry_units(pair):
    d, st = pair
    fig = aimd.plot.derivative_profiles(d)
    assert [ax.get_ylabel().rsplit("[", 1)[1] for ax in fig.axes] == ["cost per GB]", "cost per GHz]", "cost per 10 GB]"]
    fig = aimd.plot.compare_agent(d, st, units={"RAM": "MiB"})
    assert fig.axes[0].get_ylabel().endswith("[MiB]") and "[" not in fig.axes[1].get_ylabel()
    fig = aimd.plot.distance_to_optimum(d)
    assert fig.axes[0].get_ylabel() == "[resource units: GB, GHz, 10 GB]"
    assert aimd.plot.UNITS == {"RAM": "GB", "CPU": "GHz", "disk": "10 GB"}


def test_total_demand_warns_when_records_miss_steps(pair):
    d, _ = pair
    aimd.plot.total_demand(d, last=50)  # every step recorded: no warning (warnings are errors here)
    sparse = aimd.simulate(aimd.Scenario.paper(seed=1), steps=1200, record_every=10)
    with pytest.warns(UserWarning, match=r"only 5 of the last 50 steps were recorded .* every 10 steps"):
        fig = aimd.plot.total_demand(sparse, last=50)
    assert len(lines(fig.axes[0])[0].get_xdata()) == 5
    short = aimd.simulate(aimd.Scenario.paper(seed=1), steps=30, record_every=1)
    aimd.plot.total_demand(short, last=50)  # a run shorter than the window, every step: no warning


def test_python_md_lists_every_plot_function(repo):
    text = (repo / "docs" / "python.md").read_text()
    missing = [name for name in FUNCTIONS if f"{name}(" not in text]
    assert missing == []
