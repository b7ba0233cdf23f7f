"""The paper's figures (docs/model.md section 5) from simulation results.

Needs matplotlib (``pip install "aimd-alloc[plot]"``). Every function takes one or two
:class:`aimd.SimulationResult` objects and returns the :class:`matplotlib.figure.Figure` it
drew on. Figures are made with :mod:`matplotlib.pyplot`, so ``plt.show()`` shows them,
``fig.show()`` works and ``plt.close(fig)`` frees one; nothing is saved (call
``fig.savefig(...)``). To compose figures, pass ``ax=``: one :class:`~matplotlib.axes.Axes`
per panel the function draws (a single Axes for one panel, a sequence otherwise), and the
function draws there instead of making a figure; per-resource functions take
``resource=`` (an index or a name) to draw one resource only. Axis labels carry each
resource's unit from ``units=`` (a mapping from resource name to unit), by default from
:data:`UNITS`, the units of the paper's resources.

The functions read the recorded ``timeseries`` (record often, e.g. ``record_every=10``, for
smooth curves) and, for per-agent curves, the ``traces`` (``trace=[42]``).

Example:
    >>> import aimd
    >>> import matplotlib.pyplot as plt
    >>> s = aimd.Scenario.paper(seed=1)
    >>> d = aimd.simulate(s, "deterministic", steps=3000, record_every=10, trace=[42])
    >>> st = aimd.simulate(s, "stochastic", steps=3000, record_every=10, trace=[42],
    ...                    optimum=d.reference)
    >>> fig = aimd.plot.cost_ratio(d, st)
    >>> fig.savefig("cost_ratio.png")  # doctest: +SKIP
    >>> fig, (left, right) = plt.subplots(1, 2)
    >>> _ = aimd.plot.compare_agent(d, st, agent=42, resource="CPU", ax=left)
    >>> _ = aimd.plot.social_cost(d, st, ax=right)
    >>> plt.close("all")

===============================  ==============================================================
function                         figure
===============================  ==============================================================
``derivative_profiles(r)``       derivatives at the averages per resource: consensus (Fig. 1)
``average_allocations(r)``       running averages of the traced agents against ``x*``
``distance_to_optimum(r)``       ``|xbar - x*|`` per resource over time
``cost_ratio(r, ...)``           ``sum f(xbar) / sum f(x*)`` over time
``total_demand(r, last=50)``     total demand over the last steps against capacity (overshoot)
``sum_of_averages(r)``           ``sum_i xbar_ij`` against ``C_j``
``compare_resources(d, s)``      D-AIMD against S-AIMD per resource (distance to ``x*``)
``compare_agent(d, s, agent)``   D-AIMD against S-AIMD for one agent's averages
``average_difference(d, s)``     ``|xbar_D - xbar_S|`` over time (traced agents) and at the end
``social_cost(r, ...)``          social cost of the averages over time
``compare_derivatives(d, s)``    D-AIMD against S-AIMD: derivative bands per resource (Fig. 3)
``difference_histogram(d, s)``   distribution of ``|xbar_D - xbar_S|`` at the last step
===============================  ==============================================================

Each algorithm has one colour in every figure (D-AIMD blue, S-AIMD orange, classic green).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Union

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from . import SimulationResult

__all__ = [
    "UNITS",
    "derivative_profiles",
    "average_allocations",
    "distance_to_optimum",
    "cost_ratio",
    "total_demand",
    "sum_of_averages",
    "compare_resources",
    "compare_agent",
    "average_difference",
    "social_cost",
    "compare_derivatives",
    "difference_histogram",
]

#: The units of the paper's resources (docs/model.md section 5), by resource name: the
#: default ``units=`` of every function. Resources not named here get no unit in labels.
UNITS: Mapping[str, str] = {"RAM": "GB", "CPU": "GHz", "disk": "10 GB"}

#: What ``ax=`` takes: one Axes (a function drawing one panel) or one per panel.
AxesArg = Union["Axes", Sequence["Axes"], None]

_LABELS = {"deterministic": "D-AIMD", "stochastic": "S-AIMD", "classic": "classic AIMD"}
_COLORS = {"deterministic": "C0", "stochastic": "C1", "classic": "C2"}


def _pyplot() -> Any:
    try:
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError('aimd.plot needs matplotlib: pip install "aimd-alloc[plot]"') from e
    return plt


def _figure(ncols: int = 1, nrows: int = 1, width: float = 4.2, height: float = 3.2) -> tuple[Figure, list[Axes]]:
    """A new pyplot-managed figure with ``nrows x ncols`` axes (constrained layout)."""
    plt = _pyplot()
    fig = plt.figure(figsize=(width * ncols, height * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, list(axes.ravel())


def _root_figure(ax: Axes) -> Figure:
    """The figure that owns ``ax``, through any subfigures."""
    from matplotlib.figure import Figure

    fig: Any = ax.figure
    while not isinstance(fig, Figure):
        fig = fig.figure
    return fig


def _axes(ax: AxesArg, count: int, what: str, width: float = 4.2) -> tuple[Figure, list[Axes]]:
    """The ``count`` axes to draw on: the caller's ``ax`` or a new figure's, side by side."""
    if ax is None:
        return _figure(count, width=width)
    from matplotlib.axes import Axes

    axes = [ax] if isinstance(ax, Axes) else list(np.asarray(ax, dtype=object).ravel())
    if len(axes) != count or not all(isinstance(a, Axes) for a in axes):
        raise ValueError(f"{what}: ax= has {len(axes)} item(s): expected {count} matplotlib Axes (one per panel)")
    return _root_figure(axes[0]), axes


def _resources(result: SimulationResult, resource: int | str | None, what: str) -> list[int]:
    """Indices of the resources to draw: all, or the one named or numbered by ``resource``."""
    names = list(result.resources)
    if resource is None:
        return list(range(len(names)))
    if isinstance(resource, str):
        if resource not in names:
            raise ValueError(f"{what}: resource = {resource[:40]!r} is not one of {names}")
        return [names.index(resource)]
    if not 0 <= int(resource) < len(names):
        raise ValueError(f"{what}: resource = {resource} is out of range: expected 0..{len(names) - 1} or a name")
    return [int(resource)]


def _unit(name: str, units: Mapping[str, str] | None) -> str | None:
    return (UNITS if units is None else units).get(name)


def _with_unit(label: str, name: str, units: Mapping[str, str] | None, template: str = "{u}") -> str:
    """``label [unit]`` (with the unit put into ``template``), or ``label`` when unknown."""
    u = _unit(name, units)
    return label if u is None else f"{label} [{template.format(u=u)}]"


def _label(r: SimulationResult) -> str:
    return _LABELS.get(r.algorithm, r.algorithm)


def _color(r: SimulationResult) -> str:
    return _COLORS.get(r.algorithm, "C3")


def _column(r: SimulationResult, name: str, j: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(steps, values) of a timeseries column for resource j (or the first resource's rows
    for per-step columns)."""
    w = r.series
    v = w[name]
    return w["step"], (v if v.ndim == 1 else v[:, 0 if j is None else j])


