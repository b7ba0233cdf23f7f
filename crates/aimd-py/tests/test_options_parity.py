"""The dict options of ``simulate`` accept exactly what the scenario file's keys accept:
the same dict is either a valid run in both front ends (with the same numbers) or an error
in both that names the same key."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import aimd

STEPS = 30
# The paper's resources and 60 tourist agents, as a scenario file.
HEAD = "".join(
    f"[[resources]]\nname = {r.name!r}\ncapacity = {r.capacity!r}\nalpha = {r.alpha!r}\nbeta = {r.beta!r}\n"
    f"gamma_norm = {r.gamma_norm!r}\nthreshold = {r.threshold!r}\n\n"
    for r in aimd.Resource.paper()
) + "[agents]\ntourist = { count = 60, seed = 1 }\n"


def toml_value(v) -> str:
    """A Python value as a TOML inline value."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(type(v))


def run_toml(key, value):
    text = HEAD + f'\n[[runs]]\nname = "r"\nsteps = {STEPS}\noptimum = false\n{key} = {toml_value(value)}\n'
    s = aimd.Scenario.from_toml_str(text)
    return aimd.simulate(s, run="r")


def run_python(key, value):
    s = aimd.Scenario(aimd.Resource.paper(), aimd.Agents.tourist(60, seed=1))
    return aimd.simulate(s, steps=STEPS, optimum=False, **{key: value})


CHURN = {"initial": 40, "arrival_rate": 0.5, "mean_lifetime": 10.0, "cap": 60, "seed": 2}

VALID = [
    ("control", {"policy": "integral", "gain": 0.01}),
    ("control", {"policy": "integral", "gain": 0.05, "min_threshold": 0.6, "max_threshold": 1.2}),
    ("control", {"policy": "fixed"}),
    ("channel", {"loss": {"model": "independent", "p": 0.3}}),
    ("channel", {"loss": {"model": "gilbert_elliott", "good_to_bad": 0.1, "bad_to_good": 0.3, "loss_good": 0.0, "loss_bad": 0.5}}),
    ("channel", {"extra_delay": {"model": "uniform", "max": 3}}),
    ("channel", {"loss": {"model": "none"}, "extra_delay": {"model": "per_agent", "steps": [i % 3 for i in range(60)]}}),
    ("averaging", {"kind": "window", "steps": 5}),
    ("averaging", {"kind": "exponential", "weight": 0.2}),
    ("averaging", {"kind": "full"}),
    ("population", {"leave": [{"step": 5, "agents": [0, 1]}], "join": [{"step": 8, "agents": [2]}]}),
    ("population", {"leave": []}),
    ("population", {"random": CHURN}),
    ("capacity", {"change": [{"step": 10, "scale": 0.5}], "band": 0.2}),
    ("capacity", {"ramp": [{"from": 5, "to": 25, "value": [20, 15, 30]}], "periodic": {"period": 7, "amplitude": [0.1, 0, 0.3], "phase": 3}}),
    ("capacity", {"change": [{"step": 3, "scale": 1}]}),
]

