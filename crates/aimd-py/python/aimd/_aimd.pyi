"""Type stubs of the compiled core (re-exported by ``aimd``)."""

from __future__ import annotations

import os
from typing import Any, Callable, Dict, List, Literal, Optional, Sequence, Tuple, Union, final

import numpy as np
import numpy.typing as npt

__version__: str
TIMESERIES_COLUMNS: List[str]
CAPACITY_COLUMNS: List[str]

_FloatArray = npt.NDArray[np.float64]
_IntArray = npt.NDArray[np.int64]
_ArrayLike = npt.ArrayLike
_PathLike = Union[str, "os.PathLike[str]"]
_AlgorithmName = Literal["deterministic", "stochastic", "classic", "d-aimd", "s-aimd", "daimd", "saimd", "aimd"]
_MethodName = Literal["auto", "clarabel", "separable", "dual"]
_GradientFn = Callable[[_FloatArray, slice], _ArrayLike]
_CostFn = Callable[[_FloatArray, slice], _ArrayLike]
_Control = Union[None, Literal["fixed"], Dict[str, Union[str, float]]]
# Bytes, or a size such as "512M" or "8G"; None: the memory available on the machine.
_MaxMemory = Union[None, int, str]

class AimdError(Exception):
    """Base class of every error raised by aimd."""

class ScenarioError(AimdError, ValueError):
    """A bad scenario, parameter, array or file."""

class ScenarioTypeError(ScenarioError, TypeError):
    """An argument of the wrong type (a ScenarioError that is also a TypeError)."""

class ScenarioFileNotFoundError(ScenarioError, FileNotFoundError):
    """An input file that does not exist (a ScenarioError that is also a FileNotFoundError)."""

class ScenarioPermissionError(ScenarioError, PermissionError):
    """An input file that may not be read (a ScenarioError that is also a PermissionError)."""

class SolverError(AimdError):
    """The reference optimum could not be computed."""

class NumericalError(AimdError):
    """A value became NaN or infinite during a run."""

class CustomCostError(AimdError):
    """A custom cost written in Python failed (``__cause__`` is its exception)."""

class InternalError(AimdError):
    """A bug in aimd (a Rust panic caught at the boundary)."""

@final
class Resource:
    """One shared resource and its AIMD parameters."""

    def __new__(
        cls, name: str, capacity: float, alpha: float, beta: float, gamma_norm: float, threshold: float = 1.0
    ) -> Resource: ...
    @property
    def name(self) -> str: ...
    @property
    def capacity(self) -> float: ...
    @property
    def alpha(self) -> float: ...
    @property
    def beta(self) -> float: ...
    @property
    def gamma_norm(self) -> float: ...
    @property
    def threshold(self) -> float: ...
    @staticmethod
    def paper() -> List[Resource]: ...
    def replace(self, **fields: Any) -> Resource:
        """A copy with the given fields replaced, checked like the constructor."""
    def __eq__(self, other: object, /) -> bool: ...

@final
class Agents:
    """The agents' private costs and optional per-agent alpha/beta."""

    @staticmethod
    def tourist(n: int, seed: int = 0, *, max_memory: _MaxMemory = None) -> Agents: ...
    @staticmethod
    def from_terms(
        agent: _ArrayLike,
        resource: _ArrayLike,
        coef: _ArrayLike,
        power: _ArrayLike,
        *,
        n: Optional[int] = None,
        m: Optional[int] = None,
        max_memory: _MaxMemory = None,
    ) -> Agents: ...
    @staticmethod
    def from_csv(path: _PathLike, *, max_memory: _MaxMemory = None) -> Agents: ...
    @staticmethod
    def quadratic(Q: _ArrayLike, q: _ArrayLike) -> Agents: ...
    @staticmethod
    def custom(n: int, m: int, *, gradient: _GradientFn, cost: _CostFn) -> Agents: ...
    def with_alpha(self, alpha: _ArrayLike) -> Agents: ...
    def with_beta(self, beta: _ArrayLike) -> Agents: ...
    @property
    def n(self) -> int: ...
    @property
    def m(self) -> int: ...
    @property
    def kind(self) -> Literal["separable", "quadratic", "custom"]: ...
    @property
    def alpha(self) -> Optional[_FloatArray]: ...
    @property
    def beta(self) -> Optional[_FloatArray]: ...
    def terms(self) -> Dict[str, npt.NDArray[Any]]: ...
    def cost(self, x: _ArrayLike) -> _FloatArray: ...
    def gradient(self, x: _ArrayLike) -> _FloatArray: ...