def _capacity_line(a: Axes, r: SimulationResult, j: int, keep: np.ndarray | None = None) -> None:
    """Resource ``j``'s capacity on ``a``: the constant ``C_j``, or ``C_j(k)`` at the recorded
    steps when the run's capacities moved (``capacity=``)."""
    if "capacity" not in r.series:
        a.axhline(r.capacities[j], color="k", ls="--", lw=0.8, label="capacity $C_j$")
        return
    k, c = _column(r, "capacity", j)
    if keep is not None:
        k, c = k[keep], c[keep]
    a.plot(k, c, color="k", ls="--", lw=0.8, drawstyle="steps-post", label="capacity $C_j(k)$")


def _need_optimum(r: SimulationResult, what: str) -> None:
    if r.optimum is None:
        raise ValueError(f"{what} needs a run with the reference optimum (simulate(..., optimum=True))")


def _need_traces(r: SimulationResult, what: str) -> None:
    if not r.traces:
        raise ValueError(f"{what} needs traced agents (simulate(..., trace=[42]))")


_DERIVATIVE = r"$\partial f_i / \partial x_{ij}(\bar x_i(k))$"


def derivative_profiles(
    result: SimulationResult,
    *,
    resource: int | str | None = None,
    ax: AxesArg = None,
    units: Mapping[str, str] | None = None,
) -> Figure:
    """Derivatives ``grad_j f_i(xbar_i(k))`` per resource: the min-max band and mean over
    all agents, each traced agent's curve and the optimum's price ``mu_j`` (consensus of
    derivatives). One axes per resource.

    Example:
        >>> fig = aimd.plot.derivative_profiles(aimd.simulate(s, steps=5000, trace=[42]))
    """
    idx = _resources(result, resource, "derivative_profiles")
    fig, axes = _axes(ax, len(idx), "derivative_profiles")
    for j, a in zip(idx, axes):
        k, lo = _column(result, "grad_min", j)
        _, hi = _column(result, "grad_max", j)
        _, mean = _column(result, "grad_mean", j)
        a.fill_between(k, lo, hi, color=_color(result), alpha=0.25, label=f"{_label(result)}: all agents (min-max)")
        a.plot(k, mean, color=_color(result), label="mean")
        for i, t in result.traces.items():
            a.plot(np.arange(t.gradient.shape[0]), t.gradient[:, j], color="C4", lw=0.8, label=f"agent {i}")
        if result.prices is not None:
            a.axhline(result.prices[j], color="k", ls="--", lw=0.8, label="price $\\mu_j$")
        name = result.resources[j]
        a.set_title(f"{name}: derivatives at the averages")
        a.set_xlabel("step k")
        a.set_ylabel(_with_unit(_DERIVATIVE, name, units, "cost per {u}"))
        a.legend(fontsize="small")
    return fig


