"""simulate(): result contents, arguments, runs of a scenario file, custom costs, errors."""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import pytest

import aimd
from conftest import quartic_terms


def test_result_contents(paper):
    r = aimd.simulate(paper, "deterministic", steps=3000, record_every=100, trace=[42, 3])
    n, m = 60, 3
    assert (r.algorithm, r.steps, r.requested_steps, r.complete, r.n_agents) == ("deterministic", 3000, 3000, True, n)
    assert r.resources == ["RAM", "CPU", "disk"]
    for name in ["average", "demand", "gradient", "optimum"]:
        a = getattr(r, name)
        assert a.shape == (n, m) and a.dtype == np.float64, name
        assert not a.flags.writeable, name
        with pytest.raises(ValueError):
            a[0, 0] = 1.0
    assert r.events.shape == (m,) and r.events.dtype == np.int64 and (r.events > 0).all()
    assert r.lambda_clamped.shape == (m,)
    assert r.prices.shape == (m,) and (r.prices > 0).all()
    assert isinstance(r.reference, aimd.Optimum)
    np.testing.assert_array_equal(r.optimum, r.reference.x)
    np.testing.assert_allclose(r.optimum.sum(axis=0), [32, 20, 25], rtol=1e-9)
    assert r.optimum_cost == pytest.approx(r.reference.objective, rel=1e-12)
    # The averages approach capacity and the optimum; gradients are those of the agents' costs.
    np.testing.assert_allclose(r.average.sum(axis=0), [32, 20, 25], rtol=0.05)
    np.testing.assert_array_equal(r.gradient, paper.agents.gradient(r.average))
    assert r.wall_seconds > 0
    # Timeseries: the CLI's columns, one row per recorded step and resource.
    ts = r.timeseries
    assert list(ts)[: len(aimd.TIMESERIES_COLUMNS)] == aimd.TIMESERIES_COLUMNS
    assert "resource_index" in ts
    rows = 30 * m
    assert all(len(v) == rows for v in ts.values())
    np.testing.assert_array_equal(ts["step"][:6], [100, 100, 100, 200, 200, 200])
    assert list(ts["resource"][:3]) == ["RAM", "CPU", "disk"]
    np.testing.assert_array_equal(ts["resource_index"][:3], [0, 1, 2])
    last = slice(rows - m, rows)
    np.testing.assert_array_equal(ts["events"][last], r.events)
    np.testing.assert_allclose(ts["sum_average"][last], r.average.sum(axis=0), rtol=1e-12)
    np.testing.assert_allclose(ts["total_demand"][last], r.demand.sum(axis=0), rtol=1e-12)
    assert np.isfinite(ts["cost_ratio"]).all() and ts["cost_ratio"][-1] >= 1 - 1e-9
    np.testing.assert_allclose(
        ts["cost_average"][-1], paper.agents.cost(r.average).sum(), rtol=1e-12
    )
    # Traces: every step 0..K of the traced agents.
    assert set(r.traces) == {42, 3}
    t = r.traces[42]
    assert t.agent == 42 and t.demand.shape == (3001, m) and t.average.shape == (3001, m)
    np.testing.assert_array_equal(t.demand[0], 0.0)
    np.testing.assert_array_equal(t.demand[-1], r.demand[42])
    np.testing.assert_array_equal(t.average[-1], r.average[42])
    np.testing.assert_array_equal(t.gradient[-1], r.gradient[42])
    np.testing.assert_array_equal(t.demand[1], [0.025, 0.02, 0.0225])  # one additive increase
    assert "SimulationResult(algorithm='deterministic', steps=3000" in repr(r)


def test_to_pandas(paper):
    r = aimd.simulate(paper, steps=500, record_every=50, optimum=False)
    df = r.to_pandas()
    assert list(df.columns[: len(aimd.TIMESERIES_COLUMNS)]) == aimd.TIMESERIES_COLUMNS
    assert len(df) == 10 * 3
    assert df["cost_ratio"].isna().all()  # no optimum: NaN distance columns
    assert r.optimum is None and r.prices is None and r.reference is None and r.optimum_cost is None


