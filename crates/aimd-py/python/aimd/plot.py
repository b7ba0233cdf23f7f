"""The paper's figures (SPEC.md section 5) from simulation results.

Needs matplotlib (``pip install "aimd[plot]"``). Every function takes one or two
:class:`aimd.SimulationResult` objects and returns the :class:`matplotlib.figure.Figure`;
nothing is shown or saved (call ``fig.savefig(...)`` or ``plt.show()`` yourself). The
functions read the recorded ``timeseries`` (record often, e.g. ``record_every=10``, for
smooth curves) and, for per-agent curves, the ``traces`` (``trace=[42]``).

Example:
    >>> import aimd, aimd.plot
    >>> s = aimd.Scenario.paper(seed=1)
    >>> d = aimd.simulate(s, "deterministic", steps=30_000, record_every=10, trace=[42])
    >>> st = aimd.simulate(s, "stochastic", steps=30_000, record_every=10, trace=[42],
    ...                    optimum=d.reference)
    >>> fig = aimd.plot.cost_ratio(d, st)
    >>> fig.savefig("cost_ratio.png")  # doctest: +SKIP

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

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from . import SimulationResult

__all__ = [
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

_LABELS = {"deterministic": "D-AIMD", "stochastic": "S-AIMD", "classic": "classic AIMD"}
_COLORS = {"deterministic": "C0", "stochastic": "C1", "classic": "C2"}


def _figure(ncols: int = 1, nrows: int = 1, width: float = 4.2, height: float = 3.2) -> tuple[Figure, list[Axes]]:
    try:
        from matplotlib.figure import Figure
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError('aimd.plot needs matplotlib: pip install "aimd[plot]"') from e
    fig = Figure(figsize=(width * ncols, height * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, list(axes.ravel())


def _label(r: SimulationResult) -> str:
    return _LABELS.get(r.algorithm, r.algorithm)


def _color(r: SimulationResult) -> str:
    return _COLORS.get(r.algorithm, "C3")


def _column(r: SimulationResult, name: str, j: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(steps, values) of a timeseries column for resource j (or the first resource's rows
    for per-step columns)."""
    ts = r.timeseries
    rows = ts["resource_index"] == (0 if j is None else j)
    return ts["step"][rows], ts[name][rows]


def _need_optimum(r: SimulationResult, what: str) -> None:
    if r.optimum is None:
        raise ValueError(f"{what} needs a run with the reference optimum (simulate(..., optimum=True))")


def _need_traces(r: SimulationResult, what: str) -> None:
    if not r.traces:
        raise ValueError(f"{what} needs traced agents (simulate(..., trace=[42]))")


def derivative_profiles(result: SimulationResult) -> Figure:
    """Derivatives ``grad_j f_i(xbar_i(k))`` per resource: the min-max band and mean over
    all agents, each traced agent's curve and the optimum's price ``mu_j`` (consensus of
    derivatives). One axes per resource.

    Example:
        >>> fig = aimd.plot.derivative_profiles(aimd.simulate(s, steps=5000, trace=[42]))
    """
    m = len(result.resources)
    fig, axes = _figure(m)
    for j, ax in enumerate(axes):
        k, lo = _column(result, "grad_min", j)
        _, hi = _column(result, "grad_max", j)
        _, mean = _column(result, "grad_mean", j)
        ax.fill_between(k, lo, hi, color=_color(result), alpha=0.25, label=f"{_label(result)}: all agents (min-max)")
        ax.plot(k, mean, color=_color(result), label="mean")
        for a, t in result.traces.items():
            ax.plot(np.arange(t.gradient.shape[0]), t.gradient[:, j], color="C4", lw=0.8, label=f"agent {a}")
        if result.prices is not None:
            ax.axhline(result.prices[j], color="k", ls="--", lw=0.8, label="price $\\mu_j$")
        ax.set_title(f"{result.resources[j]}: derivatives at the averages")
        ax.set_xlabel("step k")
        ax.set_ylabel(r"$\partial f_i / \partial x_{ij}(\bar x_i(k))$")
        ax.legend(fontsize="small")
    return fig