def average_allocations(
    result: SimulationResult,
    *,
    resource: int | str | None = None,
    ax: AxesArg = None,
    units: Mapping[str, str] | None = None,
) -> Figure:
    """Running averages ``xbar_ij(k)`` of the traced agents, with their ``x*_ij`` dashed
    (when the run had an optimum). Without traces: the final averages of every agent
    against ``x*`` (markers). One axes per resource.

    Example:
        >>> fig = aimd.plot.average_allocations(aimd.simulate(s, steps=5000, trace=[3, 42]))
    """
    idx = _resources(result, resource, "average_allocations")
    fig, axes = _axes(ax, len(idx), "average_allocations")
    for j, a in zip(idx, axes):
        if result.traces:
            for i, t in result.traces.items():
                (line,) = a.plot(np.arange(t.average.shape[0]), t.average[:, j], label=f"agent {i}")
                if result.optimum is not None:
                    a.axhline(result.optimum[i, j], color=line.get_color(), ls="--", lw=0.8)
            a.set_xlabel("step k")
        else:
            agents = np.arange(result.n_agents)
            a.plot(agents, result.average[:, j], "o", ms=3, label=r"$\bar x_{ij}(K)$")
            if result.optimum is not None:
                a.plot(agents, result.optimum[:, j], "x", ms=4, label=r"$x^*_{ij}$")
            a.set_xlabel("agent i")
        name = result.resources[j]
        a.set_title(f"{name}: average allocation")
        a.set_ylabel(_with_unit(r"$\bar x_{ij}$", name, units))
        a.legend(fontsize="small")
    return fig


def distance_to_optimum(
    result: SimulationResult, *, ax: AxesArg = None, units: Mapping[str, str] | None = None
) -> Figure:
    """``max_i |xbar_ij - x*_ij|`` (left, in each resource's unit) and
    ``sum_i |xbar_ij - x*_ij| / sum_i x*_ij`` (right, dimensionless) per resource over time,
    log scale. Two panels: ``ax=`` takes two axes.

    Example:
        >>> fig = aimd.plot.distance_to_optimum(aimd.simulate(s, steps=5000))
    """
    _need_optimum(result, "distance_to_optimum")
    fig, (left, right) = _axes(ax, 2, "distance_to_optimum")
    for j, name in enumerate(result.resources):
        k, v = _column(result, "max_abs_distance", j)
        left.plot(k, v, label=name)
        k, v = _column(result, "mean_rel_distance", j)
        right.plot(k, v, label=name)
    left.set_title(r"$\max_i |\bar x_{ij}(k) - x^*_{ij}|$")
    right.set_title(r"$\sum_i |\bar x_{ij}(k) - x^*_{ij}| / \sum_i x^*_{ij}$")
    known = [_unit(name, units) for name in result.resources]
    if all(u is not None for u in known):
        left.set_ylabel(f"[resource units: {', '.join(u for u in known if u is not None)}]")
    else:
        left.set_ylabel("[resource units]")
    right.set_ylabel("relative distance (dimensionless)")
    for a in (left, right):
        a.set_yscale("log")
        a.set_xlabel("step k")
        a.legend(fontsize="small")
    return fig


