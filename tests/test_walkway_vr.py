"""The walkway VR reader on the real data folder, and its errors on bad input."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from modfit.errors import LogFormatError
from modfit.formats.walkway_vr import (
    CANDIDATE_TURNS_DEG,
    read_walkway_vr,
    turn_to_action,
    walkway_vr_frame,
)

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "walkway-vr"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"VR data folder {DATA} is absent")
ACTIVE = {"1": "path", "2": "path|obstacle", "3": "path|target", "4": "path|obstacle|target"}
NAMES = {"1": "none", "2": "obst", "3": "targ", "4": "both"}


@pytest.fixture(scope="module")
def log():
    if not DATA.is_dir():
        pytest.skip(f"VR data folder {DATA} is absent")
    return read_walkway_vr(DATA)


def test_turn_to_action():
    assert CANDIDATE_TURNS_DEG[0] == -157.5 and CANDIDATE_TURNS_DEG[-1] == 180.0
    assert turn_to_action(0.0) == 7 and turn_to_action(11.0) == 7 and turn_to_action(12.0) == 8
    assert turn_to_action(-180.0) == 15 and turn_to_action(170.0) == 15
    assert turn_to_action(-160.0) == 0
    assert np.array_equal(turn_to_action(CANDIDATE_TURNS_DEG), np.arange(16))


@needs_data
def test_all_subjects_and_trials(log):
    df = log.steps
    assert log.subjects == ["31", "32", "33", "34", "35"]
    assert df.groupby("subject").episode.nunique().tolist() == [16] * 5
    assert df[["subject", "episode"]].drop_duplicates().shape[0] == 80
    assert [m.name for m in log.meta.modules] == ["target", "obstacle", "path"]
    assert all(m.n_states == 442 and m.n_actions == 16 for m in log.meta.modules)
    assert (df.reward == 0.0).all() and any("no reward" in n for n in log.meta.notes)
    assert df.action.between(0, 15).all()
    # one step per sample but the last of each trial
    files = sorted(DATA.glob("subj*/*.data"))
    n_samples = sum(sum(1 for line in open(f) if line.strip()) for f in files)
    assert len(df) == n_samples - len(files)


@needs_data
def test_conditions_and_active_sets_match_file_names(log):
    df = log.steps
    for f in sorted(DATA.glob("subj*/*.data")):
        subj, trial, task = re.match(r"(\d+)_(\d+)_(\d+)\.data", f.name).groups()
        rows = df[(df.subject == subj) & (df.info_trial == int(trial))]
        assert len(rows) > 0
        assert set(rows.condition) == {NAMES[task]} and set(rows.active) == {ACTIVE[task]}
        for m in ("target", "obstacle", "path"):
            present = rows[f"state_{m}"].notna()
            assert present.all() if m in ACTIVE[task] else not present.any()
    # episodes are numbered 0.. in trial order within each subject
    for _, g in df.groupby("subject"):
        first = g.groupby("episode").info_trial.first()
        assert first.index.tolist() == list(range(16)) and first.is_monotonic_increasing


@needs_data
def test_raw_fields_consistent(log):
    df = log.steps
    g = df[df.subject == "33"]
    e = g[g.episode == 2]
    # move_dir of step t is prev_move_dir of step t+1; turn is their wrapped difference
    assert np.allclose(e.info_move_dir.to_numpy()[:-1], e.info_prev_move_dir.to_numpy()[1:])
    assert np.isnan(e.info_prev_move_dir.iloc[0])
    d = (e.info_move_dir - e.info_ref_dir + 180) % 360 - 180
    assert np.allclose(np.abs(d), np.abs(e.info_turn), atol=1e-9)
    dx = np.diff(e.info_x.to_numpy())
    dz = np.diff(e.info_z.to_numpy())
    assert np.allclose(np.hypot(dx, dz), e.info_step_len.to_numpy()[:-1])
    s = log.meta.settings
    assert s["candidate_turns_deg"] == CANDIDATE_TURNS_DEG.tolist()
    assert 0.1 < s["step_len"]["median"] < 0.3
    # the converted heading points roughly along the movement (the files' heading is clockwise
    # from +z): median deviation well under 45 degrees
    moving = df.info_step_len > 0.05
    dev = (df.info_heading[moving] - df.info_move_dir[moving] + 180) % 360 - 180
    assert np.median(np.abs(dev)) < 30.0


@needs_data
def test_single_subject_folder_and_file_and_filter():
    steps, meta = walkway_vr_frame(DATA / "subj32")
    assert set(steps.subject) == {"32"} and steps.episode.nunique() == 16
    f = sorted((DATA / "subj31").glob("*.data"))[0]
    one = read_walkway_vr(f)
    assert one.steps.episode.unique().tolist() == [0]
    two = read_walkway_vr(DATA, subjects=[34, "subj35"])
    assert two.subjects == ["34", "35"]
    with pytest.raises(LogFormatError, match="not found"):
        read_walkway_vr(DATA, subjects=["99"])


def test_errors(tmp_path):
    with pytest.raises(LogFormatError, match="no .data files"):
        read_walkway_vr(tmp_path)
    bad_name = tmp_path / "subj01" / "trial.data"
    bad_name.parent.mkdir()
    bad_name.write_text("0#0,0,0#1,1;#2,2;#0,0;1,0;#1,0\n1#0,0.2,0#1,1;#2,2;#0,0;1,0;#1,0\n")
    with pytest.raises(LogFormatError, match="SS_TRIAL_TASK"):
        read_walkway_vr(bad_name)
    good = tmp_path / "subj01" / "01_1_2.data"
    shutil.move(bad_name, good)
    assert len(read_walkway_vr(good).steps) == 1
    lines = good.read_text().splitlines()
    good.write_text(lines[0] + "\n" + "1#0,oops,0#1,1;#2,2;#0,0;1,0;#1,0\n")
    with pytest.raises(LogFormatError, match=r"line 2, field 'x,z,heading'") as err:
        read_walkway_vr(good)
    assert err.value.row == 2 and str(good) in str(err.value)
    good.write_text(lines[0] + "\n" + "1#0,0.2,0#1,1;#2,2\n")
    with pytest.raises(LogFormatError, match=r"line 2: expected 6 fields"):
        read_walkway_vr(good)
    good.write_text(lines[0] + "\n" + "1#0,0.2,0#1,1;#2,x;#0,0;1,0;#1,0\n")
    with pytest.raises(LogFormatError, match="field 'obstacles'"):
        read_walkway_vr(good)


@pytest.mark.skipif(not DATA.exists(), reason="walkway VR data not found")
def test_path_is_oriented_the_way_each_trial_is_walked():
    log = read_walkway_vr(DATA)
    f = log.steps
    per_trial = f.groupby(["subject", "info_trial"])["info_path_reversed"].first()
    assert per_trial.sum() == 40  # every other trial starts at the elevator end
    moving = f["info_step_len"] >= 0.05
    ahead = (np.abs(f.loc[moving, "info_angle_path"]) < 90).mean()
    assert ahead > 0.9  # the look-ahead point lies ahead of the walker


LINE0 = "0#0,0,0#1,1;#2,2;#0,0;1,0;#1,0"
LINE1 = "1#0,0.2,0#1,1;#2,2;#0,0;1,0;#1,0"


def _trial(tmp_path, text: str, name: str = "01_1_2.data") -> Path:
    path = tmp_path / "subj01" / name
    path.parent.mkdir(exist_ok=True)
    path.write_bytes(text.encode())
    return path


@pytest.mark.parametrize("cut", range(1, len(LINE1)))
def test_a_last_line_cut_anywhere_is_refused(tmp_path, cut):
    path = _trial(tmp_path, LINE0 + "\n" + LINE1 + "\n" + LINE1.replace("1#", "2#", 1)[:cut])
    with pytest.raises(LogFormatError) as err:
        read_walkway_vr(path)
    assert err.value.row == 3 and str(path) in str(err.value), str(err.value)


@pytest.mark.parametrize(
    "line,field,words",
    [
        ("1#0,0.2,0#1,1;#2,2;#0,0;1,0;#1", "elevator", "two numbers"),
        ("1#0,0.2,0#1,1;#2,2;#0,0;1,0;#1,x", "elevator", "'1,x'"),
        ("1#0,0.2,0#1,1;#2,2;#0,0;1,0;#", "elevator", "two numbers"),
        ("1#0,0.2,0#1,1#2,2;#0,0;1,0;#1,0", "targets", "final ';'"),
        ("1#0,0.2,0#1,1;#2,2;#0,0;1,0#1,0", "waypoints", "final ';'"),
        ("1#0,0.2,0#1,1;#2,2;3;#0,0;1,0;#1,0", "obstacles", "'3'"),
        ("1#0,0.2,0#1,1;#2,inf;#0,0;1,0;#1,0", "obstacles", "finite"),
        ("2#0,0.2,0#1,1;#2,2;#0,0;1,0;#1,0", "t", "expected step index 1"),
        ("0#0,0.2,0#1,1;#2,2;#0,0;1,0;#1,0", "t", "expected step index 1"),
        ("1.5#0,0.2,0#1,1;#2,2;#0,0;1,0;#1,0", "t", "integer"),
        ("1#0,0.2,nan#1,1;#2,2;#0,0;1,0;#1,0", "x,z,heading", "three numbers"),
    ],
)
def test_every_field_of_every_line_is_checked(tmp_path, line, field, words):
    path = _trial(tmp_path, LINE0 + "\n" + line + "\n")
    with pytest.raises(LogFormatError) as err:
        read_walkway_vr(path)
    assert err.value.row == 2 and err.value.field == field, str(err.value)
    assert words in str(err.value)


def test_first_step_index_is_zero(tmp_path):
    path = _trial(tmp_path, LINE1 + "\n" + LINE1.replace("1#", "2#", 1) + "\n")
    with pytest.raises(LogFormatError, match="expected step index 0") as err:
        read_walkway_vr(path)
    assert err.value.row == 1


def test_bom_crlf_and_no_targets_are_accepted(tmp_path):
    plain = read_walkway_vr(_trial(tmp_path, LINE0 + "\n" + LINE1 + "\n"))
    other = tmp_path / "other"
    other.mkdir()
    text = "\ufeff" + LINE0 + "\r\n" + LINE1 + "\r\n"
    windows = read_walkway_vr(_trial(other, text))
    assert windows.steps.equals(plain.steps)
    empty_targets = LINE0.replace("#1,1;#", "##") + "\n" + LINE1.replace("#1,1;#", "##") + "\n"
    no_targets = read_walkway_vr(_trial(tmp_path, empty_targets, "01_2_1.data"))
    assert no_targets.steps["info_n_targets"].tolist() == [0]


def test_non_utf8_file_is_refused(tmp_path):
    path = _trial(tmp_path, LINE0 + "\n")
    path.write_bytes(b"\xff\xfe" + path.read_bytes())
    with pytest.raises(LogFormatError, match="UTF-8"):
        read_walkway_vr(path)


@needs_data
def test_readme_fit_command_on_the_data_folder_layout(tmp_path, capsys):
    """``modfit fit ../shared/data/walkway-vr --model walkway-expert`` as the README has it.

    The real folder is detected; the command runs on a copy of its layout
    (walkway-vr/subjSS/*.data) cut to four trials of one subject, to stay fast.
    """
    from modfit.cli.main import main
    from modfit.formats.detect import detect_format

    assert detect_format(DATA) == "walkway-vr"
    root = tmp_path / "walkway-vr"
    (root / "subj31").mkdir(parents=True)
    for task in "1234":
        f = sorted((DATA / "subj31").glob(f"31_*_{task}.data"))[0]
        shutil.copy(f, root / "subj31" / f.name)
    assert detect_format(root) == "walkway-vr"
    out = tmp_path / "fits.csv"
    code = main(["fit", str(root), "--model", "walkway-expert", "--out", str(out),
                 "--starts", "1", "--no-progress"])
    assert code == 0, capsys.readouterr().err
    fits = __import__("pandas").read_csv(out)
    assert set(fits["condition"]) == {"none", "obst", "targ", "both"}
    assert fits["error"].isna().all()
