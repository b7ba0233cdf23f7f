"""Arrays handed out by aimd are read-only for good: ``setflags(write=True)`` is refused, so
results cannot be changed under later readers."""

from __future__ import annotations

import numpy as np
import pytest

import aimd


def _arrays(obj, prefix):
    """Every numpy array reachable from the public attributes of ``obj`` (one level of dicts)."""
    for name in dir(obj):
        if name.startswith("_"):
            continue
        value = getattr(obj, name)
        if isinstance(value, np.ndarray):
            yield f"{prefix}.{name}", value
        elif isinstance(value, dict):
            for key, item in value.items():
                if isinstance(item, np.ndarray):
                    yield f"{prefix}.{name}[{key!r}]", item
                elif isinstance(item, aimd.Trace):
                    yield from _arrays(item, f"{prefix}.{name}[{key!r}]")
        elif isinstance(value, aimd.Optimum):
            yield from _arrays(value, f"{prefix}.{name}")


def _handed_out():
    s = aimd.Scenario.paper(seed=1)
    r = aimd.simulate(s, "stochastic", steps=50, record_every=10, trace=[3])
    e = aimd.Engine(s)
    e.step(5)
    agents = s.agents.with_alpha(np.full((60, 3), 0.02)).with_beta(np.full((60, 3), 0.5))
    x = np.ones((60, 3))
    found = list(_arrays(r, "result")) + list(_arrays(e, "engine")) + list(_arrays(aimd.optimum(s), "optimum"))
    found += list(_arrays(agents, "agents")) + list(_arrays(s, "scenario"))
    found += [("engine.gradient()", e.gradient()), ("agents.cost()", agents.cost(x)), ("agents.gradient()", agents.gradient(x))]
    found += [(f"agents.terms()[{k!r}]", v) for k, v in agents.terms().items()]
    sweep = aimd.sweep(s, {"algorithm": ["deterministic", "stochastic"], "threshold": [1.0, 0.98]}, steps=20,
                       record_every=10)
    found += list(_arrays(sweep, "sweep"))
    return found


HANDED_OUT = _handed_out()


def test_every_kind_of_array_is_covered():
    names = {n for n, _ in HANDED_OUT}
    for must in ["result.average", "result.demand", "result.timeseries['resource']", "result.traces[3].average",
                 "result.reference.x", "engine.demand", "engine.average", "optimum.x", "agents.alpha",
                 "scenario.capacities", "sweep.table['resource']", "sweep.table['algorithm']",
                 "sweep.table['threshold_set']", "sweep.table['sum_average']", "sweep.table['run']",
                 "sweep.reference.x"]:
        assert must in names, sorted(names)


@pytest.mark.parametrize("name, arr", HANDED_OUT, ids=[n for n, _ in HANDED_OUT])
def test_arrays_cannot_be_made_writable(name, arr):
    assert not arr.flags.writeable, name
    with pytest.raises(ValueError):
        arr.setflags(write=True)
    with pytest.raises(ValueError):
        arr.flat[0] = arr.flat[0]


def test_engine_snapshot_survives_a_write_attempt():
    e = aimd.Engine(aimd.Scenario.paper(seed=1))
    e.step(10)
    before = e.demand.copy()
    with pytest.raises(ValueError):
        e.demand.setflags(write=True)
    assert np.array_equal(e.demand, before)
