"""A user's own model from docs/custom-models.md, used as written (issue 22, item 8)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from modfit.errors import ModelSpecError
from modfit.models.registry import get_model

REPO = Path(__file__).resolve().parents[1]
DOC = (REPO / "docs" / "custom-models.md").read_text(encoding="utf-8")


def _blocks(text: str) -> list[tuple[str, str]]:
    """``(language, body)`` of each fenced block, in order."""
    out, lang, body = [], None, []
    for line in text.splitlines():
        if line.startswith("```"):
            if lang is None:
                lang, body = line[3:].strip(), []
            else:
                out.append((lang, "\n".join(body) + "\n"))
                lang = None
        elif lang is not None:
            body.append(line)
    return out


CODE = next(b for lang, b in _blocks(DOC) if lang == "python")
SHELL = [c.strip() for c in next(b for lang, b in _blocks(DOC) if lang == "")
         .replace("\\\n", " ").splitlines() if c.strip()]


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("user")
    (d / "mymodels.py").write_text(CODE)
    (d / "datasets").symlink_to(REPO / "datasets")
    return d


def _env(folder):
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONPATH"] = str(folder)
    return env


def test_the_docs_commands_run_as_written(folder):
    assert len(SHELL) == 4
    for command in SHELL:
        r = subprocess.run(["bash", "-c", command], cwd=folder, env=_env(folder),
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, f"$ {command}\n{r.stderr[-1500:]}"
    assert "my-sticky" in r.stdout and "bandit " in r.stdout  # the comparison table
    pred = (folder / "sticky-pred.csv").read_text().splitlines()
    assert len(pred) == 1601 and pred[0].startswith("subject,")


def test_from_python_and_the_errors(folder, monkeypatch):
    monkeypatch.syspath_prepend(str(folder))
    m = get_model("mymodels:STICKY")
    assert m.name == "my-sticky" and m.default_free_for(None) == ("alpha", "tau", "kappa")
    import modfit
    from modfit.formats.bandit_csv import read_bandit_csv

    log = read_bandit_csv(REPO / "datasets" / "bandit_example.csv",
                          columns="subject=id,episode=block,choice=arm,reward=win")
    res = modfit.fit(log, model=m, starts=1, progress=False, subjects=["p1"])
    assert set(res.params_.columns) >= {"alpha", "tau", "kappa"}
    with pytest.raises(ModelSpecError, match="cannot simulate"):
        m.simulation_values("bandit", None, {})
    with pytest.raises(ModelSpecError, match="cannot import 'nomodule'"):
        get_model("nomodule:X")
    with pytest.raises(ModelSpecError, match="has no 'NOPE'"):
        get_model("mymodels:NOPE")
    with pytest.raises(ModelSpecError, match="not a modfit model.*UserModel"):
        get_model("mymodels:SPEC")
    with pytest.raises(ModelSpecError, match="package.module:NAME"):
        get_model(":X")
