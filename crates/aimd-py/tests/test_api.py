"""The public surface: exports, docstrings with examples, type stubs shipped."""

from __future__ import annotations

import inspect
import pathlib

import pytest

import aimd
import aimd.plot

PUBLIC = [name for name in aimd.__all__ if not name.startswith("_") and name not in ("TIMESERIES_COLUMNS", "CAPACITY_COLUMNS")]


@pytest.mark.parametrize("name", PUBLIC)
def test_docstring_with_example(name):
    obj = getattr(aimd, name)
    if isinstance(obj, str):
        return
    doc = inspect.getdoc(obj) or ""
    assert len(doc) > 20, name
    assert ">>>" in doc, f"{name} has no example"


@pytest.mark.parametrize("name", [n for n in aimd.plot.__all__ if callable(getattr(aimd.plot, n))])
def test_plot_docstrings(name):
    doc = inspect.getdoc(getattr(aimd.plot, name)) or ""
    assert ">>>" in doc, name


def test_methods_documented():
    missing = []
    for cls in [aimd.Resource, aimd.Agents, aimd.Scenario, aimd.Run, aimd.Optimum, aimd.Trace,
                aimd.SimulationResult, aimd.Engine, aimd.SweepResult]:
        for attr, value in vars(cls).items():
            if attr.startswith("_"):
                continue
            if not (inspect.getdoc(value) or "").strip():
                missing.append(f"{cls.__name__}.{attr}")
    assert missing == []


def test_stubs_and_py_typed_are_installed():
    pkg = pathlib.Path(aimd.__file__).parent
    assert (pkg / "py.typed").exists()
    stub = (pkg / "_aimd.pyi").read_text()
    for name in PUBLIC:
        obj = getattr(aimd, name)
        if inspect.isfunction(obj):
            # Written in Python (aimd.spread): typed where it is defined, which py.typed ships.
            sig = inspect.signature(obj)
            assert sig.return_annotation is not inspect.Signature.empty, name
            untyped = [p for p, v in sig.parameters.items() if v.annotation is inspect.Parameter.empty]
            assert untyped == [], (name, untyped)
        else:
            assert f"class {name}" in stub or f"def {name}" in stub, name


def test_exception_hierarchy():
    assert issubclass(aimd.ScenarioError, aimd.AimdError) and issubclass(aimd.ScenarioError, ValueError)
    for e in (aimd.SolverError, aimd.NumericalError, aimd.CustomCostError, aimd.InternalError):
        assert issubclass(e, aimd.AimdError) and not issubclass(e, ValueError)
    assert aimd.AimdError.__module__ == "aimd"