@final
class Run:
    """One named run of a scenario file."""

    @property
    def name(self) -> str: ...
    @property
    def algorithm(self) -> Literal["deterministic", "stochastic", "classic"]: ...
    @property
    def steps(self) -> int: ...
    @property
    def seed(self) -> int: ...
    @property
    def delay(self) -> int: ...
    @property
    def record_every(self) -> int: ...
    @property
    def trace(self) -> List[int]: ...
    @property
    def threads(self) -> Optional[int]: ...
    @property
    def optimum(self) -> Optional[_MethodName]: ...

@final
class Scenario:
    """Resources plus the agents sharing them."""

    def __new__(cls, resources: Sequence[Resource], agents: Agents) -> Scenario: ...
    @staticmethod
    def paper(seed: int = 0) -> Scenario: ...
    @staticmethod
    def from_toml(path: _PathLike, *, max_memory: _MaxMemory = None) -> Scenario: ...
    @staticmethod
    def from_toml_str(
        text: str, base_dir: Optional[_PathLike] = None, *, max_memory: _MaxMemory = None
    ) -> Scenario: ...
    @property
    def resources(self) -> List[Resource]: ...
    @property
    def agents(self) -> Agents: ...
    @property
    def n_agents(self) -> int: ...
    @property
    def n_resources(self) -> int: ...
    @property
    def capacities(self) -> _FloatArray: ...
    def subset(self, agents: _ArrayLike) -> Scenario:
        """The same resources shared by the given agents only (renumbered in the order given)."""
    @property
    def runs(self) -> Dict[str, Run]: ...

@final
class Optimum:
    """The centralized social optimum."""

    @property
    def x(self) -> _FloatArray: ...
    @property
    def prices(self) -> _FloatArray: ...
    @property
    def objective(self) -> float: ...
    @property
    def method(self) -> Literal["clarabel", "separable", "dual"]: ...
    @property
    def iterations(self) -> int: ...
    @property
    def seconds(self) -> float: ...
    @property
    def warning(self) -> Optional[str]: ...
    @property
    def status(self) -> Literal["optimal", "inaccurate"]: ...
    @property
    def success(self) -> bool: ...
    @property
    def kkt(self) -> dict[str, float]: ...
    @property
    def fingerprint(self) -> int: ...

@final
class EventPrediction:
    """The predicted capacity events of one run, per resource (``predict_events``)."""

    @property
    def algorithm(self) -> Literal["deterministic", "stochastic", "classic"]: ...
    @property
    def law(self) -> Literal["balance", "sawtooth"]: ...
    @property
    def steps(self) -> int: ...
    @property
    def rate(self) -> _FloatArray:
        """(m,): predicted fraction of steps with an event after the start-up ramp."""
    @property
    def events(self) -> _FloatArray:
        """(m,): predicted events of the whole run, counted like ``SimulationResult.events``."""
    @property
    def first_event(self) -> _IntArray:
        """(m,): first step whose ramping total demand exceeds the threshold."""
    @property
    def bits_per_step(self) -> float: ...
    @property
    def caveats(self) -> List[str]:
        """Why the prediction may not hold for this run (empty when it does)."""
    @property
    def resources(self) -> List[str]: ...

@final
class Trace:
    """The full trajectory of one traced agent, arrays of shape (steps + 1, m)."""

    @property
    def agent(self) -> int: ...
    @property
    def demand(self) -> _FloatArray: ...
    @property
    def average(self) -> _FloatArray: ...
    @property
    def gradient(self) -> _FloatArray: ...

