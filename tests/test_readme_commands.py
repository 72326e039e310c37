"""Every ``modfit`` command and Python block of the README runs as written.

The commands run in order, with bash, in a scratch folder laid out like a clone
(``datasets/``, ``analyses/``, ``sims/`` and ``pyproject.toml`` linked from this
repository, ``../shared`` beside it), so that outputs never land in the
repository. The set-up commands ("Two commands") are what ``.ci/run`` runs, and
``python -m paper.build`` / ``python -m analyses.*`` are run by their own tests
(``test_paper_build.py``, ``test_walkway_human_quick.py``).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
MODFIT = Path(sys.executable).with_name("modfit")


def blocks(text: str) -> list[tuple[str, str]]:
    """``(language, body)`` of every fenced block."""
    return re.findall(r"^```(\w*)\n(.*?)^```", text, flags=re.S | re.M)


def shell_commands(body: str) -> list[str]:
    """The ``modfit ...`` commands of a shell block, continuation lines joined."""
    body = body.replace("\\\n", " ")
    return [line.strip() for line in body.splitlines() if line.strip().startswith("modfit ")]


README = (REPO / "README.md").read_text(encoding="utf-8")
COMMANDS = [c for lang, body in blocks(README) if lang == "" for c in shell_commands(body)]
PYTHON = [body for lang, body in blocks(README) if lang == "python"]


def test_the_readme_shows_commands():
    assert len(COMMANDS) >= 10 and len(PYTHON) >= 2


@pytest.fixture(scope="module")
def clone(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("readme")
    work = root / "work"
    work.mkdir()
    for name in ("datasets", "analyses", "sims", "pyproject.toml"):
        (work / name).symlink_to(REPO / name)
    if SHARED.is_dir():
        (root / "shared").symlink_to(SHARED)
    return work


def _env() -> dict:
    env = dict(os.environ)
    env["PATH"] = f"{MODFIT.parent}{os.pathsep}{env.get('PATH', '')}"
    env.setdefault("MPLBACKEND", "Agg")
    return env


@pytest.mark.skipif(not MODFIT.exists(), reason=f"no modfit command beside {sys.executable}")
def test_every_readme_command_runs_as_written(clone):
    failed = []
    for command in COMMANDS:
        if "../shared" in command and not SHARED.is_dir():
            continue  # the walkway data is not beside this checkout
        r = subprocess.run(["bash", "-c", command], cwd=clone, env=_env(), capture_output=True,
                           text=True, timeout=900)
        if r.returncode != 0:
            failed.append(f"$ {command}\n{r.stderr.strip()[-800:]}")
    assert not failed, "\n\n".join(failed)
    assert (clone / "fits-nuts.nc").is_file() and (clone / "figs").is_dir()


def test_every_readme_python_block_runs(clone):
    for i, code in enumerate(PYTHON):
        r = subprocess.run([sys.executable, "-c", code], cwd=clone, env=_env(),
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, f"README python block {i + 1}:\n{r.stderr[-1500:]}"
