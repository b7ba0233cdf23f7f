"""Large values through the Python API: resource names have the run
names' length limit (1 to 100 characters), and an error quotes at most a short prefix of a
value, never the value itself, whichever front end (arguments, dict options, TOML text) it
came through."""

from __future__ import annotations

import re

import pytest

import aimd

SMALL = aimd.Scenario(aimd.Resource.paper(), aimd.Agents.tourist(4, seed=1))
RES = (32.0, 0.025, 0.7, 1 / 90)
MB = 1 << 20
# Longest message accepted: a name, a short prefix of the value, the expected range; a TOML
# syntax error quotes its line and a caret line (each cut to 200 bytes) below the position.
MAX_MESSAGE = 1000


def toml(name: str = "RAM", run: str = "r", extra: str = "") -> str:
    """A scenario file with the tourist agents' three resources, the first one named `name`."""
    resources = "".join(
        f'[[resources]]\nname = "{n}"\ncapacity = {c}\nalpha = 0.025\nbeta = 0.7\ngamma_norm = 0.011\n\n'
        for n, c in [(name, 32.0), ("CPU", 20.0), ("disk", 25.0)]
    )
    return (
        resources + f'[agents]\ntourist = {{ count = 4, seed = 1 }}\n\n[[runs]]\nname = "{run}"\nsteps = 5\n{extra}'
    )


def test_a_resource_name_of_100_characters_is_legal():
    r = aimd.Resource("é" * 100, *RES)
    assert r.name == "é" * 100
    s = aimd.Scenario.from_toml_str(toml(name="n" * 100))
    assert s.resources[0].name == "n" * 100


# (label, call, exception class, regex the message must match: the argument or key named,
# a prefix of the value, the length of the value or the limit)
CASES = [
    ("resource name 101", lambda: aimd.Resource("r" * 101, *RES), aimd.ScenarioError,
     r"^name = \"r{10,}.* is out of range: expected a non-empty name of at most 100 characters"),
    ("resource name 1 MB", lambda: aimd.Resource("r" * MB, *RES), aimd.ScenarioError,
     r"^name = \"rrrr.*\.\.\. \(1048578 bytes\) is out of range: expected a non-empty name of at most 100"),
    ("resource name empty", lambda: aimd.Resource("", *RES), aimd.ScenarioError, r"^name = \"\" is out of range"),
    ("toml resource name 101", lambda: aimd.Scenario.from_toml_str(toml(name="r" * 101)), aimd.ScenarioError,
     r"resources\[0\]\.name = \"rrr.*at most 100 characters"),
    ("toml resource name 1 MB", lambda: aimd.Scenario.from_toml_str(toml(name="r" * MB)), aimd.ScenarioError,
     r"resources\[0\]\.name = \"rrr.*\(1048578 bytes\)"),
    ("toml run name 1 MB", lambda: aimd.Scenario.from_toml_str(toml(run="x" * MB)), aimd.ScenarioError,
     r"runs\[0\]\.name = \"xxx.*\(1048578 bytes\).*directory name"),
    ("toml algorithm 10 MB", lambda: aimd.Scenario.from_toml_str(toml(extra=f'algorithm = "{"a" * (10 * MB)}"\n')),
     aimd.ScenarioError, r"algorithm = \"aaa.*\(10485762 bytes\)"),
    ("toml syntax error on a 1 MB line", lambda: aimd.Scenario.from_toml_str(toml(extra=f'algorithm = "{"a" * MB}\n')),
     aimd.ScenarioError, r"TOML parse error at line 28.*aaa.*\(1048594 bytes\)"),
    ("simulate algorithm 10 MB", lambda: aimd.simulate(SMALL, "x" * (10 * MB), steps=5), aimd.ScenarioError,
     r"^algorithm = \"xxx.*\.\.\. \(10485762 bytes\) is out of range"),
    ("simulate run 1 MB", lambda: aimd.simulate(SMALL, steps=5, run="x" * MB), aimd.ScenarioError, r"^run"),
    ("optimum method 1 MB", lambda: aimd.optimum(SMALL, "m" * MB), aimd.ScenarioError,
     r"^method = \"mmm+\.\.\.\"? is out of range"),
    ("sweep setting 1 MB", lambda: aimd.sweep(SMALL, grid={"s" * MB: [1, 2]}, steps=5), aimd.ScenarioError, r"sss"),
    ("sweep setting 1 MB, bad values", lambda: aimd.sweep(SMALL, grid={"s" * MB: "12"}, steps=5), aimd.ScenarioError,
     r"^grid\[.sss+\.\.\.\]"),
    ("control policy 1 MB", lambda: aimd.simulate(SMALL, steps=5, control={"policy": "p" * MB}), aimd.ScenarioError,
     r"^control.*unknown variant `ppp"),
    ("control policy string 1 MB", lambda: aimd.simulate(SMALL, steps=5, control="p" * MB), aimd.ScenarioError,
     r"^control.*unknown variant `ppp"),
    ("averaging kind 1 MB", lambda: aimd.simulate(SMALL, steps=5, averaging={"kind": "k" * MB}), aimd.ScenarioError,
     r"^averaging.*unknown variant `kkk"),
    ("stray key of 1 MB", lambda: aimd.simulate(SMALL, steps=5, averaging={"kind": "full", "w" * MB: 1}),
     aimd.ScenarioError, r"^averaging.*unknown field `www"),
    ("channel loss model 1 MB", lambda: aimd.simulate(SMALL, steps=5, channel={"loss": {"model": "l" * MB}}),
     aimd.ScenarioError, r"^channel.*unknown variant `lll"),
    ("population kind 1 MB", lambda: aimd.simulate(SMALL, steps=5, population=[(1, 0, "q" * MB)]), aimd.ScenarioError,
     r"^population\[0\]\.kind = .*qqq"),
    ("tourist n str 1 MB", lambda: aimd.Agents.tourist("9" * MB), aimd.ScenarioTypeError, r"^n = '9999.*\.\.\. \(str\)"),
]


@pytest.mark.parametrize("label, call, kind, pattern", CASES, ids=[c[0] for c in CASES])
def test_long_values_are_named_not_echoed(label, call, kind, pattern):
    with pytest.raises(kind) as info:
        call()
    message = str(info.value)
    assert len(message) < MAX_MESSAGE, f"{len(message)} characters: {message[:500]}"
    assert re.search(pattern, message, re.DOTALL), message
    assert isinstance(info.value, aimd.ScenarioError)
