"""Absurd sizes fail fast: every allocation whose size comes from the
arguments is estimated and checked against ``max_memory`` first (default: the memory
available on the machine), raising ``ScenarioError`` that names the key, the bytes needed
and the limit, instead of killing the interpreter. None of these tests allocates what it
asks for: a missing check would abort the test process.
"""

from __future__ import annotations

import pathlib
import re
import sys

import numpy as np
import pytest

import aimd

S = aimd.Scenario.paper(seed=1)
RES = aimd.Resource.paper()
G = lambda x, s: x  # noqa: E731
C = lambda x, s: x.sum(axis=1)  # noqa: E731

# "<key> = <value> needs about 3.2 TiB (3518437208883 bytes) of memory, more than the limit of ..."
MEMORY = r"needs about [0-9.]+ \w+ \((\d+) bytes\) of memory, more than the limit of [0-9.]+ \w+ \((\d+) bytes, "


def refused(call, key: str) -> str:
    """Runs ``call``, expects a memory ScenarioError for ``key``; returns the message."""
    with pytest.raises(aimd.ScenarioError) as info:
        call()
    msg = str(info.value)
    assert msg.startswith(f"{key} = "), msg
    m = re.search(MEMORY, msg)
    assert m is not None, msg
    needed, limit = int(m.group(1)), int(m.group(2))
    assert needed > limit, msg
    return msg


@pytest.mark.parametrize("n", [10**12, 2**63 - 1])
def test_tourist_counts_beyond_memory(n):
    msg = refused(lambda: aimd.Agents.tourist(n), "agents.count")
    assert f"agents.count = {n} needs" in msg


def test_from_terms_with_huge_n_or_m():
    refused(lambda: aimd.Agents.from_terms([0], [0], [1.0], [2.0], n=10**13), "n")
    refused(lambda: aimd.Agents.from_terms([0], [0], [1.0], [2.0], m=2**50), "m")


@pytest.mark.parametrize(
    "agent",
    [np.array([0, 2**63], dtype=np.uint64), np.array([0, 2**64 - 1], dtype=np.uint64), [0, 10**12]],
    ids=["2**63", "2**64-1", "10**12"],
)
def test_a_huge_agent_index_names_the_inferred_n_and_its_entry(agent):
    """``n`` was not given: the message says it was inferred, from which entry, and why that
    entry cannot be right, instead of a memory error about an ``n`` the user never wrote."""
    index = int(agent[1])
    with pytest.raises(aimd.ScenarioError) as info:
        aimd.Agents.from_terms(agent, [0, 0], [1.0, 1.0], [2.0, 2.0])
    msg = str(info.value)
    assert msg.startswith(
        f"agent[1] = {index} is the largest agent index, so n (not given: one more than the largest agent "
        f"index) would be {index + 1}, but 2 term(s) can give at most 2 agents a term"
    ), msg
    assert "memory" not in msg, msg


def test_a_huge_resource_index_names_the_inferred_m_and_its_entry():
    with pytest.raises(aimd.ScenarioError) as info:
        aimd.Agents.from_terms([0, 0, 0], [0, 10**12, 1], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0])
    msg = str(info.value)
    assert msg.startswith(
        "resource[1] = 1000000000000 is the largest resource index, so m (not given: one more than the "
        "largest resource index) would be 1000000000001, but 3 term(s) can give at most 3 resources a term"
    ), msg


def test_an_inferred_n_beyond_the_memory_limit_names_its_entry():
    agents = np.arange(300)
    msg = refused(
        lambda: aimd.Agents.from_terms(agents, np.zeros(300, dtype=int), 1.0, 2.0, max_memory="1K"),
        "n (one more than the largest agent index, agent[299] = 299)",
    )
    assert "n (one more than the largest agent index, agent[299] = 299) = 300 needs" in msg
    # Given, it is named as given; an entry beyond it by its own name, not the core's.
    refused(lambda: aimd.Agents.from_terms(agents, np.zeros(300, dtype=int), 1.0, 2.0, n=300, max_memory="1K"), "n")
    with pytest.raises(aimd.ScenarioError, match=r"^agent\[1\] = 5 is out of range: expected an agent index in 0\.\.3"):
        aimd.Agents.from_terms([0, 5, 1, 2], [0, 0, 0, 0], 1.0, 2.0, n=3)


