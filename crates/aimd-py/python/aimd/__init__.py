"""aimd: distributed multi-resource allocation by additive increase, multiplicative decrease.

A Python front end to the Rust engine (SPEC.md): ``n`` agents share ``m`` resources; every
step the control unit broadcasts one capacity-event bit per resource and the agents back
off deterministically (D-AIMD), randomly (S-AIMD) or always (classic AIMD). Their running
averages approach the social optimum, which :func:`optimum` computes centrally.

Example:
    >>> import aimd
    >>> s = aimd.Scenario.paper(seed=1)
    >>> r = aimd.simulate(s, "deterministic", steps=5000)
    >>> r.average.shape
    (60, 3)

See ``docs/python.md`` for the guide; :mod:`aimd.plot` draws the paper's figures.
"""

from ._aimd import (
    TIMESERIES_COLUMNS,
    AimdError,
    Agents,
    CustomCostError,
    Engine,
    InternalError,
    NumericalError,
    Optimum,
    Resource,
    Run,
    Scenario,
    ScenarioError,
    ScenarioTypeError,
    SimulationResult,
    SolverError,
    Trace,
    __version__,
    example_scenario,
    optimum,
    simulate,
)

__all__ = [
    "TIMESERIES_COLUMNS",
    "AimdError",
    "Agents",
    "CustomCostError",
    "Engine",
    "InternalError",
    "NumericalError",
    "Optimum",
    "Resource",
    "Run",
    "Scenario",
    "ScenarioError",
    "ScenarioTypeError",
    "SimulationResult",
    "SolverError",
    "Trace",
    "__version__",
    "example_scenario",
    "optimum",
    "simulate",
]
