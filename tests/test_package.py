"""Installing modfit installs only ``modfit``: no top-level ``sims`` or ``analyses``.

Builds the wheel from a copy of the repository's packaging files (so the
checkout gets no ``build/`` or ``*.egg-info``) and reads its file list; then
installs it into an empty folder and lists what landed there.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    src = tmp_path_factory.mktemp("src")
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for folder in ("modfit", "sims", "analyses", "paper", "benchmarks"):
        shutil.copytree(REPO / folder, src / folder, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, src / name)
    dist = tmp_path_factory.mktemp("dist")
    out = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", ".", "--no-deps", "--no-build-isolation",
         "--no-cache-dir", "-q", "-w", str(dist)],
        cwd=src, capture_output=True, text=True,
    )
    if out.returncode != 0 and ("No module named pip" in out.stderr
                                or "invalid command 'bdist_wheel'" in out.stderr):
        pytest.skip("cannot build wheels here: needs pip and the 'wheel' package")
    assert out.returncode == 0, out.stderr[-3000:]
    (found,) = dist.glob("modfit-*.whl")
    return found


def test_the_wheel_holds_only_modfit(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    dist_info = {t for t in tops if t.endswith(".dist-info")}
    assert tops - dist_info == {"modfit"}, sorted(tops)
    assert "modfit/__init__.py" in names and "modfit/py.typed" in names
    assert not [n for n in names if n.startswith(("sims/", "analyses/", "paper/"))]


def test_an_installed_modfit_has_no_sims_or_analyses(wheel, tmp_path):
    target = tmp_path / "site"
    out = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "-q",
         "--target", str(target), str(wheel)],
        capture_output=True, text=True,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    installed = {p.name for p in target.iterdir() if not p.name.endswith(".dist-info")}
    assert installed - {"bin"} == {"modfit"}, sorted(installed)