def average_allocations(result: SimulationResult) -> Figure:
    """Running averages ``xbar_ij(k)`` of the traced agents, with their ``x*_ij`` dashed
    (when the run had an optimum). Without traces: the final averages of every agent
    against ``x*`` (markers). One axes per resource.

    Example:
        >>> fig = aimd.plot.average_allocations(aimd.simulate(s, steps=5000, trace=[3, 42]))
    """
    m = len(result.resources)
    fig, axes = _figure(m)
    for j, ax in enumerate(axes):
        if result.traces:
            for a, t in result.traces.items():
                (line,) = ax.plot(np.arange(t.average.shape[0]), t.average[:, j], label=f"agent {a}")
                if result.optimum is not None:
                    ax.axhline(result.optimum[a, j], color=line.get_color(), ls="--", lw=0.8)
            ax.set_xlabel("step k")
        else:
            agents = np.arange(result.n_agents)
            ax.plot(agents, result.average[:, j], "o", ms=3, label=r"$\bar x_{ij}(K)$")
            if result.optimum is not None:
                ax.plot(agents, result.optimum[:, j], "x", ms=4, label=r"$x^*_{ij}$")
            ax.set_xlabel("agent i")
        ax.set_title(f"{result.resources[j]}: average allocation")
        ax.set_ylabel(r"$\bar x_{ij}$")
        ax.legend(fontsize="small")
    return fig


def distance_to_optimum(result: SimulationResult) -> Figure:
    """``max_i |xbar_ij - x*_ij|`` (left) and ``sum_i |xbar_ij - x*_ij| / C_j`` (right) per
    resource over time, log scale.

    Example:
        >>> fig = aimd.plot.distance_to_optimum(aimd.simulate(s, steps=5000))
    """
    _need_optimum(result, "distance_to_optimum")
    fig, (left, right) = _figure(2)
    for j, name in enumerate(result.resources):
        k, v = _column(result, "max_abs_distance", j)
        left.plot(k, v, label=name)
        k, v = _column(result, "mean_rel_distance", j)
        right.plot(k, v, label=name)
    left.set_title(r"$\max_i |\bar x_{ij}(k) - x^*_{ij}|$")
    right.set_title(r"$\sum_i |\bar x_{ij}(k) - x^*_{ij}| / \sum_i x^*_{ij}$")
    for ax in (left, right):
        ax.set_yscale("log")
        ax.set_xlabel("step k")
        ax.legend(fontsize="small")
    return fig


def cost_ratio(*results: SimulationResult) -> Figure:
    """``sum_i f_i(xbar_i(k)) / sum_i f_i(x*_i)`` over time, one line per result, with the
    ideal ratio 1.

    Example:
        >>> fig = aimd.plot.cost_ratio(d_result, s_result)  # doctest: +SKIP
    """
    if not results:
        raise ValueError("cost_ratio needs at least one result")
    fig, (ax,) = _figure(1, width=6)
    for r in results:
        _need_optimum(r, "cost_ratio")
        k, v = _column(r, "cost_ratio")
        ax.plot(k, v, color=_color(r), label=_label(r))
    ax.axhline(1.0, color="k", ls="--", lw=0.8, label="optimum")
    ax.set_title("cost ratio")
    ax.set_xlabel("step k")
    ax.set_ylabel(r"$\sum_i f_i(\bar x_i(k)) / \sum_i f_i(x^*_i)$")
    ax.legend(fontsize="small")
    return fig


def total_demand(result: SimulationResult, last: int = 50) -> Figure:
    """Total instantaneous demand ``sum_i x_ij(k)`` over the last ``last`` steps against the
    capacity ``C_j`` (and the event level ``gamma_j C_j`` when below it): the overshoot.
    Reads the recorded steps, so run with ``record_every=1`` for every step. One axes per
    resource.

    Example:
        >>> fig = aimd.plot.total_demand(aimd.simulate(s, steps=3000, record_every=1))
    """
    if last < 1:
        raise ValueError(f"last = {last} is out of range: expected an integer >= 1")
    m = len(result.resources)
    fig, axes = _figure(m)
    for j, ax in enumerate(axes):
        k, v = _column(result, "total_demand", j)
        keep = k > result.steps - last
        ax.plot(k[keep], v[keep], marker=".", color=_color(result), label=f"{_label(result)}: total demand")
        ax.axhline(result.capacities[j], color="k", ls="--", lw=0.8, label="capacity $C_j$")
        if result.thresholds[j] < 1.0:
            ax.axhline(result.capacities[j] * result.thresholds[j], color="r", ls=":", lw=0.8, label=r"$\gamma_j C_j$")
        ax.set_title(f"{result.resources[j]}: last {last} steps")
        ax.set_xlabel("step k")
        ax.set_ylabel(r"$\sum_i x_{ij}(k)$")
        ax.legend(fontsize="small")
    return fig


