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
    """The ``modfit ...`` and ``mkdir ...`` commands of a shell block, continuation lines
    joined."""
    body = body.replace("\\\n", " ")
    return [line.strip() for line in body.splitlines()
            if line.strip().startswith(("modfit ", "mkdir "))]


README = (REPO / "README.md").read_text(encoding="utf-8")
ALL = [c for lang, body in blocks(README) if lang == "" for c in shell_commands(body)]
WALKWAY = [c for c in ALL if "../shared" in c]
"""Commands that need the walkway data beside the clone (run by their own test)."""
COMMANDS = [c for c in ALL if c not in WALKWAY]
PYTHON = [body for lang, body in blocks(README) if lang == "python"]


def test_the_readme_shows_commands():
    assert len(COMMANDS) >= 10 and len(PYTHON) >= 2 and len(WALKWAY) >= 2
    # the tour writes into its scratch folder, not the clone
    for c in ALL:
        for out in re.findall(r"--out (\S+)", c):
            assert out.startswith("tour/"), c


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


def _run_all(commands, clone) -> list[str]:
    failed = []
    for command in commands:
        r = subprocess.run(["bash", "-c", command], cwd=clone, env=_env(), capture_output=True,
                           text=True, timeout=900)
        if r.returncode != 0:
            failed.append(f"$ {command}\n{r.stderr.strip()[-800:]}")
    return failed


@pytest.mark.skipif(not MODFIT.exists(), reason=f"no modfit command beside {sys.executable}")
def test_every_readme_command_runs_as_written(clone):
    failed = _run_all(COMMANDS, clone)
    assert not failed, "\n\n".join(failed)
    tour = clone / "tour"
    assert (tour / "fits-nuts.nc").is_file() and (tour / "figs").is_dir()
    assert sorted(p.name for p in clone.iterdir()) == sorted(
        ["datasets", "analyses", "sims", "pyproject.toml", "tour"])  # nothing else written


@pytest.mark.skipif(not MODFIT.exists(), reason=f"no modfit command beside {sys.executable}")
@pytest.mark.skipif(not SHARED.is_dir() and not os.environ.get("CI"),
                    reason=f"the walkway VR data is not at {SHARED}/data/walkway-vr, where the "
                    "README's walkway commands read it (in CI, where it must be, this fails)")
def test_the_readme_walkway_commands_run_as_written(clone):
    failed = _run_all(["mkdir -p tour", *WALKWAY], clone)
    assert not failed, "\n\n".join(failed)
    assert (clone / "tour" / "routes.csv").is_file()


def test_every_readme_python_block_runs(clone):
    (clone / "tour").mkdir(exist_ok=True)  # the tour's first command
    for i, code in enumerate(PYTHON):
        r = subprocess.run([sys.executable, "-c", code], cwd=clone, env=_env(),
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, f"README python block {i + 1}:\n{r.stderr[-1500:]}"
