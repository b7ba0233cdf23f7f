"""The command line shipped in the package (`aimd` console script, `python -m aimd`) is the
aimd-cli binary's: same output files, messages and exit statuses, and Ctrl-C still saves."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time

import pytest

import aimd

SCRIPT = shutil.which("aimd", path=os.path.dirname(sys.executable))


def untimed(text: str) -> str:
    """The text with wall-clock times ("0.012 s") masked."""
    return re.sub(r"\d+\.\d+ s\b", "<time> s", text)


def module(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "aimd", *args], capture_output=True, text=True, **kw)


def test_console_script_is_installed():
    assert SCRIPT is not None, f"no `aimd` console script next to {sys.executable}"
    proc = subprocess.run([SCRIPT, "--version"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert aimd.__version__ in proc.stdout


def test_help_names_the_program_and_lists_the_commands():
    proc = module("--help")
    assert proc.returncode == 0, proc.stderr
    assert "Usage: python -m aimd" in proc.stdout
    for command in ("run", "optimum", "validate", "init"):
        assert command in proc.stdout
    assert SCRIPT is not None
    proc = subprocess.run([SCRIPT, "run", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "Usage: aimd run" in proc.stdout


@pytest.mark.parametrize(
    "args, status",
    [
        (["validate", "tests/data/small.toml"], 0),
        (["validate", "tests/data/bad_value.toml"], 2),
        (["validate", "tests/data/unknown_key.toml"], 2),
        (["validate", "tests/data/does_not_exist.toml"], 2),
        (["optimum", "tests/data/small.toml"], 0),
        (["run", "--steps", "0", "tests/data/small.toml"], 2),
        (["frobnicate"], 2),
    ],
)
def test_same_output_and_status_as_the_binary(cli, repo, args, status):
    binary = subprocess.run([cli, *args], capture_output=True, text=True, cwd=repo)
    ours = module(*args, cwd=repo)
    assert binary.returncode == status, binary.stderr
    assert ours.returncode == status, ours.stderr
    assert untimed(ours.stdout) == untimed(binary.stdout)
    assert untimed(ours.stderr.replace("python -m aimd", "aimd-cli")) == untimed(binary.stderr)


def test_init_to_stdout_is_the_example_scenario():
    proc = module("init", "-")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == aimd.example_scenario()


def test_run_writes_the_same_files_as_the_binary(cli, repo, tmp_path):
    scenario = repo / "tests" / "data" / "small.toml"
    a, b = tmp_path / "binary", tmp_path / "module"
    assert subprocess.run([cli, "run", "-q", str(scenario), "--out", str(a)]).returncode == 0
    proc = module("run", "-q", str(scenario), "--out", str(b))
    assert proc.returncode == 0, proc.stderr
    runs = sorted(p.name for p in a.iterdir())
    assert runs == sorted(p.name for p in b.iterdir()) and len(runs) == 3
    for run in runs:
        for name in ("timeseries.csv", "agents.csv"):
            assert (a / run / name).read_bytes() == (b / run / name).read_bytes(), f"{run}/{name}"
        sa, sb = (json.loads((d / run / "summary.json").read_text()) for d in (a, b))
        for s in (sa, sb):
            s.pop("wall_seconds")
            s.pop("scenario", None)
            if s.get("optimum"):
                s["optimum"].pop("seconds", None)
        assert sa == sb


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT semantics")
def test_ctrl_c_writes_partial_results_and_exits_130(repo, tmp_path):
    shutil.copy(repo / "tests" / "data" / "small_agents.csv", tmp_path)
    text = (repo / "tests" / "data" / "small.toml").read_text()
    text = (
        text.replace("steps = 300", "steps = 1000000000")
        .replace("record_every = 7", "record_every = 100000")
        .replace("trace = [0, 3]", "trace = []")
    )
    (tmp_path / "long.toml").write_text(text)
    child = subprocess.Popen(
        [sys.executable, "-m", "aimd", "run", "-q", "long.toml", "--out", "o"],
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    # Wait until the run is under way: its directories exist once the file is checked.
    deadline = time.monotonic() + 60
    while not (tmp_path / "o" / "det").is_dir():
        assert child.poll() is None, child.communicate()[1]
        assert time.monotonic() < deadline, "the run did not start"
        time.sleep(0.05)
    time.sleep(0.5)
    child.send_signal(signal.SIGINT)
    try:
        _, err = child.communicate(timeout=30)
    except subprocess.TimeoutExpired:  # pragma: no cover - a failure
        child.kill()
        child.communicate()
        raise
    assert child.returncode == 130, err
    assert "interrupted" in err
    summary = json.loads((tmp_path / "o" / "det" / "summary.json").read_text())
    assert summary["complete"] is False
    assert 1 <= summary["steps"] < 1_000_000_000


# Runs `python -m aimd` with its arguments under a file-size limit set in the child itself
# (RLIMIT_FSIZE, as `ulimit -f` sets it), so no fork of this threaded process is needed.
LIMITED = """
import resource, runpy, sys
limit = int(sys.argv[1])
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
sys.argv = ["python -m aimd", *sys.argv[2:]]
runpy.run_module("aimd", run_name="__main__")
"""


@pytest.mark.skipif(sys.platform == "win32", reason="RLIMIT_FSIZE is POSIX")
def test_a_file_size_limit_is_a_write_error_naming_the_file_and_the_limit(repo, tmp_path):
    """Beyond the limit a write fails as on a full disk: exit status 1 and a message naming the
    file and the limit, not the signal SIGXFSZ; the earlier results stay as they were and no
    temporary file is left."""
    shutil.copy(repo / "tests" / "data" / "small_agents.csv", tmp_path)
    text = (repo / "tests" / "data" / "small.toml").read_text()
    (tmp_path / "s.toml").write_text(text.replace("trace = [0, 3]", "trace = [0, 1, 2, 3, 4]"))
    assert module("run", "-q", "s.toml", "--out", "o", "--steps", "20", cwd=tmp_path).returncode == 0
    earlier = {p.name: p.read_bytes() for p in (tmp_path / "o" / "det").iterdir()}
    proc = subprocess.run(
        [sys.executable, "-c", LIMITED, "200000", "run", "-q", "s.toml", "--out", "o", "--steps", "30000"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert (
        'error: cannot write the results of run "det": o/det/traces.csv: File too large (os error 27): the file '
        "size limit (RLIMIT_FSIZE, set by `ulimit -f`) of 200000 bytes is reached"
    ) in proc.stderr, proc.stderr
    now = {p.name: p.read_bytes() for p in (tmp_path / "o" / "det").iterdir()}
    assert now == earlier, sorted(now)
    assert json.loads(now["summary.json"])["steps"] == 20


@pytest.mark.skipif(sys.platform == "win32", reason="key files are POSIX mode 0600")
def test_keygen_serve_and_agents_are_in_the_console_script(cli, repo, tmp_path):
    """The package's command line has the live commands: `aimd keygen` writes the key files
    (secrets mode 0600, one key line per agent), and the control unit of the aimd-cli binary
    reads them (it then waits for agents that never come: exit 1, not a key error's 2)."""
    proc = module("--help")
    assert proc.returncode == 0, proc.stderr
    for command in ("keygen", "serve", "agents"):
        assert re.search(rf"^\s+{command}\s", proc.stdout, re.M), proc.stdout
    assert SCRIPT is not None
    keys = tmp_path / "keys"
    proc = subprocess.run([SCRIPT, "keygen", "--out", str(keys), "--agents", "0..3"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "wrote the keys of agents 0..3" in proc.stderr
    for secret in (keys / "control.key", keys / "master.key", keys / "agents" / "agents.keys"):
        assert secret.stat().st_mode & 0o777 == 0o600, secret
    lines = (keys / "agents" / "agents.keys").read_text().split("\n")
    assert [line.split()[0] for line in lines if line and not line.startswith("#")] == ["0", "1", "2"]
    assert (keys / "control.pub").read_bytes() == (keys / "agents" / "control.pub").read_bytes()
    assert not (keys / "agents" / "master.key").exists()
    proc = subprocess.run(
        [cli, "serve", str(repo / "tests" / "data" / "small.toml"), "--listen", "127.0.0.1:0", "--keys", str(keys),
         "--start-timeout", "200ms", "--quiet"],
        capture_output=True, text=True, cwd=repo,
    )
    assert proc.returncode == 1, proc.stderr
    assert "agents joined within" in proc.stderr, proc.stderr
    # Keys it does not own are refused: the agents' directory lacks the secrets.
    proc = subprocess.run([SCRIPT, "serve", "tests/data/small.toml", "--listen", "127.0.0.1:0", "--keys",
                           str(keys / "agents")], capture_output=True, text=True, cwd=repo)
    assert proc.returncode == 2, proc.stderr