def sum_of_averages(result: SimulationResult) -> Figure:
    """``sum_i xbar_ij(k)`` against ``C_j`` over time, one axes per resource.

    Example:
        >>> fig = aimd.plot.sum_of_averages(aimd.simulate(s, steps=5000))
    """
    m = len(result.resources)
    fig, axes = _figure(m)
    for j, ax in enumerate(axes):
        k, v = _column(result, "sum_average", j)
        ax.plot(k, v, color=_color(result), label=f"{_label(result)}: " + r"$\sum_i \bar x_{ij}(k)$")
        ax.axhline(result.capacities[j], color="k", ls="--", lw=0.8, label="capacity $C_j$")
        ax.set_title(result.resources[j])
        ax.set_xlabel("step k")
        ax.set_ylabel(r"$\sum_i \bar x_{ij}(k)$")
        ax.legend(fontsize="small")
    return fig


def compare_resources(first: SimulationResult, second: SimulationResult) -> Figure:
    """Two algorithms per resource: the relative distance of the averages to ``x*`` over
    time (log scale), one axes per resource, one line per result.

    Example:
        >>> fig = aimd.plot.compare_resources(d_result, s_result)  # doctest: +SKIP
    """
    _check_pair(first, second)
    m = len(first.resources)
    fig, axes = _figure(m)
    for j, ax in enumerate(axes):
        for r in (first, second):
            _need_optimum(r, "compare_resources")
            k, v = _column(r, "mean_rel_distance", j)
            ax.plot(k, v, color=_color(r), label=_label(r))
        ax.set_yscale("log")
        ax.set_title(f"{first.resources[j]}: distance to $x^*$")
        ax.set_xlabel("step k")
        ax.set_ylabel(r"$\sum_i |\bar x_{ij} - x^*_{ij}| / \sum_i x^*_{ij}$")
        ax.legend(fontsize="small")
    return fig


def compare_agent(first: SimulationResult, second: SimulationResult, agent: int = 42) -> Figure:
    """Two algorithms for one traced agent: its running averages per resource, with
    ``x*`` dashed. Both runs must trace ``agent``.

    Example:
        >>> fig = aimd.plot.compare_agent(d_result, s_result, agent=42)  # doctest: +SKIP
    """
    _check_pair(first, second)
    for r in (first, second):
        if agent not in r.traces:
            raise ValueError(f"agent {agent} was not traced in the {_label(r)} run (simulate(..., trace=[{agent}]))")
    m = len(first.resources)
    fig, axes = _figure(m)
    for j, ax in enumerate(axes):
        for r in (first, second):
            t = r.traces[agent]
            ax.plot(np.arange(t.average.shape[0]), t.average[:, j], color=_color(r), label=_label(r))
        if first.optimum is not None:
            ax.axhline(first.optimum[agent, j], color="k", ls="--", lw=0.8, label=r"$x^*$")
        ax.set_title(f"agent {agent}, {first.resources[j]}")
        ax.set_xlabel("step k")
        ax.set_ylabel(r"$\bar x_{ij}(k)$")
        ax.legend(fontsize="small")
    return fig


def average_difference(first: SimulationResult, second: SimulationResult) -> Figure:
    """``|xbar_D - xbar_S|``: over time for the agents traced in both runs (left, one line
    per agent and resource, log scale) and at the last step for every agent (right, one
    marker series per resource).

    Example:
        >>> fig = aimd.plot.average_difference(d_result, s_result)  # doctest: +SKIP
    """
    _check_pair(first, second)
    fig, (left, right) = _figure(2)
    common = sorted(set(first.traces) & set(second.traces))
    for a in common:
        x, y = first.traces[a].average, second.traces[a].average
        k = min(x.shape[0], y.shape[0])
        for j, name in enumerate(first.resources):
            left.plot(np.arange(1, k), np.abs(x[1:k, j] - y[1:k, j]), lw=0.8, label=f"agent {a}, {name}")
    left.set_yscale("log")
    left.set_title(r"$|\bar x^{(1)}_{ij}(k) - \bar x^{(2)}_{ij}(k)|$ of traced agents")
    left.set_xlabel("step k")
    if common:
        left.legend(fontsize="small")
    diff = np.abs(first.average - second.average)
    for j, name in enumerate(first.resources):
        right.plot(np.arange(first.n_agents), diff[:, j], "o", ms=3, label=name)
    right.set_yscale("log")
    right.set_title(f"at the last step: {_label(first)} vs {_label(second)}")
    right.set_xlabel("agent i")
    right.legend(fontsize="small")
    return fig


