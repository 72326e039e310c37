"""The bundled bandit example is what its script makes, and modfit reads it as documented."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from modfit.formats.bandit_csv import read_bandit_csv

DATASETS = Path(__file__).resolve().parents[1] / "datasets"


def test_bandit_example_is_made_by_its_script(tmp_path):
    out = tmp_path / "bandit_example.csv"
    subprocess.run([sys.executable, str(DATASETS / "make_bandit_example.py"), str(out)],
                   check=True)
    assert out.read_bytes() == (DATASETS / "bandit_example.csv").read_bytes()


def test_bandit_example_reads_with_its_columns():
    log = read_bandit_csv(DATASETS / "bandit_example.csv",
                          columns="subject=id,episode=block,choice=arm,reward=win")
    assert len(log.subjects) == 8
    assert len(log.steps) == 8 * 10 * 20
    assert set(log.steps["reward"].unique()) <= {-1.0, 0.0, 1.0, 2.0}
    assert log.steps.groupby("subject")["episode"].nunique().eq(10).all()
