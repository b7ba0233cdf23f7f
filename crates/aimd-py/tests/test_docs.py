"""Every code block of README.md and docs/ runs as written, and shown output matches.

How blocks are run (one test per block or shell command, named file:line):

- ``python`` blocks of one file run in order in one namespace, like a session, in a scratch
  directory where ``scenarios/`` and ``tests/`` of the repository are visible. A ``text``
  block right after a ``python`` block is that block's output: compared exactly, except that
  wall-clock times (``0.026 s``) are masked.
- ``sh``/``bash`` blocks run line by line in a scratch directory shared by the file's shell
  blocks; ``aimd-cli`` and ``cargo run --release -p aimd-cli --`` run the aimd-cli binary
  the suite tests (the same code; the release build is only faster), ``aimd`` the package's
  console script. Commands that install,
  build or take minutes are skipped with the reason in ``SKIPPED`` below (pytest lists them).
- ``rust`` blocks of README.md are compiled and run by ``cargo test`` (the root crate's docs
  include the README); ``text`` blocks that follow no ``python`` block are prose.
"""

from __future__ import annotations

import contextlib
import io
import os
import pathlib
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass

import pytest

REPO = pathlib.Path(__file__).resolve().parents[3]
FILES = sorted(
    [REPO / "README.md", REPO / "crates" / "aimd-py" / "README.md", *(REPO / "docs").glob("**/*.md")],
)
SHELL = {"sh", "bash", "console", "shell"}

#: Shell commands not run here, by the start of the command line: each with its reason.
SKIPPED = {
    "bash scripts/test.sh": "it is the test suite that runs this test",
    "bash scripts/reproduce-paper.sh": "regenerates docs/paper in its own venv with a release build (minutes)",
    "bash scripts/beyond.sh": "regenerates docs/beyond in its own venv with a release build (minutes)",
    "bash benches/compare.sh": "benchmarks, minutes",
    "bash scripts/build-wheel.sh": "builds the release manylinux2014 wheel with zig (minutes)",
    "python3 -m venv": "makes a virtual environment; scripts/test.sh does, then installs the package into it",
    "pip install": "installs or builds the package; scripts/test.sh does the same from this checkout",
    "maturin": "builds the extension module (minutes); scripts/test.sh builds the wheel the suite tests",
    "cargo build": "builds the CLI; scripts/test.sh does it before the Python tests",
    "cargo install": "installs into ~/.cargo/bin; the binary it installs is the one these tests run",
    "cargo bench": "benchmarks, minutes",
    "cargo run --release -p aimd-live": "the broker benchmark (minutes, needs Mosquitto)",
    "bash scripts/mqtt-deps.sh": "installs Mosquitto (apt-get); scripts/test.sh runs it for the MQTT tests",
    "python3 examples/cpu_share/run.py": "shares this machine's CPU for a minute and rewrites docs/cpu_share.png; "
    "test_cpu_share.py runs it briefly",
    "cargo test": "the Rust tests; scripts/test.sh runs them",
    "AIMD_CLI=": "runs the whole Python suite; scripts/test.sh runs it",
    "AIMD_EXPLORE=1": "the exploratory mode of the randomized tests (minutes); cargo test runs their fixed seeds",
    ".venv": "uses a virtual environment made by a skipped command",
    "sudo apt-get": "installs system packages (MPI); scripts/mpi-deps.sh does it for the tests",
    "mpirun": "needs MPI; crates/aimd-mpi/tests/mpirun.rs runs aimd-mpi under mpirun against aimd-cli",
    "srun": "needs a Slurm cluster",
}


@dataclass
class Block:
    path: pathlib.Path
    line: int
    lang: str
    text: str

    @property
    def name(self) -> str:
        return f"{self.path.relative_to(REPO)}:{self.line}"


def blocks(path: pathlib.Path) -> list[Block]:
    out, lang, start, lines = [], None, 0, []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        fence = re.match(r"^\s*```(.*)$", line)
        if fence and lang is None:
            lang, start, lines = (fence.group(1).strip() or "untagged"), number, []
        elif fence:
            out.append(Block(path, start, lang, "\n".join(lines) + "\n"))
            lang = None
        elif lang is not None:
            lines.append(line)
    assert lang is None, f"{path}: unclosed code block from line {start}"
    return out


ALL = [b for f in FILES for b in blocks(f)]


