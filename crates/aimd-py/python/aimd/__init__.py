"""aimd: distributed multi-resource allocation by additive increase, multiplicative decrease.

A Python front end to the Rust engine (docs/model.md): ``n`` agents share ``m`` resources; every
step the control unit broadcasts one capacity-event bit per resource and the agents back
off deterministically (D-AIMD), randomly (S-AIMD) or always (classic AIMD). Their running
averages approach the social optimum, which :func:`optimum` computes centrally.

Example:
    >>> import aimd
    >>> s = aimd.Scenario.paper(seed=1)
    >>> r = aimd.simulate(s, "deterministic", steps=5000)
    >>> r.average.shape
    (60, 3)

:mod:`aimd.plot` draws the paper's figures (imported on first use, so that matplotlib stays
optional: ``aimd.plot.cost_ratio(...)`` works after ``import aimd``). ``python -m aimd`` (or the
console script ``aimd``) is the ``aimd-cli`` command line.
"""

from typing import TYPE_CHECKING, Any

from ._aimd import (
    CAPACITY_COLUMNS,
    TIMESERIES_COLUMNS,
    AimdError,
    Agents,
    CustomCostError,
    Engine,
    EventPrediction,
    InternalError,
    NumericalError,
    Optimum,
    Resource,
    Run,
    Scenario,
    ScenarioError,
    ScenarioFileNotFoundError,
    ScenarioPermissionError,
    ScenarioTypeError,
    SimulationResult,
    SolverError,
    SweepResult,
    Trace,
    __version__,
    example_scenario,
    optimum,
    predict_events,
    simulate,
    sweep,
)
from .spread import seed_spread

__all__ = [
    "CAPACITY_COLUMNS",
    "TIMESERIES_COLUMNS",
    "AimdError",
    "Agents",
    "CustomCostError",
    "Engine",
    "EventPrediction",
    "InternalError",
    "NumericalError",
    "Optimum",
    "Resource",
    "Run",
    "Scenario",
    "ScenarioError",
    "ScenarioFileNotFoundError",
    "ScenarioPermissionError",
    "ScenarioTypeError",
    "SimulationResult",
    "SolverError",
    "SweepResult",
    "Trace",
    "__version__",
    "example_scenario",
    "optimum",
    "predict_events",
    "seed_spread",
    "simulate",
    "sweep",
]

if TYPE_CHECKING:  # pragma: no cover
    from . import plot as plot


def __getattr__(name: str) -> Any:
    # aimd.plot needs matplotlib, an optional dependency: import it only when asked for.
    if name == "plot":
        import importlib

        return importlib.import_module(".plot", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