def cost_ratio(*results: SimulationResult, ax: Axes | None = None) -> Figure:
    """``sum_i f_i(xbar_i(k)) / sum_i f_i(x*_i)`` over time, one line per result, with the
    ideal ratio 1.

    Example:
        >>> fig = aimd.plot.cost_ratio(d_result, s_result)  # doctest: +SKIP
    """
    if not results:
        raise ValueError("cost_ratio needs at least one result")
    fig, (a,) = _axes(ax, 1, "cost_ratio", width=6)
    for r in results:
        _need_optimum(r, "cost_ratio")
        k, v = _column(r, "cost_ratio")
        a.plot(k, v, color=_color(r), label=_label(r))
    a.axhline(1.0, color="k", ls="--", lw=0.8, label="optimum")
    a.set_title("cost ratio")
    a.set_xlabel("step k")
    a.set_ylabel(r"$\sum_i f_i(\bar x_i(k)) / \sum_i f_i(x^*_i)$")
    a.legend(fontsize="small")
    return fig


def total_demand(
    result: SimulationResult,
    last: int = 50,
    *,
    resource: int | str | None = None,
    ax: AxesArg = None,
    units: Mapping[str, str] | None = None,
) -> Figure:
    """Total instantaneous demand ``sum_i x_ij(k)`` over the last ``last`` steps against the
    capacity ``C_j`` (``C_j(k)`` at the recorded steps when the capacities move) (and the event level ``gamma_j C_j`` when below it): the overshoot.
    Reads the recorded steps, so run with ``record_every=1`` to see every step; warns
    (``UserWarning``) when the recorded steps leave some of the last ``last`` steps out.
    One axes per resource.

    Example:
        >>> fig = aimd.plot.total_demand(aimd.simulate(s, steps=3000, record_every=1))
    """
    if last < 1:
        raise ValueError(f"last = {last} is out of range: expected an integer >= 1")
    idx = _resources(result, resource, "total_demand")
    k_all, _ = _column(result, "total_demand", 0)
    keep = k_all > result.steps - last
    expected = min(last, result.steps)  # steps 1..K are recordable
    shown = int(np.count_nonzero(keep))
    if shown < expected:
        warnings.warn(
            f"total_demand: only {shown} of the last {expected} steps were recorded (the run recorded every "
            f"{int(k_all[1] - k_all[0]) if k_all.size > 1 else result.steps} steps), so the plot misses the "
            "overshoot between records: run with record_every=1",
            UserWarning,
            stacklevel=2,
        )
    fig, axes = _axes(ax, len(idx), "total_demand")
    for j, a in zip(idx, axes):
        k, v = _column(result, "total_demand", j)
        keep = k > result.steps - last
        a.plot(k[keep], v[keep], marker=".", color=_color(result), label=f"{_label(result)}: total demand")
        _capacity_line(a, result, j, keep)
        if result.thresholds[j] < 1.0:
            a.axhline(result.capacities[j] * result.thresholds[j], color="r", ls=":", lw=0.8, label=r"$\gamma_j C_j$")
        name = result.resources[j]
        a.set_title(f"{name}: last {last} steps")
        a.set_xlabel("step k")
        a.set_ylabel(_with_unit(r"$\sum_i x_{ij}(k)$", name, units))
        a.legend(fontsize="small")
    return fig


def sum_of_averages(
    result: SimulationResult,
    *,
    resource: int | str | None = None,
    ax: AxesArg = None,
    units: Mapping[str, str] | None = None,
) -> Figure:
    """``sum_i xbar_ij(k)`` against ``C_j`` over time (``C_j(k)`` when the capacities move),
    one axes per resource.

    Example:
        >>> fig = aimd.plot.sum_of_averages(aimd.simulate(s, steps=5000))
    """
    idx = _resources(result, resource, "sum_of_averages")
    fig, axes = _axes(ax, len(idx), "sum_of_averages")
    for j, a in zip(idx, axes):
        k, v = _column(result, "sum_average", j)
        a.plot(k, v, color=_color(result), label=f"{_label(result)}: " + r"$\sum_i \bar x_{ij}(k)$")
        _capacity_line(a, result, j)
        name = result.resources[j]
        a.set_title(name)
        a.set_xlabel("step k")
        a.set_ylabel(_with_unit(r"$\sum_i \bar x_{ij}(k)$", name, units))
        a.legend(fontsize="small")
    return fig


