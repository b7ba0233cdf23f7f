"""Progress for long Python runs: ``progress=True`` (tqdm when installed, else a
plain line) and ``callback=`` every N steps; the numbers do not change, and the run stays
interruptible."""

from __future__ import annotations

import builtins
import sys

import numpy as np
import pytest

import aimd


@pytest.fixture(scope="module")
def s():
    return aimd.Scenario.paper(seed=1)


def test_callback_every_n_steps_does_not_change_the_run(s):
    seen = []
    r = aimd.simulate(s, steps=1000, optimum=False, callback=lambda k, K: seen.append((k, K)), callback_every=250)
    assert seen == [(250, 1000), (500, 1000), (750, 1000)]  # the last step is the result itself
    plain = aimd.simulate(s, steps=1000, optimum=False)
    assert np.array_equal(r.average, plain.average) and r.complete


def test_callback_default_interval_is_a_hundredth(s):
    seen = []
    aimd.simulate(s, steps=500, optimum=False, callback=lambda k, K: seen.append(k))
    assert seen == list(range(5, 500, 5))


def test_callback_returning_false_stops_the_run(s):
    r = aimd.simulate(s, steps=1000, optimum=False, callback=lambda k, K: k < 300, callback_every=100)
    assert not r.complete and r.steps == 300 and r.requested_steps == 1000


def test_callback_stops_a_delayed_run_at_its_step(s):
    # delay 4: the run advances in blocks of up to 4 steps; the callback's steps (multiples of
    # 7) end a block, so it is called at them and its stop comes there, with the numbers of
    # the same run stepped one step at a time.
    seen = []

    def stop_at_35(k, K):
        seen.append(k)
        return k < 35

    r = aimd.simulate(s, steps=1000, delay=4, optimum=False, callback=stop_at_35, callback_every=7)
    assert seen == list(range(7, 36, 7))
    assert not r.complete and r.steps == 35
    e = aimd.Engine(s, "deterministic", delay=4)
    for _ in range(35):
        e.step()
    assert np.array_equal(r.demand, e.demand) and np.array_equal(r.average, e.average)


def test_callback_exception_propagates(s):
    def boom(k, K):
        raise KeyboardInterrupt  # as Ctrl-C inside the callback would

    with pytest.raises(KeyboardInterrupt):
        aimd.simulate(s, steps=1000, optimum=False, callback=boom, callback_every=10)

    def bad(k, K):
        raise ZeroDivisionError("x")

    with pytest.raises(ZeroDivisionError):
        aimd.simulate(s, steps=1000, optimum=False, callback=bad, callback_every=10)


def test_bad_progress_arguments(s):
    with pytest.raises(aimd.ScenarioTypeError, match=r"^callback = 3 \(int\)"):
        aimd.simulate(s, steps=10, callback=3)
    with pytest.raises(aimd.ScenarioError, match=r"^callback_every = 0 is out of range"):
        aimd.simulate(s, steps=10, callback=print, callback_every=0)
    with pytest.raises(aimd.ScenarioTypeError, match=r"^callback_every = 5 \(int\).*unless callback= is given"):
        aimd.simulate(s, steps=10, callback_every=5)
    with pytest.raises(aimd.ScenarioTypeError, match=r"^progress = 'yes' \(str\)"):
        aimd.simulate(s, steps=10, progress="yes")


def test_progress_bar_with_tqdm(s, capsys):
    pytest.importorskip("tqdm")
    r = aimd.simulate(s, steps=2000, optimum=False, progress=True)
    err = capsys.readouterr().err
    assert "2000/2000" in err or "2.00k/2.00k" in err, err
    assert r.complete


def test_progress_line_without_tqdm(s, capsys, monkeypatch):
    real_import = builtins.__import__

    def no_tqdm(name, *args, **kwargs):
        if name == "tqdm":
            raise ImportError("no tqdm here")
        return real_import(name, *args, **kwargs)

    monkeypatch.setitem(sys.modules, "tqdm", None)  # `import tqdm` raises ImportError
    monkeypatch.setattr(builtins, "__import__", no_tqdm)
    r = aimd.simulate(s, steps=300, optimum=False, progress=True)
    err = capsys.readouterr().err
    assert "aimd: step 300/300 (100%)" in err, err
    assert r.complete
