"""Resume: a study killed part-way and rerun gives the tables of an uninterrupted run."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from modfit.cli.main import main

ARGS = ["recover", "bimanual", "--model", "bimanual-decomposed", "--subjects", "12",
        "--trials", "100", "--starts", "2", "--seed", "5", "--workers", "1", "--no-progress",
        "--no-plots"]
TABLES = ("recovery.csv", "parameters.csv", "correlations.csv")


def test_killed_study_resumes_to_the_uninterrupted_tables(tmp_path):
    killed = tmp_path / "killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "modfit.cli.main", *ARGS, "--out", str(killed)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            files = list((killed / "subjects").glob("*.json"))
            if len(files) >= 3:
                break
            time.sleep(0.05)
        else:
            pytest.fail("the study did not write 3 subject files in 60 s")
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    n_before = len(list((killed / "subjects").glob("*.json")))
    assert 3 <= n_before < 12, "the kill came too late to test resume"
    assert not (killed / "recovery.csv").exists()
    # every file left behind is complete (atomic writes: no partial JSON)
    for f in (killed / "subjects").glob("*.json"):
        json.loads(f.read_text())
    assert json.loads((killed / "study.json").read_text())["status"] == "running"

    assert main([*ARGS, "--out", str(killed)]) == 0
    study = json.loads((killed / "study.json").read_text())
    assert study["status"] == "complete" and study["timing"]["resumed"] == n_before

    whole = tmp_path / "whole"
    assert main([*ARGS, "--out", str(whole)]) == 0
    for name in TABLES:
        assert (killed / name).read_text() == (whole / name).read_text(), name


def test_cli_errors_are_one_line(tmp_path, capsys):
    code = main(["recover", "bimanual", "--subjects", "2", "--param-dist", "alpha=betta(2,2)",
                 "--out", str(tmp_path / "x")])
    assert code == 2
    err = capsys.readouterr().err
    assert "unknown distribution 'betta'" in err and "Traceback" not in err
    code = main(["recover", "walkway", "--subjects", "2", "--trials", "5",
                 "--out", str(tmp_path / "y")])
    assert code == 2 and "--episodes" in capsys.readouterr().err
    code = main(["recover", "bandit", "--subjects", "2", "--scheduler", "tcp://127.0.0.1:1",
                 "--out", str(tmp_path / "z")])
    assert code == 2 and "--executor dask" in capsys.readouterr().err
