"""The installed distribution: its name, license texts, console script, and no dead links."""

from __future__ import annotations

import importlib.metadata as md
import re

import aimd

DIST = "aimd-alloc"


def test_distribution_name_and_license():
    dist = md.distribution(DIST)
    assert dist.version == aimd.__version__
    meta = dist.metadata
    assert meta["Name"] == DIST
    assert meta["License-Expression"] == "MIT OR Apache-2.0"
    assert sorted(meta.get_all("License-File") or []) == ["LICENSE-APACHE", "LICENSE-MIT"]
    files = {str(f).replace("\\", "/") for f in dist.files or []}
    for name in ("LICENSE-MIT", "LICENSE-APACHE"):
        shipped = [f for f in files if f.endswith(f"/licenses/{name}") or f.endswith(f".dist-info/{name}")]
        assert shipped, f"{name} is not in the installed distribution: {sorted(files)[:20]}"
        text = dist.locate_file(shipped[0]).read_text()
        assert ("MIT License" if name == "LICENSE-MIT" else "Apache License") in text


def test_console_script_entry_point():
    scripts = {e.name: e.value for e in md.distribution(DIST).entry_points if e.group == "console_scripts"}
    assert scripts == {"aimd": "aimd.__main__:main"}


def test_metadata_has_no_placeholder_urls():
    meta = md.distribution(DIST).metadata
    text = str(meta)
    assert "example.invalid" not in text
    # The long description is the package README: no links a PyPI reader cannot follow.
    relative = re.findall(r"\]\((?!https?://)[^)]+\)", meta.get_payload() or "")
    assert relative == []
    assert "pip install" in (meta.get_payload() or "") and "aimd-alloc" in (meta.get_payload() or "")


def test_install_hints_name_the_distribution():
    import inspect

    import aimd.plot

    source = inspect.getsource(aimd.plot)
    assert 'pip install "aimd-alloc[plot]"' in source and 'pip install "aimd[plot]"' not in source
