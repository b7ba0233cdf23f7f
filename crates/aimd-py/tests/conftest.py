"""Shared fixtures: small scenarios and the aimd-cli binary."""

from __future__ import annotations

import os
import pathlib
import shutil
import sys

import numpy as np
import pytest

import aimd

REPO = pathlib.Path(__file__).resolve().parents[3]
sys.path.insert(0, str(REPO / "scripts"))

from holdout import hold_out_seeds  # noqa: E402  (the seed sets the docs and scripts use)

__all__ = ["hold_out_seeds", "quartic_terms"]

# aimd.plot makes pyplot figures: draw them off screen, and close them after every test (an
# open figure per plotting test would pile up past matplotlib's "more than 20 figures" warning).
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None:
        plt.close("all")


@pytest.fixture(scope="session")
def repo() -> pathlib.Path:
    return REPO


@pytest.fixture(scope="session")
def cli() -> str:
    """The aimd-cli binary: $AIMD_CLI, else target/debug/aimd-cli. Missing is a failure."""
    path = os.environ.get("AIMD_CLI") or str(REPO / "target" / "debug" / "aimd-cli")
    if not (os.path.isfile(path) and os.access(path, os.X_OK)):
        found = shutil.which("aimd-cli")
        if found is None:
            pytest.fail(
                f"aimd-cli not found at {path!r}: build it with `cargo build -p aimd-cli` "
                "or point AIMD_CLI at it"
            )
        path = found
    return path


@pytest.fixture(scope="session")
def paper() -> aimd.Scenario:
    return aimd.Scenario.paper(seed=1)


def quartic_terms(n: int, m: int, seed: int):
    """Random separable costs a x^2 + b x^4 per (agent, resource), in long format."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(1.0, 5.0, size=(n, m))
    b = rng.uniform(0.0, 2.0, size=(n, m))
    agent = np.repeat(np.arange(n), 2 * m)
    resource = np.tile(np.repeat(np.arange(m), 2), n)
    coef = np.stack([a, b], axis=2).reshape(-1)
    power = np.tile([2.0, 4.0], n * m)
    return a, b, (agent, resource, coef, power)


@pytest.fixture
def small_resources() -> list[aimd.Resource]:
    return [
        aimd.Resource("A", 10.0, 0.02, 0.7, 1 / 90),
        aimd.Resource("B", 6.0, 0.015, 0.8, 1 / 90),
    ]
