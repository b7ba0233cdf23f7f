"""The stubs match the module (mypy's stubtest), and every docstring example runs."""

from __future__ import annotations

import doctest
import importlib
import subprocess
import sys

import numpy as np
import pytest

import aimd

MODULES = ["aimd", "aimd._aimd", "aimd.plot", "aimd.spread", "aimd.__main__"]


def test_stubtest_passes(tmp_path):
    # Run from a scratch directory: mypy writes its cache where it runs.
    proc = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "aimd"], cwd=tmp_path, capture_output=True, text=True, timeout=900
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr


def examples() -> list[doctest.DocTest]:
    finder = doctest.DocTestFinder()
    found: dict[str, doctest.DocTest] = {}
    for name in MODULES:
        for test in finder.find(importlib.import_module(name), name):
            if test.examples:
                found.setdefault(test.name.split(".", 1)[-1], test)
    return sorted(found.values(), key=lambda t: t.name)


EXAMPLES = examples()


def test_examples_are_found():
    # Every public function and class documents an example (test_api); they must be found here.
    names = {t.name.rsplit(".", 1)[-1] for t in EXAMPLES}
    assert {"simulate", "optimum", "Scenario", "Agents", "cost_ratio", "seed_spread", "SeedSpread"} <= names, sorted(names)


@pytest.mark.parametrize("test", EXAMPLES, ids=[t.name for t in EXAMPLES])
def test_docstring_example(test, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    # Examples after the module's own refer to its names (`s`, the paper's scenario).
    test.globs = {**test.globs, "aimd": aimd, "np": np, "s": aimd.Scenario.paper(seed=1)}
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    out: list[str] = []
    result = runner.run(test, out=out.append)
    assert result.failed == 0, "".join(out)