def test_custom_costs_of_absurd_size_are_refused_when_a_run_would_start():
    a = aimd.Agents.custom(10**12, 3, gradient=G, cost=C)
    s = aimd.Scenario(RES, a)
    refused(lambda: aimd.simulate(s, steps=10), "agents")
    refused(lambda: aimd.Engine(s), "agents")
    # A per-agent array broadcast to (n, m) would be as large.
    refused(lambda: a.with_alpha(0.01), "alpha")
    refused(lambda: a.with_beta([0.5, 0.6, 0.7]), "beta")


def test_traces_and_records_over_absurd_steps():
    refused(lambda: aimd.simulate(S, steps=10**12, trace=[0], record_every=10**12, optimum=False), "trace")
    refused(lambda: aimd.simulate(S, steps=10**12, record_every=1, optimum=False), "record_every")


def test_random_churn_is_drawn_over_the_steps_that_run():
    churn = {"random": {"initial": 30, "arrival_rate": 0.5, "mean_lifetime": 1.0, "cap": 60, "seed": 2}}
    refused(
        lambda: aimd.simulate(S, steps=10**12, record_every=10**12, optimum=False, population=churn),
        "population.random",
    )
    r = aimd.simulate(S, steps=50, record_every=10, optimum=False, population=churn)
    assert r.steps == 50


def test_max_memory_lowers_and_raises_the_limit():
    # Tourist costs take 4 bytes per agent: 400 KB here.
    msg = refused(lambda: aimd.Agents.tourist(100_000, max_memory="256K"), "agents.count")
    assert "(262144 bytes, the limit given)" in msg
    assert aimd.Agents.tourist(1000, max_memory=1 << 30).n == 1000
    refused(lambda: aimd.simulate(S, steps=100_000, record_every=1, optimum=False, max_memory="16M"), "record_every")
    r = aimd.simulate(S, steps=100, optimum=False, max_memory="64M")
    assert r.steps == 100
    refused(lambda: aimd.Engine(S, averaging={"kind": "window", "steps": 100_000}, max_memory="16M"), "averaging.steps")
    refused(lambda: aimd.Agents.from_terms([0], [0], [1.0], [2.0], n=999_999, max_memory="1M"), "n")
    # The limit holds only for the call it is given to.
    assert aimd.Agents.tourist(100_000).n == 100_000


@pytest.mark.parametrize(
    "bad, cls, pattern",
    [
        ("lots", aimd.ScenarioError, r"^max_memory = \"lots\" is out of range: expected a size in bytes"),
        ("0", aimd.ScenarioError, r"^max_memory = \"0\""),
        (0, aimd.ScenarioError, r"^max_memory = 0 is out of range: expected an integer in \[1, "),
        (-1, aimd.ScenarioError, r"^max_memory = -1 is out of range"),
        (1.5, aimd.ScenarioTypeError, r"^max_memory = 1\.5 \(float\) has the wrong type"),
        (True, aimd.ScenarioTypeError, r"^max_memory = True \(bool\)"),
    ],
)
def test_max_memory_is_checked_and_named(bad, cls, pattern):
    for call in (
        lambda: aimd.Agents.tourist(10, max_memory=bad),
        lambda: aimd.simulate(S, steps=10, max_memory=bad),
        lambda: aimd.Engine(S, max_memory=bad),
        lambda: aimd.Scenario.from_toml_str(aimd.example_scenario(), max_memory=bad),
    ):
        with pytest.raises(cls, match=pattern):
            call()


def test_scenario_files_are_checked(tmp_path: pathlib.Path):
    text = aimd.example_scenario().replace("count = 60", "count = 1000000000000")
    assert "count = 1000000000000" in text
    refused(lambda: aimd.Scenario.from_toml_str(text), "agents.tourist.count")
    msg = refused(lambda: aimd.Scenario.from_toml_str(aimd.example_scenario(), max_memory=200), "agents.tourist.count")
    assert "the limit given" in msg


@pytest.mark.skipif(sys.platform == "win32", reason="no /dev/zero")
def test_an_agents_csv_that_never_ends_fails_fast():
    with pytest.raises(aimd.ScenarioError, match=r"^/dev/zero:1: .*longer than 4096 bytes"):
        aimd.Agents.from_csv("/dev/zero")
    with pytest.raises(aimd.ScenarioError, match=r"/dev/zero"):
        aimd.Scenario.from_toml("/dev/zero")