def compare_resources(
    first: SimulationResult,
    second: SimulationResult,
    *,
    resource: int | str | None = None,
    ax: AxesArg = None,
) -> Figure:
    """Two algorithms per resource: the relative distance of the averages to ``x*`` over
    time (log scale, dimensionless), one axes per resource, one line per result.

    Example:
        >>> fig = aimd.plot.compare_resources(d_result, s_result)  # doctest: +SKIP
    """
    _check_pair(first, second)
    for r in (first, second):
        _need_optimum(r, "compare_resources")
    idx = _resources(first, resource, "compare_resources")
    fig, axes = _axes(ax, len(idx), "compare_resources")
    for j, a in zip(idx, axes):
        for r in (first, second):
            k, v = _column(r, "mean_rel_distance", j)
            a.plot(k, v, color=_color(r), label=_label(r))
        a.set_yscale("log")
        a.set_title(f"{first.resources[j]}: distance to $x^*$")
        a.set_xlabel("step k")
        a.set_ylabel(r"$\sum_i |\bar x_{ij} - x^*_{ij}| / \sum_i x^*_{ij}$")
        a.legend(fontsize="small")
    return fig


def compare_agent(
    first: SimulationResult,
    second: SimulationResult,
    agent: int = 42,
    *,
    resource: int | str | None = None,
    ax: AxesArg = None,
    units: Mapping[str, str] | None = None,
) -> Figure:
    """Two algorithms for one traced agent: its running averages per resource, with
    ``x*`` dashed. Both runs must trace ``agent``.

    Example:
        >>> fig = aimd.plot.compare_agent(d_result, s_result, agent=42)  # doctest: +SKIP
    """
    _check_pair(first, second)
    for r in (first, second):
        if agent not in r.traces:
            raise ValueError(f"agent {agent} was not traced in the {_label(r)} run (simulate(..., trace=[{agent}]))")
    idx = _resources(first, resource, "compare_agent")
    fig, axes = _axes(ax, len(idx), "compare_agent")
    for j, a in zip(idx, axes):
        for r in (first, second):
            t = r.traces[agent]
            a.plot(np.arange(t.average.shape[0]), t.average[:, j], color=_color(r), label=_label(r))
        if first.optimum is not None:
            a.axhline(first.optimum[agent, j], color="k", ls="--", lw=0.8, label=r"$x^*$")
        name = first.resources[j]
        a.set_title(f"agent {agent}, {name}")
        a.set_xlabel("step k")
        a.set_ylabel(_with_unit(r"$\bar x_{ij}(k)$", name, units))
        a.legend(fontsize="small")
    return fig


def average_difference(first: SimulationResult, second: SimulationResult, *, ax: AxesArg = None) -> Figure:
    """``|xbar_D - xbar_S|``: over time for the agents traced in both runs (left, one line
    per agent and resource, log scale) and at the last step for every agent (right, one
    marker series per resource). Two panels: ``ax=`` takes two axes.

    Example:
        >>> fig = aimd.plot.average_difference(d_result, s_result)  # doctest: +SKIP
    """
    _check_pair(first, second)
    fig, (left, right) = _axes(ax, 2, "average_difference")
    common = sorted(set(first.traces) & set(second.traces))
    for i in common:
        x, y = first.traces[i].average, second.traces[i].average
        k = min(x.shape[0], y.shape[0])
        for j, name in enumerate(first.resources):
            left.plot(np.arange(1, k), np.abs(x[1:k, j] - y[1:k, j]), lw=0.8, label=f"agent {i}, {name}")
    left.set_yscale("log")
    left.set_title(r"$|\bar x^{(1)}_{ij}(k) - \bar x^{(2)}_{ij}(k)|$ of traced agents")
    left.set_xlabel("step k")
    left.set_ylabel("[resource units]")
    if common:
        left.legend(fontsize="small")
    diff = np.abs(first.average - second.average)
    for j, name in enumerate(first.resources):
        right.plot(np.arange(first.n_agents), diff[:, j], "o", ms=3, label=name)
    right.set_yscale("log")
    right.set_title(f"at the last step: {_label(first)} vs {_label(second)}")
    right.set_xlabel("agent i")
    right.set_ylabel(r"$|\bar x^{(1)}_{ij}(K) - \bar x^{(2)}_{ij}(K)|$ [resource units]")
    right.legend(fontsize="small")
    return fig


