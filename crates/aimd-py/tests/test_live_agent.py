"""aimd.live.Agent against a real control unit (aimd-cli serve) over loopback UDP, in
lockstep beside a host of the other agents (aimd-cli agents): the Python agent's
allocations are, bit for bit, those of agent 2 in aimd.simulate of the same run; a
different seed on the control unit's side gives other allocations; a key of another
keygen is refused at the join with a clear error."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

import aimd
import aimd.live

SCENARIO = """
[[resources]]
name = "RAM"
capacity = 4
alpha = 0.025
beta = 0.7
gamma_norm = 0.011111111111111112

[[resources]]
name = "CPU"
capacity = 3
alpha = 0.02
beta = 0.85
gamma_norm = 0.011111111111111112

[[resources]]
name = "disk"
capacity = 3.5
alpha = 0.0225
beta = 0.75
gamma_norm = 0.011111111111111112

[agents]
tourist = { count = 6, seed = 1 }

[[runs]]
name = "s-aimd"
algorithm = "stochastic"
steps = 300
seed = %d
optimum = false
"""


def _serve(cli, scenario, keys):
    proc = subprocess.Popen([cli, "serve", str(scenario), "--listen", "127.0.0.1:0", "--keys", str(keys),
                             "--resend-after", "50ms", "--quiet"], stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    while True:
        line = proc.stderr.readline()
        assert line, "serve ended before it said where it listens"
        if "listening on udp " in line:
            return proc, line.split("listening on udp ")[1].split()[0]


@pytest.fixture
def live(cli, tmp_path):
    procs = []

    def start(seed: int):
        scenario = tmp_path / f"live{seed}.toml"
        scenario.write_text(SCENARIO % seed)
        keys = tmp_path / f"keys{seed}"
        subprocess.run([cli, "keygen", "--out", str(keys), "--agents", "0..6"], check=True, capture_output=True)
        server, addr = _serve(cli, scenario, keys)
        procs.append(server)
        others = subprocess.Popen([cli, "agents", str(scenario), "--connect", addr, "--keys", str(keys / "agents"),
                                   "--agents", "3..6", "--bind", "127.0.0.1", "--quiet", "--resend-after", "50ms"])
        procs.append(others)
        first = subprocess.Popen([cli, "agents", str(scenario), "--connect", addr, "--keys", str(keys / "agents"),
                                  "--agents", "0..2", "--bind", "127.0.0.1", "--quiet", "--resend-after", "50ms"])
        procs.append(first)
        return addr, keys

    yield start
    for p in procs:
        p.kill()
        p.wait()
        if p.stderr is not None:
            p.stderr.close()


def test_a_python_agent_moves_as_in_the_simulated_run(live):
    addr, keys = live(5)
    agent = aimd.live.Agent(aimd.Agents.tourist(6, seed=1), 2, addr, str(keys / "agents"), bind="127.0.0.1:0",
                            resend_after=0.05)
    seen = [(step, x.copy()) for step, x in agent]
    assert [s for s, _ in seen] == list(range(1, 301))
    assert agent.completed is True
    want = aimd.Engine(aimd.Scenario(_resources(), aimd.Agents.tourist(6, seed=1)),
                       "stochastic", seed=5)
    for step, x in seen:
        want.step()
        assert want.step_count == step
        np.testing.assert_array_equal(x, want.demand[2])
    np.testing.assert_array_equal(agent.average, want.average[2])
    assert sum(agent.rejected.values()) == 0


def test_another_seed_is_another_run(live):
    addr, keys = live(6)
    agent = aimd.live.Agent(aimd.Agents.tourist(6, seed=1), 2, addr, str(keys / "agents"), bind="127.0.0.1:0",
                            resend_after=0.05)
    last = None
    for _, x in agent:
        last = x.copy()
    want = aimd.Engine(aimd.Scenario(_resources(), aimd.Agents.tourist(6, seed=1)), "stochastic", seed=5)
    want.step(300)
    assert not np.array_equal(last, want.demand[2])


def test_a_key_of_another_keygen_is_refused_at_the_join(live, cli, tmp_path):
    addr, _ = live(7)
    other = tmp_path / "other"
    subprocess.run([cli, "keygen", "--out", str(other), "--agents", "0..6"], check=True, capture_output=True)
    with pytest.raises(aimd.AimdError, match="no welcome"):
        aimd.live.Agent(aimd.Agents.tourist(6, seed=1), 2, addr, str(other / "agents"), bind="127.0.0.1:0",
                        join_timeout=1.0)


def _resources():
    return [aimd.Resource("RAM", 4, 0.025, 0.7, 0.011111111111111112),
            aimd.Resource("CPU", 3, 0.02, 0.85, 0.011111111111111112),
            aimd.Resource("disk", 3.5, 0.0225, 0.75, 0.011111111111111112)]