@final
class SimulationResult:
    """What ``simulate`` returns."""

    @property
    def algorithm(self) -> Literal["deterministic", "stochastic", "classic"]: ...
    @property
    def steps(self) -> int: ...
    @property
    def requested_steps(self) -> int: ...
    @property
    def complete(self) -> bool: ...
    @property
    def n_agents(self) -> int: ...
    @property
    def resources(self) -> List[str]: ...
    @property
    def capacities(self) -> _FloatArray: ...
    @property
    def thresholds(self) -> _FloatArray: ...
    @property
    def events(self) -> _IntArray: ...
    @property
    def lambda_clamped(self) -> _IntArray: ...
    @property
    def bits_lost(self) -> _IntArray: ...
    @property
    def demand(self) -> _FloatArray: ...
    @property
    def average(self) -> _FloatArray: ...
    @property
    def gradient(self) -> _FloatArray: ...
    @property
    def optimum(self) -> Optional[_FloatArray]: ...
    @property
    def prices(self) -> Optional[_FloatArray]: ...
    @property
    def optimum_cost(self) -> Optional[float]: ...
    @property
    def optimum_status(self) -> Optional[Literal["optimal", "inaccurate"]]: ...
    @property
    def reference(self) -> Optional[Optimum]: ...
    @property
    def timeseries(self) -> Dict[str, npt.NDArray[Any]]:
        """The recorded metrics in long format: one row per recorded step and resource."""
    @property
    def series(self) -> Dict[str, npt.NDArray[Any]]:
        """The recorded metrics wide: ``(records, m)`` per-resource columns, ``(records,)``
        per-step columns (``step``, ``cost_ratio``, ``cost_average``, ``cost_demand``)."""
    @property
    def traces(self) -> Dict[int, Trace]: ...
    @property
    def wall_seconds(self) -> float: ...
    @property
    def tracking(self) -> Optional[Dict[str, Any]]:
        """How the averages followed moving capacities (``capacity=``): ``band``,
        ``mean_distance`` and per change ``start``, ``end``, ``settle_steps`` (NaN: never
        settled), ``overshoot`` and ``overshoot_steps`` ``(changes, m)``; ``None`` when
        the capacities were constant."""
    def to_pandas(self) -> Any: ...
    def recovery_steps(self, changes: Sequence[int], threshold: float = 0.05) -> List[Optional[int]]:
        """Steps each change needed to come back within ``threshold`` of the optimum (every
        resource's mean relative distance), ``None`` if it never did."""

@final
class Engine:
    """The state of a run, advanced by hand with ``step``."""

    def __new__(
        cls,
        scenario: Scenario,
        algorithm: Optional[_AlgorithmName] = None,
        *,
        seed: Optional[int] = None,
        delay: Optional[int] = None,
        threads: Optional[int] = None,
        control: _Control = None,
        population: Union[None, Sequence[Tuple[int, int, Literal["join", "leave"]]], Dict[str, Any]] = None,
        channel: Optional[Dict[str, Any]] = None,
        averaging: Union[None, Literal["full"], Dict[str, Any]] = None,
        capacity: Optional[Dict[str, Any]] = None,
        max_memory: _MaxMemory = None,
    ) -> Engine: ...
    def step(self, k: int = 1) -> int: ...
    @property
    def step_count(self) -> int: ...
    @property
    def demand(self) -> _FloatArray: ...
    @property
    def average(self) -> _FloatArray: ...
    @property
    def events(self) -> _IntArray: ...
    @property
    def lambda_clamped(self) -> _IntArray: ...
    @property
    def thresholds(self) -> _FloatArray: ...
    @property
    def total_demand(self) -> _FloatArray: ...
    @property
    def last_bits(self) -> List[bool]: ...
    @property
    def algorithm(self) -> Literal["deterministic", "stochastic", "classic"]: ...
    @property
    def scenario(self) -> Scenario: ...
    def gradient(self) -> _FloatArray: ...

def simulate(
    scenario: Scenario,
    algorithm: Optional[_AlgorithmName] = None,
    *,
    steps: Optional[int] = None,
    seed: Optional[int] = None,
    delay: Optional[int] = None,
    record_every: Optional[int] = None,
    trace: Optional[Sequence[int]] = None,
    threads: Optional[int] = None,
    optimum: Union[None, bool, _MethodName, Optimum] = None,
    run: Union[None, str, Run] = None,
    population: Union[None, Sequence[Tuple[int, int, Literal["join", "leave"]]], Dict[str, Any]] = None,
    control: _Control = None,
    channel: Optional[Dict[str, Any]] = None,
    averaging: Union[None, Literal["full"], Dict[str, Any]] = None,
    capacity: Optional[Dict[str, Any]] = None,
    progress: Optional[bool] = None,
    callback: Optional[Callable[[int, int], Optional[bool]]] = None,
    callback_every: Optional[int] = None,
    max_memory: _MaxMemory = None,
) -> SimulationResult: ...
_SweepValue = Union[int, float, str]

@final
class SweepResult:
    """What ``sweep`` returns: one row per run, recorded step and resource."""

    @property
    def settings(self) -> List[str]: ...
    @property
    def setting_columns(self) -> List[str]: ...
    @property
    def n_runs(self) -> int: ...
    @property
    def runs_done(self) -> int: ...
    @property
    def complete(self) -> bool: ...
    @property
    def resources(self) -> List[str]: ...
    @property
    def table(self) -> Dict[str, npt.NDArray[Any]]: ...
    @property
    def reference(self) -> Optional[Optimum]: ...
    @property
    def wall_seconds(self) -> float: ...
    def to_pandas(self) -> Any: ...
    def __len__(self) -> int: ...

