"""One default seed everywhere: the same words give the same agents and runs in
Python and in a scenario file. The default is 0."""

from __future__ import annotations

import numpy as np

import aimd

RESOURCES = "".join(
    f"[[resources]]\nname = {r.name!r}\ncapacity = {r.capacity!r}\nalpha = {r.alpha!r}\nbeta = {r.beta!r}\n"
    f"gamma_norm = {r.gamma_norm!r}\n\n"
    for r in aimd.Resource.paper()
)


def _file(agents: str, runs: str = "") -> aimd.Scenario:
    return aimd.Scenario.from_toml_str(RESOURCES + f"[agents]\ntourist = {agents}\n" + runs)


def _terms(agents: aimd.Agents):
    return {k: v.tolist() for k, v in agents.terms().items()}


def test_default_tourist_seed_is_the_same_in_python_and_toml():
    from_file = _terms(_file("{ count = 60 }").agents)
    assert _terms(aimd.Agents.tourist(60)) == from_file
    assert _terms(aimd.Scenario.paper().agents) == from_file
    assert _terms(aimd.Agents.tourist(60, seed=0)) == from_file
    # ... and a seed still matters.
    assert _terms(aimd.Agents.tourist(60, seed=1)) == _terms(_file("{ count = 60, seed = 1 }").agents)
    assert _terms(aimd.Agents.tourist(60, seed=1)) != from_file


def test_default_run_seed_is_the_same_in_python_and_toml():
    file = _file("{ count = 60 }", '[[runs]]\nname = "s"\nalgorithm = "stochastic"\nsteps = 200\n')
    assert file.runs["s"].seed == 0
    a = aimd.simulate(file, run="s", optimum=False)
    b = aimd.simulate(aimd.Scenario.paper(), "stochastic", steps=200, optimum=False)
    assert np.array_equal(a.average, b.average)
