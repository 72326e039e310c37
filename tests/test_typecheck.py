"""mypy finds no type errors in modfit/ (settings: ``[tool.mypy]`` in pyproject.toml)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_mypy_finds_no_errors_in_modfit(tmp_path):
    pytest.importorskip("mypy", reason="mypy is not installed (pip install modfit[test])")
    cache = tmp_path / "mypy-cache"
    persistent = REPO / ".mypy_cache"
    if persistent.is_dir():  # a warm cache turns a 40 s check into a few seconds
        shutil.copytree(persistent, cache)
    out = subprocess.run(
        [sys.executable, "-m", "mypy", "--cache-dir", str(cache), "modfit"],
        cwd=REPO, capture_output=True, text=True,
    )
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
    assert "Success" in out.stdout
