"""Validation of behaviour logs: each error names the file, the line and the field."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from benchmarks.validate import big_log  # the benchmark's large log (pytest pythonpath ".")
from modfit.agent.spec import ModuleSpec
from modfit.errors import LogFormatError
from modfit.formats import BehaviourLog, LogMeta
from modfit.formats.csv_log import log_to_csv_text, read_csv_log, write_csv_log

SEP = LogMeta(
    "gridworld", (ModuleSpec("left", 3, 2), ModuleSpec("right", 4, 2)), shared_actions=False
)
SHARED = LogMeta("foraging", (ModuleSpec("food", 5, 3), ModuleSpec("pred", 5, 3)), True)

GOOD_SEP = """subject,episode,step,active,action_left,action_right,state_left,state_right,reward
s1,0,0,left|right,0,1,2,3,1.5
s1,0,1,left|right,1,1,0,0,0.0
s1,1,0,right,,0,,1,-1.0
s2,0,0,left,1,,2,,2.0
"""


def write(tmp_path, body: str, meta: LogMeta = SEP, name: str = "log.csv") -> str:
    log = BehaviourLog(pd.DataFrame({"subject": []}), meta, validate=False)
    path = tmp_path / name
    head = "".join(line + "\n" for line in log_to_csv_text(log).splitlines()[:2])
    path.write_text(head + body)
    return str(path)


def edit(line: int, new: str) -> str:
    """GOOD_SEP with data line ``line`` (1-based within the table, 1 = header) replaced."""
    lines = GOOD_SEP.splitlines()
    lines[line - 1] = new
    return "\n".join(lines) + "\n"


def expect(tmp_path, body, line, field, *words, meta=SEP):
    path = write(tmp_path, body, meta)
    with pytest.raises(LogFormatError) as info:
        read_csv_log(path)
    err = info.value
    text = str(err)
    assert path in text
    assert err.row == line, text
    assert err.field == field, text
    assert f"line {line}" in text
    for w in words:
        assert w in text, text
    return text


def test_good_log_reads(tmp_path):
    log = read_csv_log(write(tmp_path, GOOD_SEP))
    assert log.subjects == ["s1", "s2"]
    r = log.replay_data("s1")
    assert r.states.tolist() == [[2, 3], [0, 0], [-1, 1]]
    assert r.actions.tolist() == [[0, 1], [1, 1], [-1, 0]]
    assert r.active.tolist() == [[True, True], [True, True], [False, True]]
    assert r.episode.tolist() == [0, 0, 1]
    assert r.reward.tolist() == [1.5, 0.0, -1.0]
    assert np.isnan(r.module_rewards).all()
    assert r.states.dtype == np.int64 and r.active.dtype == bool


def test_missing_required_column(tmp_path):
    body = (
        "\n".join(
            ",".join(c for i, c in enumerate(line.split(",")) if i != 8)
            for line in GOOD_SEP.splitlines()
        )
        + "\n"
    )
    expect(tmp_path, body, 3, "reward", "required column 'reward' is missing")


def test_misspelled_column_names_nearest(tmp_path):
    body = GOOD_SEP.replace("state_right", "state_rigth", 1)
    expect(tmp_path, body, 3, "state_rigth", "unknown column", "did you mean 'state_right'")


def test_shared_action_column_in_separate_log(tmp_path):
    body = GOOD_SEP.replace("action_left", "action", 1)
    expect(tmp_path, body, 3, "action", "separate action spaces")


def test_non_integer_episode(tmp_path):
    expect(tmp_path, edit(3, "s1,abc,1,left|right,1,1,0,0,0.0"), 5, "episode", "'abc'", "integer")


def test_fractional_state(tmp_path):
    expect(tmp_path, edit(2, "s1,0,0,left|right,0,1,1.5,3,1.5"), 4, "state_left", "1.5")


def test_empty_required_reward(tmp_path):
    expect(tmp_path, edit(4, "s1,1,0,right,,0,,1,"), 6, "reward", "empty")


def test_nan_reward(tmp_path):
    expect(tmp_path, edit(4, "s1,1,0,right,,0,,1,nan"), 6, "reward", "finite")


def test_empty_subject(tmp_path):
    expect(tmp_path, edit(5, ",0,0,left,1,,2,,2.0"), 7, "subject", "empty")


def test_action_out_of_range(tmp_path):
    expect(tmp_path, edit(3, "s1,0,1,left|right,1,2,0,0,0.0"), 5, "action_right", "0..1", "2")


def test_state_out_of_range(tmp_path):
    expect(tmp_path, edit(2, "s1,0,0,left|right,0,1,2,4,1.5"), 4, "state_right", "0..3", "found 4")


def test_negative_state(tmp_path):
    expect(tmp_path, edit(2, "s1,0,0,left|right,0,1,-1,3,1.5"), 4, "state_left", "found -1")


def test_duplicated_step(tmp_path):
    expect(tmp_path, edit(3, "s1,0,0,left|right,1,1,0,0,0.0"), 5, "step", "duplicated")


def test_steps_out_of_order(tmp_path):
    expect(tmp_path, edit(3, "s1,0,2,left|right,1,1,0,0,0.0"), 5, "step", "expected step 1")


def test_episode_must_start_at_step_zero(tmp_path):
    expect(tmp_path, edit(4, "s1,1,1,right,,0,,1,-1.0"), 6, "step", "expected step 0")


def test_subjects_contiguous_and_episodes_increasing(tmp_path):
    body = edit(4, "s1,1,0,right,,0,,1,-1.0") + "s1,0,5,left,1,,2,,2.0\n"
    expect(tmp_path, body, 8, "subject", "contiguous")
    body2 = GOOD_SEP.replace("s2,0,0", "s1,0,0")
    expect(tmp_path, body2, 7, "episode", "non-decreasing")


def test_active_changes_inside_episode(tmp_path):
    expect(tmp_path, edit(3, "s1,0,1,left,1,,0,,0.0"), 5, "active", "changes inside episode 0")


def test_unknown_module_in_active(tmp_path):
    expect(
        tmp_path, edit(5, "s2,0,0,lefft,1,,2,,2.0"), 7, "active", "'lefft'", "did you mean 'left'"
    )


def test_state_for_inactive_module(tmp_path):
    expect(tmp_path, edit(4, "s1,1,0,right,,0,2,1,-1.0"), 6, "state_left", "not active")


def test_action_for_inactive_module(tmp_path):
    expect(tmp_path, edit(4, "s1,1,0,right,1,0,,1,-1.0"), 6, "action_left", "not active")


def test_missing_state_for_active_module(tmp_path):
    expect(tmp_path, edit(2, "s1,0,0,left|right,0,1,,3,1.5"), 4, "state_left", "active module")


def test_condition_changes_inside_episode(tmp_path):
    body = GOOD_SEP.replace("subject,", "condition,subject,", 1)
    lines = body.splitlines()
    lines = [lines[0]] + ["a," + x for x in lines[1:]]
    lines[2] = "b," + lines[2][2:]
    expect(tmp_path, "\n".join(lines) + "\n", 5, "condition", "'a'", "'b'")


def test_shared_action_range(tmp_path):
    body = (
        "subject,episode,step,active,action,state_food,state_pred,reward,info_x\n"
        "s,0,0,food,2,4,,0.5,hello\n"
        "s,0,1,food,3,4,,0.5,hello\n"
    )
    expect(tmp_path, body, 5, "action", "0..2", meta=SHARED)


def test_bad_header_lines(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("subject,episode\n")
    with pytest.raises(LogFormatError, match="line 1"):
        read_csv_log(p)
    p.write_text("# modfit-log 1\n# {not json\n")
    with pytest.raises(LogFormatError, match="line 2"):
        read_csv_log(p)
    p.write_text('# modfit-log 1\n# {"task": "x", "modules": [], "shared_actions": true}\n')
    with pytest.raises(LogFormatError, match="at least one module"):
        read_csv_log(p)
    p.write_text('# modfit-log 1\n# {"task": "x", "modules": [], "shared_actons": true}\n')
    with pytest.raises(LogFormatError, match="did you mean 'shared_actions'"):
        read_csv_log(p)


def test_in_memory_errors_name_rows():
    df = pd.DataFrame(
        {
            "subject": ["a", "a"],
            "episode": [0, 0],
            "step": [0, 1],
            "active": ["food", "food"],
            "action": [0, 1],
            "state_food": [1, 7],
            "state_pred": [None, None],
            "reward": [0.0, 1.0],
        }
    )
    with pytest.raises(LogFormatError) as info:
        BehaviourLog(df, SHARED)
    assert "<memory>, row 1, field 'state_food'" in str(info.value)


def test_a_large_log_validates_and_replays():
    # its speed: benchmarks/validate.py (a timed assertion here fails on a busy machine)
    df = big_log(100_000)
    log = BehaviourLog(df, SHARED)
    assert sum(log.replay_data(s).n_steps for s in log.subjects) == len(df)
    r = log.replay_data("s3")
    assert r.n_steps == 10_000
    assert (
        r.actions[r.active] == np.repeat(df["action"][30_000:40_000].to_numpy(), r.active.sum(1))
    ).all()
    assert (r.actions[~r.active] == -1).all() and (r.states[~r.active] == -1).all()


def test_subset_and_concat():
    log = BehaviourLog(big_log(2000), SHARED)
    a = log.subset(["s0", "s1"])
    b = log.subset("s5")
    assert a.subjects == ["s0", "s1"] and b.subjects == ["s5"]
    joined = BehaviourLog.concat([a, b])
    assert joined.subjects == ["s0", "s1", "s5"]
    np.testing.assert_array_equal(joined.replay_data("s5").states, log.replay_data("s5").states)
    with pytest.raises(Exception, match="'s0' is in both"):
        BehaviourLog.concat([a, a])
    other = BehaviourLog(pd.DataFrame(), SEP, validate=False)
    with pytest.raises(Exception, match="task"):
        BehaviourLog.concat([a, other])
    with pytest.raises(Exception, match="no subject"):
        log.replay_data("nobody")


def test_csv_write_read_identical(tmp_path):
    log = BehaviourLog(big_log(4000), SHARED)
    write_csv_log(log, tmp_path / "a.csv")
    back = read_csv_log(tmp_path / "a.csv")
    assert back.equals(log)


def _as_columns(df: pd.DataFrame) -> dict[str, np.ndarray]:
    """The frame as a reader would hand it over: text as objects, None where empty."""
    return {c: df[c].to_numpy(dtype=object, na_value=None) if df[c].dtype.kind not in "if"
            else df[c].to_numpy() for c in df.columns}


def test_columns_and_frame_give_the_same_log():
    df = big_log(2000)
    from_frame = BehaviourLog(df, SHARED)
    from_columns = BehaviourLog(_as_columns(df), SHARED)
    assert from_columns.equals(from_frame)
    assert len(from_columns) == 2000 and from_columns.subjects == from_frame.subjects
    a, b = from_columns.subset(["s3", "s1"]), from_frame.subset(["s3", "s1"])
    assert a.equals(b) and a.subjects == ["s3", "s1"]
    for s in a.subjects:
        ra, rb = a.replay_data(s), b.replay_data(s)
        for field in ("episode", "active", "states", "actions", "reward"):
            np.testing.assert_array_equal(getattr(ra, field), getattr(rb, field))
    assert str(a.steps["state_pred"].dtype) == "Int64"
    assert list(a.steps.columns) == list(df.columns)


@pytest.mark.parametrize(
    ("column", "cell", "words"),
    [
        ("action", "1_0", "expected an integer, found '1_0'"),
        ("action", "2.5", "expected an integer, found '2.5'"),
        ("action", "1e30", "expected an integer in 0..2"),
        ("action", "7", "expected an integer in 0..2"),
        ("reward", "nan", "expected a finite number, found 'nan'"),
        ("reward", "inf", "expected a finite number, found inf"),
        ("reward", "one", "expected a finite number, found 'one'"),
        ("subject", "", "expected a non-empty value"),
        ("action", "\u0661", "expected an integer, found '\u0661'"),  # Arabic-Indic one
        ("reward", "\u0661.5", "expected a finite number"),
        ("action", True, "expected an integer, found True"),  # pandas would read 1
        ("reward", False, "expected a finite number, found False"),
        ("episode", str(2**62), "expected an integer below 2**62"),
        ("step", 2**63 - 1, "expected an integer below 2**62"),
        ("step", "-1", "expected an integer >= 0, found -1"),
    ],
)
def test_text_cells_are_read_as_numbers_or_refused(column, cell, words):
    df = big_log(400)
    cols = _as_columns(df)
    cols = {k: v.astype(object) for k, v in cols.items()}
    cols[column][17] = cell
    with pytest.raises(LogFormatError) as info:
        BehaviourLog(cols, SHARED)
    assert info.value.row == 17 and info.value.field == column, str(info.value)
    assert words in str(info.value)
    df[column] = df[column].astype(object)
    df.loc[17, column] = cell
    with pytest.raises(LogFormatError) as info:  # a DataFrame is read the same way
        BehaviourLog(df, SHARED)
    assert info.value.row == 17 and info.value.field == column, str(info.value)
    assert words in str(info.value)


def test_text_cells_that_are_numbers_are_accepted():
    df = big_log(400)
    cols = _as_columns(df)
    cols["action"] = np.array([f" {v} " if i % 2 else f"{v}.0" for i, v in enumerate(
        df["action"])], dtype=object)
    cols["reward"] = np.array([repr(v) for v in df["reward"]], dtype=object)
    log = BehaviourLog(cols, SHARED)
    assert log.equals(BehaviourLog(df, SHARED))


def test_integers_past_float_precision_are_read_exactly():
    df = big_log(400)
    cols = _as_columns(df)
    big = 2**53 + 1  # a float64 would make it 2**53
    for cells in (np.array([str(big + e) for e in df["episode"]], dtype=object),
                  np.array([big + int(e) for e in df["episode"]], dtype=object)):
        cols["episode"] = cells
        episodes = BehaviourLog(cols, SHARED).steps["episode"]
        assert episodes.iloc[0] == big and (episodes.to_numpy() - big == df["episode"]).all()