def test_defaults_and_seeds(paper):
    r = aimd.simulate(paper, steps=2000, optimum=False)
    assert r.algorithm == "deterministic" and len(r.timeseries["step"]) == 1000 * 3  # every 2 steps
    s1 = aimd.simulate(paper, "stochastic", steps=1000, seed=5, optimum=False)
    s2 = aimd.simulate(paper, "s-aimd", steps=1000, seed=5, optimum=False)
    s3 = aimd.simulate(paper, "stochastic", steps=1000, seed=6, optimum=False)
    np.testing.assert_array_equal(s1.average, s2.average)
    assert not np.array_equal(s1.average, s3.average)
    c = aimd.simulate(paper, "classic", steps=1000, optimum=False)
    assert c.algorithm == "classic" and (c.lambda_clamped == 0).all()
    # Threads do not change the numbers.
    one = aimd.simulate(paper, "stochastic", steps=500, seed=2, threads=1, optimum=False)
    two = aimd.simulate(paper, "stochastic", steps=500, seed=2, threads=2, optimum=False)
    np.testing.assert_array_equal(one.average, two.average)
    # delay 0 differs from the paper's delay 1.
    d0 = aimd.simulate(paper, steps=1000, delay=0, optimum=False)
    d1 = aimd.simulate(paper, steps=1000, delay=1, optimum=False)
    assert not np.array_equal(d0.average, d1.average)


def test_shared_optimum(paper):
    opt = aimd.optimum(paper)
    a = aimd.simulate(paper, steps=500, optimum=opt)
    assert a.reference is opt
    b = aimd.simulate(paper, steps=500, optimum="clarabel")
    assert b.reference.method == "clarabel"
    np.testing.assert_allclose(a.optimum, b.optimum, atol=1e-6)


def test_run_from_file(repo):
    s = aimd.Scenario.from_toml(repo / "scenarios" / "paper.toml")
    r = aimd.simulate(s, run="s-aimd", steps=300)  # the run's settings, steps overridden
    assert (r.algorithm, r.steps) == ("stochastic", 300)
    assert set(r.traces) == {42} and len(r.timeseries["step"]) == 30 * 3
    same = aimd.simulate(s, "stochastic", steps=300, seed=1, record_every=10, trace=[42])
    np.testing.assert_array_equal(r.average, same.average)
    by_object = aimd.simulate(s, run=s.runs["s-aimd"], steps=300)
    np.testing.assert_array_equal(by_object.average, r.average)
    with pytest.raises(aimd.ScenarioError, match=r"run = \"x\" is not a run of this scenario: expected one of \[\"d-aimd\", \"s-aimd\"\]"):
        aimd.simulate(s, run="x")


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"algorithm": "fast"}, 'algorithm = "fast" is out of range: expected one of "deterministic"'),
        ({"algorithm": 3}, "algorithm = 3 (int) has the wrong type: expected one of \"deterministic\""),
        ({"steps": 0}, "steps = 0 is out of range: expected an integer in [1, 2^64 - 1]"),
        ({"steps": -5}, "steps = -5 is out of range: expected an integer in [1, 2^64 - 1]"),
        ({"steps": 2.5}, "steps = 2.5 (float) has the wrong type: expected an integer in [1, 2^64 - 1]"),
        ({"seed": -1}, "seed = -1 is out of range: expected an integer in [0, 2^64 - 1]"),
        ({"record_every": 0}, "record_every = 0 is out of range"),
        ({"delay": 10**7}, "delay = 10000000 is out of range"),
        ({"trace": [60]}, "trace[0] = 60 is out of range: expected an agent index in 0..60"),
        ({"trace": [1, 1]}, "trace[1] = 1 is out of range: expected an agent not already traced"),
        ({"trace": "abc"}, "trace = 'abc' (str) has the wrong type: expected a 1-d array of indices"),
        ({"trace": [0.5]}, "trace has dtype float64: expected an array of integers"),
        ({"threads": 0}, "threads = 0 is out of range: expected an integer in [1, 2^64 - 1]"),
        ({"optimum": "best"}, 'optimum = "best" is out of range: expected "auto", "clarabel", "separable" or "dual"'),
        ({"optimum": 3.0}, "optimum = 3.0 (float) has the wrong type: expected True, False"),
    ],
)
def test_argument_errors(paper, kwargs, message):
    kwargs.setdefault("steps", 10)
    with pytest.raises(aimd.ScenarioError) as e:
        aimd.simulate(paper, **kwargs)
    assert message in str(e.value)