def social_cost(*results: SimulationResult) -> Figure:
    """The social cost ``sum_i f_i(xbar_i(k))`` over time, one line per result, with the
    optimum's cost dashed when known.

    Example:
        >>> fig = aimd.plot.social_cost(d_result, s_result)  # doctest: +SKIP
    """
    if not results:
        raise ValueError("social_cost needs at least one result")
    fig, (ax,) = _figure(1, width=6)
    for r in results:
        k, v = _column(r, "cost_average")
        ax.plot(k, v, color=_color(r), label=_label(r))
    known = [r.optimum_cost for r in results if r.optimum_cost is not None]
    if known:
        ax.axhline(known[0], color="k", ls="--", lw=0.8, label=r"$\sum_i f_i(x^*_i)$")
    ax.set_yscale("log")
    ax.set_title("social cost of the averages")
    ax.set_xlabel("step k")
    ax.set_ylabel(r"$\sum_i f_i(\bar x_i(k))$")
    ax.legend(fontsize="small")
    return fig


def compare_derivatives(first: SimulationResult, second: SimulationResult) -> Figure:
    """Two algorithms' derivatives ``grad_j f_i(xbar_i(k))`` per resource: each one's
    min-max band over all agents in its colour, with the optimum's price ``mu_j`` dashed
    (the paper's Figure 3: which band narrows faster). One axes per resource.

    Example:
        >>> fig = aimd.plot.compare_derivatives(d_result, s_result)  # doctest: +SKIP
    """
    _check_pair(first, second)
    m = len(first.resources)
    fig, axes = _figure(m)
    for j, ax in enumerate(axes):
        for r in (second, first):  # the first drawn on top
            k, lo = _column(r, "grad_min", j)
            _, hi = _column(r, "grad_max", j)
            ax.fill_between(k, lo, hi, color=_color(r), alpha=0.35, lw=0, label=f"{_label(r)} (min-max over agents)")
        if first.prices is not None:
            ax.axhline(first.prices[j], color="k", ls="--", lw=0.8, label="price $\\mu_j$")
        ax.set_title(f"{first.resources[j]}: derivatives at the averages")
        ax.set_xlabel("step k")
        ax.set_ylabel(r"$\partial f_i / \partial x_{ij}(\bar x_i(k))$")
        ax.legend(fontsize="small")
    return fig


def difference_histogram(first: SimulationResult, second: SimulationResult, bins: int = 30) -> Figure:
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
    fig, (ax,) = _figure(1, width=6)
    if positive.size:
        lo, hi = positive.min(), positive.max()
        edges = np.geomspace(lo, hi * (1 + 1e-9), bins + 1) if hi > lo else np.array([lo * 0.9, lo * 1.1])
        ax.hist([diff[:, j] for j in range(diff.shape[1])], bins=edges, stacked=True, label=list(first.resources))
        ax.set_xscale("log")
        ax.axvline(float(np.median(diff)), color="k", ls="--", lw=0.8, label=f"median {np.median(diff):.2g}")
    ax.set_title(f"{_label(first)} (1) vs {_label(second)} (2) at step {first.steps}")
    ax.set_xlabel(r"$|\bar x^{(1)}_{ij} - \bar x^{(2)}_{ij}|$ (resource units)")
    ax.set_ylabel("agent-resource pairs")
    ax.legend(fontsize="small")
    return fig


def _check_pair(first: Any, second: Any) -> None:
    if first.resources != second.resources or first.n_agents != second.n_agents:
        raise ValueError(
            "the two results are of different scenarios: "
            f"{first.n_agents} agents {first.resources} vs {second.n_agents} agents {second.resources}"
        )