def social_cost(*results: SimulationResult, ax: Axes | None = None) -> Figure:
    """The social cost ``sum_i f_i(xbar_i(k))`` over time, one line per result, with the
    optimum's cost dashed when known.

    Example:
        >>> fig = aimd.plot.social_cost(d_result, s_result)  # doctest: +SKIP
    """
    if not results:
        raise ValueError("social_cost needs at least one result")
    fig, (a,) = _axes(ax, 1, "social_cost", width=6)
    for r in results:
        k, v = _column(r, "cost_average")
        a.plot(k, v, color=_color(r), label=_label(r))
    known = [r.optimum_cost for r in results if r.optimum_cost is not None]
    if known:
        a.axhline(known[0], color="k", ls="--", lw=0.8, label=r"$\sum_i f_i(x^*_i)$")
    a.set_yscale("log")
    a.set_title("social cost of the averages")
    a.set_xlabel("step k")
    a.set_ylabel(r"$\sum_i f_i(\bar x_i(k))$ [cost units]")
    a.legend(fontsize="small")
    return fig


def compare_derivatives(
    first: SimulationResult,
    second: SimulationResult,
    *,
    resource: int | str | None = None,
    ax: AxesArg = None,
    units: Mapping[str, str] | None = None,
) -> Figure:
    """Two algorithms' derivatives ``grad_j f_i(xbar_i(k))`` per resource: each one's
    min-max band over all agents in its colour, with the optimum's price ``mu_j`` dashed
    (the paper's Figure 3: which band narrows faster). One axes per resource.

    Example:
        >>> fig = aimd.plot.compare_derivatives(d_result, s_result)  # doctest: +SKIP
    """
    _check_pair(first, second)
    idx = _resources(first, resource, "compare_derivatives")
    fig, axes = _axes(ax, len(idx), "compare_derivatives")
    for j, a in zip(idx, axes):
        for r in (second, first):  # the first drawn on top
            k, lo = _column(r, "grad_min", j)
            _, hi = _column(r, "grad_max", j)
            a.fill_between(k, lo, hi, color=_color(r), alpha=0.35, lw=0, label=f"{_label(r)} (min-max over agents)")
        if first.prices is not None:
            a.axhline(first.prices[j], color="k", ls="--", lw=0.8, label="price $\\mu_j$")
        name = first.resources[j]
        a.set_title(f"{name}: derivatives at the averages")
        a.set_xlabel("step k")
        a.set_ylabel(_with_unit(_DERIVATIVE, name, units, "cost per {u}"))
        a.legend(fontsize="small")
    return fig


def difference_histogram(
    first: SimulationResult, second: SimulationResult, bins: int = 30, *, ax: Axes | None = None
) -> Figure:
    """The distribution over agents and resources of ``|xbar^(1)_ij - xbar^(2)_ij|`` at the
    last step: a histogram on logarithmic bins, one colour per resource, with the median
    marked.

    Example:
        >>> fig = aimd.plot.difference_histogram(d_result, s_result)  # doctest: +SKIP
    """
    _check_pair(first, second)
    if bins < 1:
        raise ValueError(f"bins = {bins} is out of range: expected an integer >= 1")
    diff = np.abs(first.average - second.average)
    positive = diff[diff > 0]
    fig, (a,) = _axes(ax, 1, "difference_histogram", width=6)
    if positive.size:
        lo, hi = positive.min(), positive.max()
        edges = np.geomspace(lo, hi * (1 + 1e-9), bins + 1) if hi > lo else np.array([lo * 0.9, lo * 1.1])
        columns = [diff[:, j] for j in range(diff.shape[1])]
        a.hist(columns, bins=[float(e) for e in edges], stacked=True, label=list(first.resources))
        a.set_xscale("log")
        median = float(np.median(diff))
        a.axvline(median, color="k", ls="--", lw=0.8, label=f"median {median:.2g}")
    a.set_title(f"{_label(first)} (1) vs {_label(second)} (2) at step {first.steps}")
    a.set_xlabel(r"$|\bar x^{(1)}_{ij} - \bar x^{(2)}_{ij}|$ (resource units)")
    a.set_ylabel("agent-resource pairs")
    a.legend(fontsize="small")
    return fig


def _check_pair(first: Any, second: Any) -> None:
    if first.resources != second.resources or first.n_agents != second.n_agents:
        raise ValueError(
            "the two results are of different scenarios: "
            f"{first.n_agents} agents {first.resources} vs {second.n_agents} agents {second.resources}"
        )