def test_optimum_of_another_scenario_is_rejected(paper):
    other = aimd.optimum(aimd.Scenario(aimd.Resource.paper(), aimd.Agents.tourist(10)))
    with pytest.raises(aimd.ScenarioError, match="optimum was computed for 10 agents and 3 resources"):
        aimd.simulate(paper, steps=10, optimum=other)


def test_numerical_error():
    # A huge Gamma makes lambda clamp; a huge alpha with x^40 costs overflows the gradient.
    r = aimd.Resource("R", 1.0, 1e10, 0.5, 1.0)
    s = aimd.Scenario([r], aimd.Agents.from_terms([0, 1], [0, 0], [1.0, 1.0], [40.0, 40.0]))
    with pytest.raises(aimd.NumericalError, match="non-finite"):
        aimd.simulate(s, steps=100, optimum=False)


# --- custom costs written in Python -------------------------------------------------------


def python_quartic(a, b):
    """The Python form of a x^2 + b x^4, written to round exactly like the engine's terms."""
    calls = {"gradient": 0, "cost": 0, "rows": set()}

    def gradient(x, agents):
        calls["gradient"] += 1
        calls["rows"].add(x.shape[0])
        assert x.dtype == np.float64 and x.shape[1] == a.shape[1]
        return 0.0 + 2.0 * a[agents] * x + 4.0 * b[agents] * (x * x * x)

    def cost(x, agents):
        calls["cost"] += 1
        c = np.zeros(x.shape[0])
        for j in range(x.shape[1]):
            xj = x[:, j]
            c = c + 1.0 * a[agents, j] * (xj * xj)
            x2 = xj * xj
            c = c + 1.0 * b[agents, j] * (x2 * x2)
        return c

    return gradient, cost, calls


