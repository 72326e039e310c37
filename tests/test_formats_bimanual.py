"""The bimanual human CSV reader, the bundled example, and ``modfit convert``."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from modfit.cli.main import main
from modfit.errors import LogFormatError
from modfit.formats import read_log
from modfit.formats.bimanual_csv import read_bimanual_csv

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "datasets" / "bimanual_example.csv"


def write(tmp_path, text: str) -> Path:
    p = tmp_path / "bi.csv"
    p.write_text(text)
    return p


def test_separate_feedback_with_labels(tmp_path):
    p = write(
        tmp_path,
        "subject,trial,block,choice_left,choice_right,reward_left,reward_right,rt\n"
        "a,1,1,L,R,1,0,300\n"
        "b,1,1,R,R,0,0,310\n"
        "a,2,1,R,L,0,1,320\n"
        "a,3,2,L,L,1,1,330\n",
    )
    log = read_bimanual_csv(p)
    assert log.meta.task == "bimanual" and log.module_names == ("left", "right")
    assert not log.meta.shared_actions
    assert log.subjects == ["a", "b"]
    assert any("'L' -> 0, 'R' -> 1" in n for n in log.meta.notes)
    s = log.steps
    assert s["condition"].unique().tolist() == ["separate"]
    assert s["episode"].tolist() == [0, 0, 1, 0] and s["step"].tolist() == [0, 1, 0, 0]
    assert s["info_trial"].tolist() == [1, 2, 3, 1] and "info_rt" in s.columns
    r = log.replay_data("a")
    assert r.actions.tolist() == [[0, 1], [1, 0], [0, 0]]
    assert r.states.tolist() == [[0, 0]] * 3
    assert r.reward.tolist() == [1.0, 1.0, 2.0]
    assert r.module_rewards.tolist() == [[1, 0], [0, 1], [1, 1]]


def test_summed_feedback_numeric_labels(tmp_path):
    p = write(
        tmp_path,
        "subject,trial,choice_left,choice_right,reward\ns,1,1,2,1.5\ns,2,2,2,0\ns,3,1,1,1\n",
    )
    log = read_log(p)
    assert log.steps["condition"].iloc[0] == "summed"
    assert "reward_left" not in log.steps.columns
    assert log.replay_data("s").actions.tolist() == [[0, 1], [1, 1], [0, 0]]
    assert np.isnan(log.replay_data("s").module_rewards).all()
    assert log.replay_data("s").episode.tolist() == [0, 0, 0]


def test_zero_one_kept_without_note(tmp_path):
    p = write(tmp_path, "subject,trial,choice_left,choice_right,reward\ns,1,0,1,1\ns,2,1,1,0\n")
    log = read_bimanual_csv(p)
    assert not any("choice" in n for n in log.meta.notes)
    assert log.replay_data("s").actions.tolist() == [[0, 1], [1, 1]]


def test_three_labels_is_an_error(tmp_path):
    p = write(
        tmp_path,
        "subject,trial,choice_left,choice_right,reward\ns,1,A,A,1\ns,2,B,A,0\ns,3,C,B,0\n",
    )
    with pytest.raises(LogFormatError, match="found 3") as info:
        read_bimanual_csv(p)
    assert info.value.field == "choice_left"


def test_trials_must_increase(tmp_path):
    p = write(
        tmp_path,
        "subject,trial,choice_left,choice_right,reward\ns,1,0,0,1\nt,1,0,0,1\ns,1,1,0,0\n",
    )
    with pytest.raises(LogFormatError) as info:
        read_bimanual_csv(p)
    assert info.value.row == 4 and info.value.field == "trial"
    assert str(p) in str(info.value) and "line 4" in str(info.value)


def test_missing_columns_and_bad_cells(tmp_path):
    p = write(tmp_path, "subject,trial,choice_left,choice_right\ns,1,0,0\n")
    with pytest.raises(LogFormatError, match="reward_left and reward_right"):
        read_bimanual_csv(p)
    p = write(tmp_path, "subject,trial,choice_left,reward\ns,1,0,0\n")
    with pytest.raises(LogFormatError, match="'choice_right' is missing"):
        read_bimanual_csv(p)
    p = write(tmp_path, "subject,trial,choice_left,choice_right,reward\ns,1,0,0,x\n")
    with pytest.raises(LogFormatError, match="line 2, field 'reward'"):
        read_bimanual_csv(p)


def test_columns_mapping(tmp_path):
    p = write(tmp_path, "participant,t,L,R,reward\ns,1,0,1,1\ns,2,1,1,0\n")
    log = read_bimanual_csv(
        p, columns={"subject": "participant", "trial": "t", "choice_left": "L", "choice_right": "R"}
    )
    assert log.subjects == ["s"] and len(log) == 2


def test_bundled_example_is_reproducible(tmp_path):
    readme = (ROOT / "datasets" / "README.md").read_text()
    script = re.search(r"```python\n(.*?)```", readme, re.S).group(1)
    (tmp_path / "gen.py").write_text(script)
    subprocess.run([sys.executable, str(tmp_path / "gen.py"), str(tmp_path / "x.csv")], check=True)
    assert (tmp_path / "x.csv").read_bytes() == EXAMPLE.read_bytes()
    log = read_log(EXAMPLE)
    assert log.subjects == ["P01", "P02", "P03"] and len(log) == 300
    assert sorted(log.steps["episode"].unique().tolist()) == [0, 1]


def test_convert_cli(tmp_path, capsys):
    out = tmp_path / "bi.mcap"
    assert main(["convert", str(EXAMPLE), str(out)]) == 0
    printed = capsys.readouterr().out
    assert "300 steps" in printed and "3 subjects" in printed
    assert read_log(out).equals(read_log(EXAMPLE))
    assert main(["convert", str(out), str(tmp_path / "bi.csv")]) == 0
    capsys.readouterr()
    # refuses to overwrite without --force
    assert main(["convert", str(EXAMPLE), str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["convert", str(EXAMPLE), str(out), "--force"]) == 0
    # explicit format, bad extension, bad input
    assert main(["convert", "--from", "csv", str(EXAMPLE), str(tmp_path / "z.csv")]) == 2
    assert "modfit-log" in capsys.readouterr().err
    assert main(["convert", str(EXAMPLE), str(tmp_path / "z.txt")]) == 2
    assert "extension" in capsys.readouterr().err
    assert not (tmp_path / "z.csv").exists()
