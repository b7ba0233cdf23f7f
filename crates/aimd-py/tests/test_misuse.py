"""Misuse of the Python API: every bad argument raises a ScenarioError that names the
argument, quotes the value and says what was expected.

A value out of range is a ``ScenarioError`` (a ``ValueError``); a value of the wrong type a
``ScenarioTypeError`` (a ``ScenarioError`` that is also a ``TypeError``).
"""

from __future__ import annotations

import re

import numpy as np
import pytest

import aimd

S = aimd.Scenario.paper(seed=1)
SMALL = aimd.Scenario(aimd.Resource.paper(), aimd.Agents.tourist(4, seed=1))
RES = (32.0, 0.025, 0.7, 1 / 90)
G = lambda x, s: x  # noqa: E731

OUT = aimd.ScenarioError
TYPE = aimd.ScenarioTypeError
U64 = r"an integer in \[1, 2\^64 - 1\]"

# (label, call, exception class, regex the message must match: argument, value, expectation)
CASES = [
    ("tourist n negative", lambda: aimd.Agents.tourist(-1), OUT, r"^n = -1 is out of range: expected an integer in \[1, "),
    ("tourist n 2**64", lambda: aimd.Agents.tourist(2**64), OUT, r"^n = 18446744073709551616 is out of range"),
    ("tourist n str", lambda: aimd.Agents.tourist("60"), TYPE, r"^n = '60' \(str\) has the wrong type: expected an integer"),
    ("tourist n float", lambda: aimd.Agents.tourist(1.5), TYPE, r"^n = 1\.5 \(float\)"),
    ("tourist n bool", lambda: aimd.Agents.tourist(True), TYPE, r"^n = True \(bool\)"),
    ("tourist n numpy bool", lambda: aimd.Agents.tourist(np.bool_(True)), TYPE, r"^n = "),
    ("tourist seed negative", lambda: aimd.Agents.tourist(3, seed=-1), OUT, r"^seed = -1 is out of range: expected an integer in \[0, 2\^64 - 1\]"),
    ("tourist seed 2**64", lambda: aimd.Agents.tourist(3, seed=2**64), OUT, r"^seed = 18446744073709551616"),
    ("tourist long str", lambda: aimd.Agents.tourist("x" * 100_000), TYPE, r"^n = 'xxxxxxxx.*\.\.\. \(str\)"),
    ("paper seed", lambda: aimd.Scenario.paper(seed=-2), OUT, r"^seed = -2 is out of range"),
    ("paper seed str", lambda: aimd.Scenario.paper(seed="1"), TYPE, r"^seed = '1' \(str\)"),
    ("step 2**64", lambda: aimd.Engine(SMALL).step(2**64), OUT, rf"^k = 18446744073709551616 is out of range: expected {U64}"),
    ("step 0", lambda: aimd.Engine(SMALL).step(0), OUT, rf"^k = 0 is out of range: expected {U64}"),
    ("step float", lambda: aimd.Engine(SMALL).step(2.0), TYPE, r"^k = 2\.0 \(float\)"),
    ("resource capacity str", lambda: aimd.Resource("RAM", "32", *RES[1:]), TYPE, r"^capacity = '32' \(str\) has the wrong type: expected a real number"),
    ("resource name int", lambda: aimd.Resource(1, *RES), TYPE, r"^name = 1 \(int\)"),
    ("resource alpha None", lambda: aimd.Resource("RAM", 32.0, None, 0.7, 1 / 90), TYPE, r"^alpha = None \(NoneType\)"),
    ("resource beta list", lambda: aimd.Resource("RAM", 32.0, 0.025, [0.7], 1 / 90), TYPE, r"^beta = \[0\.7\] \(list\)"),
    ("resource threshold str", lambda: aimd.Resource("RAM", *RES, threshold="1"), TYPE, r"^threshold = '1' \(str\)"),
    ("resource capacity huge int", lambda: aimd.Resource("RAM", 10**400, *RES[1:]), OUT, r"^capacity = 1000000.*\.\.\. is out of range"),
    ("resource capacity bool", lambda: aimd.Resource("RAM", True, *RES[1:]), TYPE, r"^capacity = True \(bool\)"),
    ("resource beta range", lambda: aimd.Resource("RAM", 32.0, 0.025, 1.5, 1 / 90), OUT, r"^beta = 1\.5 is out of range: expected"),
    ("scenario agents", lambda: aimd.Scenario(aimd.Resource.paper(), "agents"), TYPE, r"^agents = 'agents' \(str\) has the wrong type: expected an aimd\.Agents"),
    ("scenario resources item", lambda: aimd.Scenario(["RAM"], aimd.Agents.tourist(3)), TYPE, r"^resources\[0\] = 'RAM' \(str\)"),
    ("scenario resources str", lambda: aimd.Scenario("RAM", aimd.Agents.tourist(3)), TYPE, r"^resources = 'RAM' \(str\)"),
    ("from_toml path", lambda: aimd.Scenario.from_toml(3), TYPE, r"^path = 3 \(int\)"),
    ("from_toml_str bytes", lambda: aimd.Scenario.from_toml_str(b"x"), TYPE, r"^text = b'x' \(bytes\)"),
    ("from_toml_str base_dir", lambda: aimd.Scenario.from_toml_str("x", base_dir=3), TYPE, r"^base_dir = 3 \(int\)"),
    ("from_csv path", lambda: aimd.Agents.from_csv(None), TYPE, r"^path = None \(NoneType\)"),
    ("from_terms n", lambda: aimd.Agents.from_terms([0], [0], [1.0], [2.0], n=-1), OUT, r"^n = -1 is out of range: expected an integer in \[0, "),
    ("from_terms m str", lambda: aimd.Agents.from_terms([0], [0], [1.0], [2.0], m="1"), TYPE, r"^m = '1' \(str\)"),
    ("from_terms uint64 2**63", lambda: aimd.Agents.from_terms(np.array([2**63], dtype=np.uint64), [0], [1.0], [2.0], n=2, m=1), OUT, r"9223372036854775808"),
    ("from_terms int 2**64", lambda: aimd.Agents.from_terms([2**64], [0], [1.0], [2.0]), OUT, r"^agent\[0\] = 18446744073709551616 is out of range"),
    ("from_terms agent str", lambda: aimd.Agents.from_terms("0", [0], [1.0], [2.0]), TYPE, r"^agent = '0' \(str\)"),
    ("from_terms negative", lambda: aimd.Agents.from_terms([0, -3], [0, 0], [1.0, 1.0], [2.0, 2.0]), OUT, r"^agent\[1\] = -3 is out of range: expected an index >= 0"),
    ("custom n 2**64", lambda: aimd.Agents.custom(2**64, 2, gradient=G, cost=G), OUT, r"^n = 18446744073709551616 is out of range"),
    ("custom m float", lambda: aimd.Agents.custom(2, 2.0, gradient=G, cost=G), TYPE, r"^m = 2\.0 \(float\)"),
    ("custom gradient", lambda: aimd.Agents.custom(2, 2, gradient=1.0, cost=G), TYPE, r"^gradient = 1\.0 \(float\) has the wrong type: expected a callable"),
    ("simulate scenario", lambda: aimd.simulate("paper"), TYPE, r"^scenario = 'paper' \(str\) has the wrong type: expected an aimd\.Scenario"),
    ("simulate steps 2**64", lambda: aimd.simulate(S, steps=2**64), OUT, rf"^steps = 18446744073709551616 is out of range: expected {U64}"),
    ("simulate steps str", lambda: aimd.simulate(S, steps="10"), TYPE, r"^steps = '10' \(str\)"),
    ("simulate seed", lambda: aimd.simulate(S, steps=5, seed=-1), OUT, r"^seed = -1 is out of range"),
    ("simulate delay", lambda: aimd.simulate(S, steps=5, delay=-1), OUT, r"^delay = -1 is out of range"),
    ("simulate record_every", lambda: aimd.simulate(S, steps=5, record_every=0), OUT, r"^record_every = 0 is out of range"),
    ("simulate threads", lambda: aimd.simulate(S, steps=5, threads=2**70), OUT, r"^threads = 1180591620717411303424 is out of range"),
    ("simulate algorithm", lambda: aimd.simulate(S, 3, steps=5), TYPE, r"^algorithm = 3 \(int\)"),
    ("simulate run", lambda: aimd.simulate(S, steps=5, run=3), TYPE, r"^run = 3 \(int\)"),
    ("simulate optimum", lambda: aimd.simulate(S, steps=5, optimum=3), TYPE, r"^optimum = 3 \(int\)"),
    ("trace uint64 2**63", lambda: aimd.simulate(S, steps=5, trace=np.array([2**63], dtype=np.uint64)), OUT, r"trace\[0\] = 9223372036854775808"),
    ("trace 2**64", lambda: aimd.simulate(S, steps=5, trace=[2**64]), OUT, r"^trace\[0\] = 18446744073709551616 is out of range"),
    ("trace str", lambda: aimd.simulate(S, steps=5, trace="42"), TYPE, r"^trace = '42' \(str\)"),
    ("trace float", lambda: aimd.simulate(S, steps=5, trace=[1.5]), OUT, r"^trace has dtype float64: expected an array of integers"),
    ("channel nan", lambda: aimd.simulate(S, steps=5, channel={"loss": {"model": "independent", "p": float("nan")}}), OUT, r"^channel\.loss\.p = NaN is out of range"),
    ("channel str", lambda: aimd.simulate(S, steps=5, channel="lossy"), TYPE, r"^channel = 'lossy' \(str\)"),
    ("channel value type", lambda: aimd.simulate(S, steps=5, channel={"loss": {"model": "independent", "p": "0.1"}}), OUT, r"^channel\.loss = \{'model': 'independent', 'p': '0\.1'\}: invalid type: string \"0\.1\", expected f64"),
    ("averaging steps nan", lambda: aimd.simulate(S, steps=5, averaging={"kind": "window", "steps": float("nan")}), OUT, r"^averaging = \{'kind': 'window', 'steps': nan\}: invalid type: floating point `NaN`, expected usize"),
    ("averaging weight nan", lambda: aimd.simulate(S, steps=5, averaging={"kind": "exponential", "weight": float("nan")}), OUT, r"^averaging\.weight = NaN is out of range"),
    ("averaging int", lambda: aimd.simulate(S, steps=5, averaging=3), TYPE, r"^averaging = 3 \(int\)"),
    ("population step 2**64", lambda: aimd.simulate(S, steps=5, population=[(2**64, 0, "leave")]), OUT, r"^population\[0\]\.step = 18446744073709551616 is out of range"),
    ("population agent", lambda: aimd.simulate(S, steps=5, population=[(1, -1, "leave")]), OUT, r"^population\[0\]\.agent = -1 is out of range"),
    ("population kind", lambda: aimd.simulate(S, steps=5, population=[(1, 0, 7)]), TYPE, r"^population\[0\]\.kind = 7 \(int\)"),
    ("population tuple", lambda: aimd.simulate(S, steps=5, population=[(1, 0)]), TYPE, r"^population\[0\] = \(1, 0\) \(tuple\)"),
    ("population int", lambda: aimd.simulate(S, steps=5, population=5), TYPE, r"^population = 5 \(int\)"),
    ("population nan", lambda: aimd.simulate(S, steps=5, population={"random": {"initial": 3, "arrival_rate": float("nan"), "mean_lifetime": 5.0, "cap": 10}}), OUT, r"^population\.random\.arrival_rate = NaN is out of range"),
    ("control int", lambda: aimd.simulate(S, steps=5, control=0.01), TYPE, r"^control = 0\.01 \(float\)"),
    ("engine scenario", lambda: aimd.Engine(None), TYPE, r"^scenario = None \(NoneType\)"),
    ("engine seed", lambda: aimd.Engine(SMALL, seed=2**64), OUT, r"^seed = 18446744073709551616"),
    ("optimum scenario", lambda: aimd.optimum(3), TYPE, r"^scenario = 3 \(int\)"),
    ("optimum method", lambda: aimd.optimum(S, 3), TYPE, r"^method = 3 \(int\)"),
    ("optimum method name", lambda: aimd.optimum(S, "newton"), OUT, r"^method = \"newton\" is out of range"),
    ("optimum max_iter", lambda: aimd.optimum(S, max_iter=2**40), OUT, r"^max_iter = 1099511627776 is out of range: expected an integer in \[1, 2\^32 - 1\]"),
    ("optimum tolerance", lambda: aimd.optimum(S, tolerance="tight"), TYPE, r"^tolerance = 'tight' \(str\)"),
    ("optimum verbose", lambda: aimd.optimum(S, verbose="yes"), TYPE, r"^verbose = 'yes' \(str\) has the wrong type: expected True or False"),
]


