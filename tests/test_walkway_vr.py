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