# (option, dict, a key or value the message must name in both front ends)
INVALID = [
    ("control", {"policy": "integral", "gain": 0.01, "gian": 1}, "gian"),
    ("control", {"policy": "pid", "gain": 0.1}, "pid"),
    ("control", {"policy": "integral"}, "gain"),
    ("control", {"policy": "integral", "gain": 0.0}, "gain"),
    ("control", {"policy": "integral", "gain": float("nan")}, "gain"),
    ("channel", {"lose": {}}, "lose"),
    ("channel", {"loss": {"model": "independent", "q": 0.1}}, "q"),
    ("channel", {"loss": {"model": "independent", "p": float("nan")}}, "p"),
    ("channel", {"loss": {"model": "independent", "p": 1.5}}, "p"),
    ("channel", {"loss": {"model": "bursty"}}, "bursty"),
    ("channel", {"extra_delay": {"model": "uniform", "max": -1}}, "max"),
    ("averaging", {"kind": "median"}, "median"),
    ("averaging", {"kind": "window", "steps": 0}, "steps"),
    ("averaging", {"kind": "window", "steps": 2.5}, "steps"),
    ("averaging", {"kind": "exponential", "weight": float("nan")}, "weight"),
    ("averaging", {"kind": "window"}, "steps"),
    ("population", {"leave": [{"step": 5, "agent": [1]}]}, "agent"),
    ("population", {"leave": [{"step": 5, "agents": [60]}]}, "agent"),
    ("population", {"random": {**CHURN, "cap": 70}}, "cap"),
    ("population", {"random": {**CHURN, "lifetime": 3.0}}, "lifetime"),
    ("population", {"rand": {}}, "rand"),
    ("capacity", {"chnage": []}, "chnage"),
    ("capacity", {"change": [{"step": 10}]}, "give exactly one of `value`"),
    ("capacity", {"change": [{"step": 40, "scale": 0.5}]}, "capacity.change[0].step = 40"),
    ("capacity", {"change": [{"step": 10, "value": [1, 2]}]}, "capacity.change[0].value: 2 values given"),
    ("capacity", {"change": [{"step": 10, "scale": -0.5}]}, "capacity.change[0].scale[0] = -0.5"),
    ("capacity", {"change": [{"step": 10, "scale": float("nan")}]}, "capacity.change[0].scale[0] = NaN"),
    ("capacity", {"ramp": [{"from": 10, "to": 5, "scale": 0.5}]}, "capacity.ramp[0].to = 5"),
    ("capacity", {"periodic": {"period": 1, "amplitude": 0.1}}, "capacity.periodic.period = 1"),
    ("capacity", {"periodic": {"period": 10, "amplitude": 1.5}}, "capacity.periodic.amplitude[0] = 1.5"),
    ("capacity", {"band": 2.0}, "capacity.band = 2"),
    ("capacity", {"change": [{"step": 5, "scale": 0.5, "when": 1}]}, "unknown field `when`"),
    # An unknown key in every table of every option.
    ("channel", {"loss": {"model": "gilbert_elliott", "good_to_bad": 0.1, "bad_to_good": 0.3, "loss_good": 0.0, "loss_bad": 0.5, "p": 0.1}}, "unknown field `p`"),
    ("channel", {"extra_delay": {"model": "uniform", "max": 2, "steps": [1]}}, "unknown field `steps`"),
    ("channel", {"extra_delay": {"model": "per_agent", "steps": [0] * 60, "max": 1}}, "unknown field `max`"),
    ("averaging", {"kind": "window", "steps": 5, "weight": 0.1}, "unknown field `weight`"),
    ("averaging", {"kind": "exponential", "weight": 0.1, "steps": 5}, "unknown field `steps`"),
    ("control", {"policy": "integral", "gain": 0.01, "min": 0.5}, "unknown field `min`"),
    ("population", {"join": [{"step": 5, "agents": [1], "when": 3}]}, "unknown field `when`"),
]

# Stray keys in variants without parameters (serde itself skips unknown fields of internally
# tagged unit variants; the core's types reject them), named with the variant written and the
# variants that take the key.
STRAY = [
    ("control", {"policy": "fixed", "gain": 0.1},
     "unknown field `gain`: policy `fixed` takes no parameters; `gain` is a parameter of policy `integral`"),
    ("channel", {"loss": {"model": "none", "p": 0.5}},
     "unknown field `p`: loss model `none` takes no parameters; `p` is a parameter of loss model `independent`"),
    ("channel", {"extra_delay": {"model": "none", "steps": [1, 2]}},
     "unknown field `steps`: extra_delay model `none` takes no parameters; `steps` is a parameter of "
     "extra_delay model `per_agent`"),
    ("averaging", {"kind": "full", "weight": 0.5},
     "unknown field `weight`: averaging kind `full` takes no parameters; `weight` is a parameter of averaging "
     "kind `exponential`"),
]


@pytest.mark.parametrize("key, value", VALID, ids=[f"{k}-{i}" for i, (k, _) in enumerate(VALID)])
def test_valid_dicts_give_the_same_run(key, value):
    a, b = run_toml(key, value), run_python(key, value)
    assert np.array_equal(a.average, b.average)
    assert np.array_equal(a.events, b.events)
    assert np.array_equal(a.bits_lost, b.bits_lost)


def _check_both_reject(key, value, named):
    with pytest.raises(aimd.ScenarioError) as toml_err:
        run_toml(key, value)
    with pytest.raises(aimd.ScenarioError) as py_err:
        run_python(key, value)
    for front, err in [("toml", toml_err), ("python", py_err)]:
        assert named in str(err.value), f"{front}: {err.value}"


@pytest.mark.parametrize("key, value, named", INVALID, ids=[f"{k}-{n}" for k, _, n in INVALID])
def test_invalid_dicts_fail_alike(key, value, named):
    _check_both_reject(key, value, named)


@pytest.mark.parametrize("key, value, named", STRAY, ids=[f"{k}-{i}" for i, (k, _, _) in enumerate(STRAY)])
def test_stray_keys_in_parameterless_variants_fail_alike(key, value, named):
    _check_both_reject(key, value, named)


def test_string_shorthands_are_the_tagged_dicts():
    s = aimd.Scenario(aimd.Resource.paper(), aimd.Agents.tourist(60, seed=1))
    a = aimd.simulate(s, steps=STEPS, optimum=False, averaging="full", control="fixed")
    b = run_toml("averaging", {"kind": "full"})
    assert np.array_equal(a.average, b.average)