def test_every_block_is_tagged():
    untagged = [b.name for b in ALL if b.lang == "untagged"]
    assert untagged == [], "tag these code blocks (python, sh, rust, text, toml): " + ", ".join(untagged)
    unknown = sorted({b.lang for b in ALL} - SHELL - {"python", "rust", "text", "toml"})
    assert unknown == [], f"no runner for code blocks tagged {unknown}"


def test_readme_rust_blocks_are_doctests():
    assert '#![doc = include_str!("../README.md")]' in (REPO / "src" / "lib.rs").read_text()


def untimed(text: str) -> str:
    return re.sub(r"\d+\.\d+ s\b", "<time> s", text)


# --- Python blocks: one session per file ---------------------------------------------------

PY_FILES = sorted({b.path for b in ALL if b.lang == "python"})


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    """A namespace and a scratch directory per file."""
    made: dict[pathlib.Path, tuple[dict, pathlib.Path]] = {}

    def get(path: pathlib.Path):
        if path not in made:
            work = tmp_path_factory.mktemp("doc")
            for name in ("scenarios", "tests"):
                (work / name).symlink_to(REPO / name)
            made[path] = ({"__name__": "__doc_session__"}, work)
        return made[path]

    return get


def python_cases():
    for path in PY_FILES:
        bs = blocks(path)
        for i, b in enumerate(bs):
            if b.lang == "python":
                shown = bs[i + 1] if i + 1 < len(bs) and bs[i + 1].lang == "text" else None
                yield pytest.param(b, shown, id=b.name)


@pytest.mark.parametrize("block, shown", list(python_cases()))
def test_python_block(block, shown, sessions):
    namespace, work = sessions(block.path)
    out = io.StringIO()
    cwd = os.getcwd()
    os.chdir(work)
    try:
        with contextlib.redirect_stdout(out):
            exec(compile(block.text, block.name, "exec"), namespace)
    finally:
        os.chdir(cwd)
    if shown is not None:
        assert untimed(out.getvalue()) == untimed(shown.text), f"output shown at {shown.name} is out of date"


# --- shell blocks: command by command ------------------------------------------------------


def shell_cases():
    for b in ALL:
        if b.lang not in SHELL:
            continue
        for offset, line in enumerate(b.text.splitlines()):
            command = line.split("  #")[0].strip()
            if command and not command.startswith("#"):
                yield pytest.param(b, command, id=f"{b.name}+{offset}")


@pytest.fixture(scope="module")
def shell_dirs(tmp_path_factory):
    made: dict[pathlib.Path, pathlib.Path] = {}

    def get(path: pathlib.Path) -> pathlib.Path:
        if path not in made:
            work = tmp_path_factory.mktemp("sh")
            for name in ("scenarios", "tests"):
                (work / name).symlink_to(REPO / name)
            made[path] = work
        return made[path]

    return get


@pytest.mark.parametrize("block, command", list(shell_cases()))
def test_shell_command(block, command, cli, shell_dirs):
    for start, reason in SKIPPED.items():
        if command.startswith(start):
            pytest.skip(f"{block.name}: `{command}`: {reason}")
    if " | " in command:  # a pipeline of the commands below, stdout into the next's stdin
        data = None
        for part in command.split(" | "):
            words = resolve(block, part.strip(), cli)
            proc = subprocess.run(words, cwd=shell_dirs(block.path), input=data, capture_output=True,
                                  text=True, timeout=600)
            assert proc.returncode == 0, f"`{part}` of `{command}` failed ({proc.returncode}):\n{proc.stderr}"
            data = proc.stdout
        return
    words = resolve(block, command, cli)
    proc = subprocess.run(words, cwd=shell_dirs(block.path), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"`{command}` failed ({proc.returncode}):\n{proc.stderr}"


def resolve(block, command, cli):
    """The argv of one documented command (the CLI under test for `aimd-cli`)."""
    words = shlex.split(command)
    if words[:6] == ["cargo", "run", "--release", "-p", "aimd-cli", "--"]:
        words = [cli, *words[6:]]
    elif words[0] == "aimd-cli":
        words = [cli, *words[1:]]
    elif words[0] == "aimd":  # the package's console script, installed next to this Python
        script = shutil.which("aimd", path=os.path.dirname(sys.executable))
        assert script is not None, f"no `aimd` console script next to {sys.executable}"
        words = [script, *words[1:]]
    else:
        pytest.fail(f"{block.name}: no rule to run `{command}`: add one here or to SKIPPED")
    return words