@pytest.mark.parametrize("label, call, kind, pattern", CASES, ids=[c[0] for c in CASES])
def test_misuse_names_the_argument(label, call, kind, pattern):
    with pytest.raises(kind) as info:
        call()
    message = str(info.value)
    assert re.search(pattern, message), message
    assert len(message) < 300, message
    assert isinstance(info.value, aimd.ScenarioError)
    assert isinstance(info.value, ValueError)


def test_type_errors_are_also_type_errors():
    assert issubclass(aimd.ScenarioTypeError, aimd.ScenarioError)
    assert issubclass(aimd.ScenarioTypeError, TypeError)
    assert issubclass(aimd.ScenarioTypeError, ValueError)
    with pytest.raises(TypeError):
        aimd.Agents.tourist("60")


def test_numpy_scalars_are_numbers():
    """numpy integers and floats are accepted where Python numbers are."""
    a = aimd.Agents.tourist(np.int64(3), seed=np.uint64(1))
    assert a.n == 3
    r = aimd.Resource("RAM", np.float32(32.0), np.float64(0.025), 0.7, 1 / 90, threshold=np.int8(1))
    assert r.capacity == 32.0 and r.threshold == 1.0
    e = aimd.Engine(SMALL)
    assert e.step(np.int32(3)) == 3
