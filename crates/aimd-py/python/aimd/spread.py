"""How far apart the long-run averages of runs that differ only in their random seed are.

A uniquely ergodic chain forgets where it started and which draws it made: the time averages
of every seed converge to the same limit, and by the central limit theorem their spread across
seeds shrinks like ``k^(-1/2)``. A spread that stops shrinking says the averages of different
seeds settle on different limits (or do not settle at all, as averages that forget do).
:func:`seed_spread` measures it (docs/python.md, "Seed spread"; the study is
docs/beyond/capacity.md, "Ergodicity").
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np
import numpy.typing as npt

from ._aimd import Engine, Scenario

__all__ = ["SeedSpread", "seed_spread"]

_U64 = 1 << 64
# Engines step at most this many steps per call, so that a stop request (Ctrl-C in the
# calling thread) reaches a worker within one such block.
_BLOCK = 10_000


@dataclass(frozen=True)
class SeedSpread:
    """What :func:`seed_spread` returns (frozen; its arrays are read-only).

    - ``checkpoints`` ``(T,)``: the steps measured; ``seeds``: the seeds, in order;
      ``resources``: the resources' names.
    - ``mean``, ``std`` ``(T, n, m)``: the across-seed mean and sample standard deviation
      (``ddof=1``) of every average ``xbar_ij`` at every checkpoint.
    - ``per_resource`` ``(T, m)``: ``sqrt(mean_i std_ij^2) / mean_i mean_ij``, the root mean
      square over agents of the standard deviation, relative to the mean average.
    - ``spread`` ``(T,)``: the root mean square of ``per_resource`` over resources.
    - ``slope``: the least-squares slope of ``log spread`` against ``log k`` over the
      checkpoints from ``fit_from`` on (``-0.5`` for averages obeying a central limit theorem,
      about 0 when the spread stalls); ``None`` when a spread in the fit is 0 (every seed gave
      the same averages) or fewer than 2 checkpoints are fitted. ``slope_per_resource``: the
      same for each resource's ``per_resource``.

    Example:
        >>> r = aimd.seed_spread(s, [1, 2, 3], [100, 200], algorithm="stochastic")
        >>> r.spread.shape, r.per_resource.shape, r.mean.shape
        ((2,), (2, 3), (2, 60, 3))
    """

    checkpoints: npt.NDArray[np.int64]
    spread: npt.NDArray[np.float64]
    per_resource: npt.NDArray[np.float64]
    mean: npt.NDArray[np.float64]
    std: npt.NDArray[np.float64]
    slope: Optional[float]
    slope_per_resource: list[Optional[float]]
    fit_from: int
    seeds: tuple[int, ...]
    resources: list[str]


def _int(value: Any, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{what} = {value!r} ({type(value).__name__}) has the wrong type: expected an integer")
    return int(value)


def _seeds(seeds: Sequence[int]) -> tuple[int, ...]:
    if isinstance(seeds, (str, bytes)) or not isinstance(seeds, Sequence):
        raise TypeError(f"seeds = {seeds!r} has the wrong type: expected a sequence of integers")
    out = tuple(_int(v, f"seeds[{i}]") for i, v in enumerate(seeds))
    if len(out) < 2:
        raise ValueError(f"seeds has {len(out)} seed(s): a spread across seeds needs at least 2")
    for i, v in enumerate(out):
        if not 0 <= v < _U64:
            raise ValueError(f"seeds[{i}] = {v} is out of range: expected an integer in [0, 2^64 - 1]")
    if len(set(out)) != len(out):
        dup = next(v for v in out if out.count(v) > 1)
        raise ValueError(f"seeds repeats {dup}: the seeds must be distinct (a repeated run adds no spread)")
    return out


def _checkpoints(checkpoints: Sequence[int]) -> npt.NDArray[np.int64]:
    if isinstance(checkpoints, (str, bytes)) or not isinstance(checkpoints, Sequence):
        raise TypeError(f"checkpoints = {checkpoints!r} has the wrong type: expected a sequence of integers")
    out = [_int(v, f"checkpoints[{i}]") for i, v in enumerate(checkpoints)]
    if not out:
        raise ValueError("checkpoints is empty: expected at least one step >= 1")
    for i, v in enumerate(out):
        if not 1 <= v < _U64:
            raise ValueError(f"checkpoints[{i}] = {v} is out of range: expected a step in [1, 2^64 - 1]")
        if i and v <= out[i - 1]:
            raise ValueError(
                f"checkpoints[{i}] = {v} is not after checkpoints[{i - 1}] = {out[i - 1]}: "
                "expected strictly increasing steps"
            )
    return np.array(out, dtype=np.int64)


def _fit_start(ks: npt.NDArray[np.int64], fit_from: Optional[int]) -> int:
    """Index of the first checkpoint of the fit."""
    if fit_from is None:
        # The later half on a log scale, and at least the last two checkpoints.
        middle = math.sqrt(float(ks[0]) * float(ks[-1]))
        return min(int(np.searchsorted(ks, middle, side="left")), max(len(ks) - 2, 0))
    start = int(np.searchsorted(ks, _int(fit_from, "fit_from"), side="left"))
    if len(ks) - start < 2:
        raise ValueError(
            f"fit_from = {fit_from} leaves {len(ks) - start} checkpoint(s) to fit: "
            "expected at least 2 checkpoints at or after it"
        )
    return start


def _slope(ks: npt.NDArray[np.int64], v: npt.NDArray[np.float64]) -> Optional[float]:
    if len(ks) < 2 or not np.all(v > 0):
        return None
    return float(np.polyfit(np.log(ks.astype(float)), np.log(v), 1)[0])


def _averages(engine: Engine, ks: npt.NDArray[np.int64], stop: threading.Event) -> list[npt.NDArray[np.float64]]:
    out: list[npt.NDArray[np.float64]] = []
    for k in ks:
        while engine.step_count < k:
            if stop.is_set():
                return out
            engine.step(min(int(k) - engine.step_count, _BLOCK))
        out.append(np.array(engine.average, dtype=np.float64))
    return out


def seed_spread(
    scenario: Scenario,
    seeds: Sequence[int],
    checkpoints: Sequence[int],
    *,
    fit_from: Optional[int] = None,
    workers: Optional[int] = None,
    **engine_options: Any,
) -> SeedSpread:
    """The spread across seeds of the long-run averages at each checkpoint, and its rate.

    Runs one :class:`aimd.Engine` per seed on ``scenario`` (``engine_options`` are the
    Engine's keywords: ``algorithm``, ``control``, ``capacity``, ``averaging``, ``delay``,
    ``channel``, ``population``, ``threads``; each engine runs single-threaded unless
    ``threads`` says otherwise), steps it to every checkpoint and reads its averages
    ``xbar_ij(k)`` (``Engine.average``: the run's ``averaging``). At checkpoint ``k``, with
    ``m_ij`` and ``s_ij`` the across-seed mean and sample standard deviation of
    ``xbar_ij(k)``, the spread of resource ``j`` is

        per_resource_j(k) = sqrt(mean_i s_ij^2) / mean_i m_ij

    and ``spread(k) = sqrt(mean_j per_resource_j(k)^2)``. ``slope`` fits ``log spread``
    against ``log k`` over the checkpoints at or after ``fit_from`` (default: those at or
    after the geometric middle of the first and last checkpoint, at least the last two):
    ``-1/2`` for averages obeying a central limit theorem, near 0 for a stall. Only the
    randomness the seed drives spreads: S-AIMD's back-offs and a lossy channel's draws;
    D-AIMD over a perfect channel gives every seed the same run and a spread of 0.

    ``workers`` threads (default: one per core, at most one per seed) run the engines; the
    numbers do not depend on it (the seeds are combined in their order). Ctrl-C stops the
    runs within one block of 10,000 steps and raises ``KeyboardInterrupt``.

    Raises ``TypeError`` for a non-integer seed, checkpoint or ``fit_from``, or a ``seed``
    keyword; ``ValueError`` for fewer than 2 seeds, repeated or out-of-range seeds, no
    checkpoints, a checkpoint below 1 or not after the one before, fewer than 2 checkpoints
    from ``fit_from`` on, or ``workers < 1``; and whatever :class:`aimd.Engine` raises for
    its options (before any run starts).

    Example:
        >>> s = aimd.Scenario.paper(seed=1)
        >>> r = aimd.seed_spread(s, range(8), [1_000, 4_000, 16_000], algorithm="stochastic")
        >>> bool(r.spread[0] > r.spread[1] > r.spread[2] > 0), r.slope < -0.3
        (True, True)
        >>> aimd.seed_spread(s, [1, 2], [500, 1_000], algorithm="deterministic").spread
        array([0., 0.])
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario has the wrong type {type(scenario).__name__}: expected an aimd.Scenario")
    if "seed" in engine_options:
        raise TypeError("seed_spread() got a seed keyword: the runs' seeds are the `seeds` argument")
    seed_list = _seeds(seeds)
    ks = _checkpoints(checkpoints)
    start = _fit_start(ks, fit_from)
    if workers is not None and _int(workers, "workers") < 1:
        raise ValueError(f"workers = {workers} is out of range: expected an integer >= 1")
    options = {"threads": 1, **engine_options}
    # Every engine is built before any steps, so a bad option fails before any run.
    engines = [Engine(scenario, seed=seed, **options) for seed in seed_list]
    mean, m2 = _combine(engines, ks, workers)
    std = np.sqrt(m2 / (len(seed_list) - 1))
    scale = mean.mean(axis=1)
    if np.any(scale <= 0):
        t, j = (int(v) for v in np.argwhere(scale <= 0)[0])
        raise ValueError(
            f"at checkpoint {ks[t]} the averages of resource {scenario.resources[j].name!r} are all 0: "
            "their relative spread is undefined (choose later checkpoints)"
        )
    per_resource = np.sqrt((std**2).mean(axis=1)) / scale
    spread = np.sqrt((per_resource**2).mean(axis=1))
    for a in (ks, spread, per_resource, mean, std):
        a.setflags(write=False)  # read-only, like every array the module returns
    fit = slice(start, None)
    return SeedSpread(
        checkpoints=ks,
        spread=spread,
        per_resource=per_resource,
        mean=mean,
        std=std,
        slope=_slope(ks[fit], spread[fit]),
        slope_per_resource=[_slope(ks[fit], per_resource[fit, j]) for j in range(per_resource.shape[1])],
        fit_from=int(ks[start]),
        seeds=seed_list,
        resources=[r.name for r in scenario.resources],
    )


def _combine(
    engines: list[Engine], ks: npt.NDArray[np.int64], workers: Optional[int]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Across-seed mean and sum of squared deviations (Welford, in seed order) per checkpoint."""
    n, m = engines[0].average.shape
    mean = np.zeros((len(ks), n, m))
    m2 = np.zeros((len(ks), n, m))
    stop = threading.Event()
    count = 0

    def fold(values: list[npt.NDArray[np.float64]]) -> None:
        nonlocal count
        count += 1
        x = np.stack(values)
        delta = x - mean
        mean[...] += delta / count
        m2[...] += delta * (x - mean)

    pool = min(len(engines), workers or os.cpu_count() or 1)
    if pool == 1:
        for e in engines:
            fold(_averages(e, ks, stop))
        return mean, m2
    with ThreadPoolExecutor(max_workers=pool) as ex:
        try:
            # Batches of `pool` runs, folded in seed order: memory for `pool` runs' averages.
            for i in range(0, len(engines), pool):
                for values in ex.map(lambda e: _averages(e, ks, stop), engines[i : i + pool]):
                    fold(values)
        except BaseException:
            stop.set()
            raise
    return mean, m2