def sweep(
    scenario: Scenario,
    grid: Optional[Dict[str, Sequence[_SweepValue]]] = None,
    *,
    points: Optional[Sequence[Dict[str, _SweepValue]]] = None,
    seeds: Union[None, int, Sequence[int]] = None,
    algorithm: Optional[_AlgorithmName] = None,
    steps: Optional[int] = None,
    delay: Optional[int] = None,
    record_every: Optional[int] = None,
    population: Union[None, Sequence[Tuple[int, int, Literal["join", "leave"]]], Dict[str, Any]] = None,
    control: _Control = None,
    channel: Optional[Dict[str, Any]] = None,
    averaging: Union[None, Literal["full"], Dict[str, Any]] = None,
    capacity: Optional[Dict[str, Any]] = None,
    optimum: Union[None, bool, _MethodName, Optimum] = None,
    threads: Optional[int] = None,
    progress: Union[None, bool, Callable[[int, int], Any]] = None,
) -> SweepResult: ...
def optimum(
    scenario: Scenario,
    method: _MethodName = "auto",
    *,
    tolerance: float = 1e-12,
    max_iter: int = 500,
    verbose: bool = False,
    kkt_tolerance: float = 1e-6,
    inaccurate_tolerance: float = 1e-3,
) -> Optimum: ...
def predict_events(
    scenario: Scenario,
    algorithm: Optional[_AlgorithmName] = None,
    *,
    steps: Optional[int] = None,
    delay: Optional[int] = None,
    optimum: Union[None, Literal[True], _MethodName, Optimum] = None,
    run: Union[None, str, Run] = None,
    population: Union[None, Sequence[Tuple[int, int, Literal["join", "leave"]]], Dict[str, Any]] = None,
    control: _Control = None,
    channel: Optional[Dict[str, Any]] = None,
    averaging: Union[None, Literal["full"], Dict[str, Any]] = None,
    capacity: Optional[Dict[str, Any]] = None,
) -> EventPrediction:
    """Predicts the capacity events of a run from the reference prices, without running it.

    D-AIMD and S-AIMD: ``rate_j = alpha_j / (alpha_j + (1 - beta_j) Gamma_j mu_j)``;
    classic AIMD: the total demand's sawtooth ``X <- X + n alpha_j`` or ``beta_j X``,
    iterated. See ``docs/events.md``.
    """
def example_scenario() -> str: ...
def _panic_for_tests(message: str) -> None: ...
def _unpickle(kind: str, state: Any) -> Any: ...
def _cli_main(argv: list[str]) -> int: ...


@final
class Agent:
    """One agent of a live run (``aimd.live.Agent``)."""

    def __new__(
        cls,
        agents: Agents,
        id: int,
        connect: str,
        keys: Union[str, os.PathLike[str]],
        *,
        bind: str = "0.0.0.0:0",
        join_timeout: float = 10.0,
        resend_after: float = 0.2,
        rejoin_after: float = 2.0,
    ) -> Agent: ...
    def step(self) -> Optional[int]: ...
    def __iter__(self) -> Agent: ...
    def __next__(self) -> Tuple[int, _FloatArray]: ...
    def run(self, callback: Callable[[int, _FloatArray], Any]) -> bool: ...
    @property
    def demand(self) -> _FloatArray: ...
    @property
    def average(self) -> _FloatArray: ...
    @property
    def step_count(self) -> int: ...
    @property
    def session(self) -> Tuple[str, int]: ...
    @property
    def completed(self) -> Optional[bool]: ...
    @property
    def rejected(self) -> Dict[str, int]: ...
    def leave(self) -> None: ...


__all__ = [
    "Agent",
    "AimdError",
    "ScenarioError",
    "ScenarioTypeError",
    "ScenarioFileNotFoundError",
    "ScenarioPermissionError",
    "SolverError",
    "NumericalError",
    "CustomCostError",
    "InternalError",
    "Resource",
    "Agents",
    "Scenario",
    "Run",
    "Optimum",
    "EventPrediction",
    "Trace",
    "SimulationResult",
    "SweepResult",
    "Engine",
    "simulate",
    "sweep",
    "optimum",
    "predict_events",
    "example_scenario",
    "_panic_for_tests",
    "_unpickle",
    "_cli_main",
    "TIMESERIES_COLUMNS",
    "CAPACITY_COLUMNS",
    "__version__",
]