@pytest.mark.parametrize("algorithm", ["deterministic", "stochastic"])
def test_custom_cost_equals_terms(small_resources, algorithm):
    n, m = 40, 2
    a, b, terms = quartic_terms(n, m, seed=11)
    gradient, cost, calls = python_quartic(a, b)
    native = aimd.Scenario(small_resources, aimd.Agents.from_terms(*terms))
    custom = aimd.Scenario(small_resources, aimd.Agents.custom(n, m, gradient=gradient, cost=cost))
    kw = dict(steps=1500, seed=3, record_every=50, trace=[7])
    want = aimd.simulate(native, algorithm, optimum=False, **kw)
    got = aimd.simulate(custom, algorithm, **kw)  # custom costs: optimum off by default
    assert got.reference is None
    # Not bit for bit: for whole powers >= 2 the native path takes lambda as the polynomial
    # f'(x)/x (no division), a custom cost's lambda divides its gradient by x, so the two
    # round differently in the last bit (docs/model.md, lambda). Same events, same path to
    # within a few ulps over the run.
    close = dict(rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(got.demand, want.demand, **close)
    np.testing.assert_allclose(got.average, want.average, **close)
    np.testing.assert_allclose(got.gradient, want.gradient, **close)
    np.testing.assert_array_equal(got.events, want.events)
    for col in aimd.TIMESERIES_COLUMNS:
        if col not in ("mean_rel_distance", "max_abs_distance", "cost_ratio", "resource"):
            np.testing.assert_allclose(got.timeseries[col], want.timeseries[col], err_msg=col, **close)
    np.testing.assert_array_equal(got.timeseries["resource"], want.timeseries["resource"])
    np.testing.assert_allclose(got.traces[7].gradient, want.traces[7].gradient, **close)
    assert calls["gradient"] > 0 and calls["cost"] > 0
    assert n in calls["rows"]  # whole population in one block
    # With a shared optimum from the native form, the distance columns agree too.
    opt = aimd.optimum(native)
    with_opt = aimd.simulate(custom, algorithm, optimum=opt, **kw)
    ref = aimd.simulate(native, algorithm, optimum=opt, **kw)
    np.testing.assert_allclose(with_opt.timeseries["cost_ratio"], ref.timeseries["cost_ratio"], **close)


def test_custom_cost_engine_and_agents(small_resources):
    n, m = 5, 2
    a, b, terms = quartic_terms(n, m, seed=1)
    gradient, cost, _ = python_quartic(a, b)
    agents = aimd.Agents.custom(n, m, gradient=gradient, cost=cost)
    x = np.random.default_rng(1).uniform(0, 1, size=(n, m))
    native = aimd.Agents.from_terms(*terms)
    np.testing.assert_array_equal(agents.gradient(x), native.gradient(x))
    np.testing.assert_array_equal(agents.cost(x), native.cost(x))
    e = aimd.Engine(aimd.Scenario(small_resources, agents))
    e.step(800)
    f = aimd.Engine(aimd.Scenario(small_resources, native))
    f.step(800)
    # lambda rounds differently (see test_custom_cost_equals_terms): equal to a few ulps.
    np.testing.assert_allclose(e.average, f.average, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(e.events, f.events)


def test_custom_cost_failures(small_resources):
    n, m = 3, 2

    def raising(x, agents):
        raise ZeroDivisionError("no gradient here")

    good = lambda x, agents: 2.0 * x  # noqa: E731
    cost = lambda x, agents: (x * x).sum(axis=1)  # noqa: E731
    s = aimd.Scenario(small_resources, aimd.Agents.custom(n, m, gradient=raising, cost=cost))
    with pytest.raises(aimd.CustomCostError, match=r"gradient\(x, agents=slice\(0, 3\)\) raised ZeroDivisionError") as e:
        aimd.simulate(s, steps=2000)
    assert isinstance(e.value.__cause__, ZeroDivisionError)
    assert str(e.value.__cause__) == "no gradient here"
    with pytest.raises(aimd.CustomCostError) as e:
        s.agents.gradient(np.ones((n, m)))
    assert isinstance(e.value.__cause__, ZeroDivisionError)

    wrong_shape = lambda x, agents: np.zeros(x.shape[0])  # noqa: E731
    s = aimd.Scenario(small_resources, aimd.Agents.custom(n, m, gradient=wrong_shape, cost=cost))
    with pytest.raises(aimd.CustomCostError, match=r"gradient returned an array of shape \[3\] .* expected shape \[3, 2\]"):
        aimd.simulate(s, steps=2000)

    not_numbers = lambda x, agents: [["a", "b"]] * x.shape[0]  # noqa: E731
    s = aimd.Scenario(small_resources, aimd.Agents.custom(n, m, gradient=not_numbers, cost=cost))
    with pytest.raises(aimd.CustomCostError, match="not an array of real numbers"):
        aimd.simulate(s, steps=2000)

    nan = lambda x, agents: np.full_like(x, np.nan)  # noqa: E731
    s = aimd.Scenario(small_resources, aimd.Agents.custom(n, m, gradient=nan, cost=cost))
    with pytest.raises(aimd.NumericalError, match="non-finite gradient"):
        aimd.simulate(s, steps=2000)

    s = aimd.Scenario(small_resources, aimd.Agents.custom(n, m, gradient=good, cost=cost))
    with pytest.raises(aimd.ScenarioError, match="custom cost functions have no conic form"):
        aimd.simulate(s, steps=10, optimum="clarabel")
    assert aimd.simulate(s, steps=2000).complete


def test_keyboard_interrupt_in_custom_cost_passes_through(small_resources):
    def interrupt(x, agents):
        raise KeyboardInterrupt

    s = aimd.Scenario(
        small_resources, aimd.Agents.custom(2, 2, gradient=interrupt, cost=lambda x, a: x.sum(axis=1))
    )
    with pytest.raises(KeyboardInterrupt):
        aimd.simulate(s, steps=2000)


@pytest.fixture
def sigint_raises():
    """Python's own SIGINT handler (KeyboardInterrupt) for the test, whatever the process
    inherited. Python installs it only when SIGINT is at its default action at start-up: in
    a process started with SIGINT ignored (a background job of a non-interactive shell, under
    nohup, some CI runners) the signal stays ignored, Ctrl-C cannot stop anything, and these
    tests would wait for ever. A CI run once hung here for that reason."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)


def _interrupt_after(seconds: float) -> threading.Timer:
    t = threading.Timer(seconds, lambda: os.kill(os.getpid(), signal.SIGINT))
    t.start()
    return t


class _Watchdog:
    """A second SIGINT well after the first, so that a first one the run missed ends the test
    with a failure saying so instead of a hang. Records what Python's SIGINT handler was when
    it fired."""

    def __init__(self, seconds: float = 20.0):
        self.fired: list[str] = []
        self.timer = threading.Timer(seconds, self._fire)
        self.timer.start()

    def _fire(self):
        self.fired.append(repr(signal.getsignal(signal.SIGINT)))
        os.kill(os.getpid(), signal.SIGINT)

    def check(self):
        self.timer.cancel()
        assert not self.fired, f"the first SIGINT did not stop the run (SIGINT handler then: {self.fired[0]})"


def test_ctrl_c_interrupts_simulate(sigint_raises):
    s = aimd.Scenario(aimd.Resource.paper(), aimd.Agents.tourist(20_000, seed=1))
    start = time.monotonic()
    timer, watchdog = _interrupt_after(0.5), _Watchdog()
    try:
        with pytest.raises(KeyboardInterrupt):
            aimd.simulate(s, "stochastic", steps=10**9, optimum=False)
    finally:
        timer.cancel()
        watchdog.check()
    assert time.monotonic() - start < 10


def test_ctrl_c_interrupts_engine_step(sigint_raises):
    e = aimd.Engine(aimd.Scenario(aimd.Resource.paper(), aimd.Agents.tourist(20_000, seed=1)))
    timer, watchdog = _interrupt_after(0.5), _Watchdog()
    try:
        with pytest.raises(KeyboardInterrupt):
            e.step(10**9)
    finally:
        timer.cancel()
        watchdog.check()
    k = e.step_count
    assert 0 < k < 10**9
    assert e.step() == k + 1  # still usable


def _interrupted_runs(runs: int, seed: int) -> list[str]:
    """`runs` runs of simulate and of Engine.step, each interrupted by one SIGINT at a
    seeded random moment between 0 and 0.3 s after the call starts (also before the engine
    has let go of the GIL); what each run missed, if anything."""
    rng = np.random.default_rng(seed)
    s = aimd.Scenario(aimd.Resource.paper(), aimd.Agents.tourist(2_000, seed=1))
    missed = []
    for i in range(runs):
        delay = float(rng.uniform(0.0, 0.3))
        engine = i % 2 == 1
        e = aimd.Engine(s) if engine else None
        # Started inside the inner try, so that an early SIGINT still lands in its except.
        timer = threading.Timer(delay, lambda: os.kill(os.getpid(), signal.SIGINT))
        watchdog = _Watchdog(seconds=10.0)
        try:
            try:
                timer.start()
                if engine:
                    e.step(10**9)
                else:
                    aimd.simulate(s, "stochastic", steps=10**9, optimum=False)
                missed.append(f"run {i}: returned without KeyboardInterrupt")
            except KeyboardInterrupt:
                pass
        finally:
            timer.cancel()
            if timer.ident is not None:
                timer.join()
            try:
                watchdog.check()
            except AssertionError as err:
                missed.append(f"run {i} (delay {delay:.3f} s, {'Engine.step' if engine else 'simulate'}): {err}")
            except KeyboardInterrupt:
                missed.append(f"run {i}: the watchdog's SIGINT came after the run")
    return missed


def test_ctrl_c_interrupts_every_run_of_a_few(sigint_raises):
    """A few interrupted runs in CI; AIMD_EXPLORE=1 runs 200 of each kind."""
    runs = 400 if os.environ.get("AIMD_EXPLORE") else 10
    assert _interrupted_runs(runs, seed=7) == []


def test_gil_is_released(paper):
    """Another Python thread keeps running while simulate computes."""
    s = aimd.Scenario(aimd.Resource.paper(), aimd.Agents.tourist(5_000, seed=1))
    ticks = []
    stop = threading.Event()

    def ticker():
        while not stop.is_set():
            ticks.append(time.monotonic())
            time.sleep(0.005)

    t = threading.Thread(target=ticker)
    t.start()
    try:
        start = time.monotonic()
        aimd.simulate(s, steps=3000, optimum=False)
        end = time.monotonic()
    finally:
        stop.set()
        t.join()
    during = [x for x in ticks if start < x < end]
    assert end - start > 0.05
    # With the GIL held for the whole call the ticker could not run at all between start and
    # end; a few ticks prove it was released. Not a rate: on a loaded machine the ticker gets
    # far fewer than one tick per 5 ms, and timings do not belong in unit tests.
    assert len(during) >= 3, (len(during), end - start)


def test_internal_error_for_panics():
    with pytest.raises(aimd.InternalError, match=r"internal error \(a bug in aimd.*\): boom"):
        aimd._aimd._panic_for_tests("boom")
