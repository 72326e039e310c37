"""Where numba can write no cache folder, modfit compiles in memory, says so once, and fits.

Issue 23, item 5: a read-only install with no writable home could not fit at
all, and the error blamed the user's input.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numba.core.caching
import pandas as pd
import pytest

from modfit.cli import main as cli_main
from modfit.kernels import jit

REPO = Path(__file__).resolve().parents[1]
NOTICE = "modfit: notice: numba cannot cache modfit's compiled kernels"


def _read_only_install(root: Path) -> Path:
    """A copy of modfit under ``root`` where nothing can be written, even by root: each
    ``__pycache__`` is a regular file, so numba's (and Python's) mkdir there fails."""
    package = root / "modfit"
    shutil.copytree(REPO / "modfit", package, ignore=shutil.ignore_patterns("__pycache__"))
    for folder in [package, *(p for p in package.rglob("*") if p.is_dir())]:
        (folder / "__pycache__").write_text("")
    return package


def test_a_fit_with_no_writable_cache_compiles_in_memory_and_says_so_once(tmp_path):
    package = _read_only_install(tmp_path / "install")
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME", jit.TOLD)}
    env.update(HOME=str(blocker / "home"), PYTHONPATH=str(package.parent))
    out = tmp_path / "fits.csv"
    proc = subprocess.run(
        [sys.executable, "-m", "modfit", "fit", str(REPO / "datasets" / "bandit_example.csv"),
         "--task", "bandit", "--arms", "L,R",
         "--columns", "subject=id,episode=block,choice=arm,reward=win,trial=trial",
         "--optimizer", "scipy", "--starts", "1", "--out", str(out)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert len(pd.read_csv(out)) == 8
    err = proc.stderr
    assert err.count(NOTICE) == 1, err
    notice = next(line for line in err.splitlines() if NOTICE in line)
    assert str(package / "kernels" / "__pycache__") in notice  # the copy, not the repository
    assert str(blocker / "home" / ".cache" / "numba") in notice
    assert "NUMBA_CACHE_DIR is not set" in notice and "Set NUMBA_CACHE_DIR" in notice
    assert "numba cannot cache them" in err and "not cached" in err
    assert "cached for later runs" not in err
    for blame in ("did not expect this input", "input looks right", "error:"):
        assert blame not in err, err


@pytest.fixture
def no_locator(monkeypatch):
    """numba finds no cache folder for any function, in this process; nobody told yet."""
    monkeypatch.setattr(numba.core.caching.CacheImpl, "_locator_classes", [])
    monkeypatch.delenv(jit.TOLD, raising=False)
    monkeypatch.setattr(jit, "uncached", [])


def test_the_decorator_falls_back_once_and_keeps_its_options(no_locator, capsys):
    @jit.njit(cache=True, nogil=True)
    def plus_one(x):
        return x + 1

    @jit.njit(cache=True)
    def twice(x):
        return 2 * x

    assert plus_one(1) == 2 and twice(2) == 4
    assert plus_one.targetoptions["nogil"] and plus_one._cache.__class__.__name__ == "NullCache"
    assert capsys.readouterr().err.count(NOTICE) == 1
    assert jit.uncached == [__file__]


def test_without_cache_requested_nothing_is_caught_or_said(no_locator, capsys):
    @jit.njit
    def minus_one(x):
        return x - 1

    assert minus_one(1) == 0 and capsys.readouterr().err == "" and jit.uncached == []


def test_the_notice_names_an_unwritable_numba_cache_dir(monkeypatch):
    monkeypatch.setattr(numba.config, "CACHE_DIR", "/nowhere/numba")
    text = jit.notice("/site/modfit/kernels/agent.py")
    assert "NUMBA_CACHE_DIR=/nowhere/numba, /site/modfit/kernels/__pycache__, " in text
    assert "is not set" not in text


def test_an_internal_error_is_not_blamed_on_the_input(monkeypatch, capsys):
    def crash(args):
        raise RuntimeError("cannot cache function 'init_state': no locator available")

    monkeypatch.setattr("modfit.cli.fit.run", crash)
    assert cli_main.main(["fit", "data.csv", "--no-progress"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("modfit fit: error: internal error of modfit while working on "
                          "data.csv: RuntimeError: cannot cache function")
    assert "not a problem found in the input" in err and "report it" in err
    assert "did not expect this input" not in err and "input looks right" not in err


def test_the_internal_error_line_without_inputs():
    line = cli_main._unexpected(argparse.Namespace(command="simulate"), OSError("disk full"))
    assert line.startswith("modfit simulate: error: internal error of modfit: OSError: disk full")
