"""Fuzzing the readers: a mutated log reads as a valid log or raises LogFormatError, never else.

Valid CSV and MCAP logs (and a bimanual CSV, a bandit CSV and a walkway VR
trial) are cut, have bytes flipped, inserted, dropped or duplicated, and have
cells, lines or message fields dropped or duplicated. Each reader is called directly (not through
``read_log``, whose catch-all would hide a crash). Runs in well under a minute.
"""

from __future__ import annotations

import functools
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import modfit
from modfit.errors import LogFormatError
from modfit.formats import BehaviourLog
from modfit.formats.bandit_csv import read_bandit_csv
from modfit.formats.bimanual_csv import read_bimanual_csv
from modfit.formats.csv_log import log_to_csv_text, read_csv_log
from modfit.formats.mcap_log import read_mcap_log, write_mcap_log
from modfit.formats.walkway_vr import read_walkway_vr

FUZZ = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def _small(log: BehaviourLog, steps: int) -> BehaviourLog:
    keep = log.steps[log.steps["step"] < steps].reset_index(drop=True)
    return BehaviourLog(keep, log.meta)


# module-level (not fixtures), so that a failing example prints as an index, not megabytes
@functools.cache
def seed_logs() -> tuple[BehaviourLog, ...]:
    """Valid logs: separate actions with inactive modules, and shared actions with info text."""
    small_world = {"n_agents": 3, "min_active": 1, "max_active": 2}
    grid = modfit.simulate_log(
        "gridworld", n_subjects=2, n_episodes=2, seed=5, task_settings=small_world
    )
    bandit = modfit.simulate_log("bandit", "bandit", n_subjects=2, n_episodes=2, seed=5)
    bandit.steps["info_note"] = np.where(bandit.steps["step"] % 3 == 0, 'a "b", c', "d")
    return (_small(grid, 6), _small(BehaviourLog(bandit.steps, bandit.meta), 8))


@functools.cache
def seed_mcaps() -> tuple[bytes, ...]:
    out = []
    with tempfile.TemporaryDirectory() as d:
        for k, log in enumerate(seed_logs()):
            path = Path(d) / f"{k}.mcap"
            write_mcap_log(log, path)
            out.append(path.read_bytes())
    return tuple(out)


SEED = st.integers(0, 1)


BIMANUAL = (
    "subject,trial,block,choice_left,choice_right,reward_left,reward_right,rt\n"
    + "".join(f"p{s},{t},{t // 3},{t % 2},{(t // 2) % 2},{t % 3 == 0:d},1,0.{t}\n"
              for s in (1, 2) for t in range(1, 8))
)
BANDIT = "id,arm,win,block\n" + "".join(
    f"{s},{'LR'[t % 2]},{t % 3 == 0:d},{t // 4}\n" for s in "ab" for t in range(8)
)


# ------------------------------------------------------------------ mutations
@st.composite
def byte_mutations(draw, data: bytes) -> bytes:
    """Cut, flip, insert, drop or duplicate bytes (one to three times)."""
    b = bytearray(data)
    for _ in range(draw(st.integers(1, 3))):
        if not b:
            break
        i = draw(st.integers(0, len(b) - 1))
        op = draw(st.sampled_from(["cut", "flip", "insert", "drop", "duplicate"]))
        if op == "cut":
            del b[i:]
        elif op == "flip":
            b[i] ^= draw(st.integers(1, 255))
        elif op == "insert":
            b[i:i] = draw(st.binary(min_size=1, max_size=4))
        else:
            n = draw(st.integers(1, 16))
            piece = bytes(b[i:i + n])
            if op == "drop":
                del b[i:i + n]
            else:
                b[i:i] = piece
    return bytes(b)


@st.composite
def cell_mutations(draw, text: str) -> str:
    """Drop or duplicate a cell or a line, or blank or replace a cell, in a CSV text."""
    lines = text.split("\n")
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(lines) - 1))
        op = draw(st.sampled_from(
            ["drop cell", "duplicate cell", "blank cell", "replace cell", "drop line",
             "duplicate line"]
        ))
        if op == "drop line":
            del lines[i]
        elif op == "duplicate line":
            lines.insert(i, lines[i])
        else:
            cells = lines[i].split(",")
            j = draw(st.integers(0, len(cells) - 1))
            if op == "drop cell":
                del cells[j]
            elif op == "duplicate cell":
                cells.insert(j, cells[j])
            elif op == "blank cell":
                cells[j] = ""
            else:
                cells[j] = draw(st.sampled_from(
                    ["-1", "1e400", "nan", "x", "2.5", "9999", '"', "99999999999999999999",
                     " 1", "0x1", "1_0", "True", "\r"]
                ))
            lines[i] = ",".join(cells)
        if not lines:
            break
    return "\n".join(lines)


def check_outcome(read, path) -> None:
    """``read(path)`` returns a valid log or raises LogFormatError; nothing else."""
    try:
        log = read(path)
    except LogFormatError as exc:
        assert str(path) in str(exc) and "\n" not in str(exc)
        return
    assert isinstance(log, BehaviourLog) and len(log) > 0
    again = BehaviourLog(log.steps, log.meta, path=log.path)  # still valid when re-checked
    assert again.steps.equals(log.steps)
    for subject in log.subjects:
        r = log.replay_data(subject)
        assert r.states.shape[0] == len(r.episode)


# ------------------------------------------------------------------ the fuzz tests
@FUZZ
@given(data=st.data())
def test_mutated_canonical_csv(tmp_path, data):
    log = seed_logs()[data.draw(SEED)]
    text = log_to_csv_text(log)
    if data.draw(st.booleans()):
        raw = data.draw(byte_mutations(text.encode()))
    else:
        raw = data.draw(cell_mutations(text)).encode()
    path = tmp_path / "fuzz.csv"
    path.write_bytes(raw)
    check_outcome(read_csv_log, path)


@FUZZ
@given(data=st.data())
def test_mutated_mcap_bytes(tmp_path, data):
    raw = data.draw(byte_mutations(seed_mcaps()[data.draw(SEED)]))
    path = tmp_path / "fuzz.mcap"
    path.write_bytes(raw)
    check_outcome(read_mcap_log, path)
    check_outcome(lambda p: read_mcap_log(p, allow_truncated=True), path)


@settings(FUZZ, max_examples=50)
@given(data=st.data())
def test_mcap_with_message_fields_dropped_or_duplicated(tmp_path, data):
    """Step messages with a field left out, or a field's value copied into another field."""
    log = seed_logs()[data.draw(SEED)]
    steps = log.steps.astype(object).copy()
    for _ in range(data.draw(st.integers(1, 3))):
        row = data.draw(st.integers(0, len(steps) - 1))
        col = data.draw(st.sampled_from(list(steps.columns)))
        if data.draw(st.booleans()):
            steps.iat[row, steps.columns.get_loc(col)] = None
        else:
            other = data.draw(st.sampled_from(list(steps.columns)))
            steps.iat[row, steps.columns.get_loc(other)] = steps.iat[
                row, steps.columns.get_loc(col)
            ]
    broken = BehaviourLog(steps, log.meta, validate=False)
    path = tmp_path / "fields.mcap"
    write_mcap_log(broken, path, episodes=False)  # the episode channel needs valid steps
    check_outcome(read_mcap_log, path)


@FUZZ
@given(data=st.data())
def test_mutated_bimanual_csv(tmp_path, data):
    if data.draw(st.booleans()):
        raw = data.draw(byte_mutations(BIMANUAL.encode()))
    else:
        raw = data.draw(cell_mutations(BIMANUAL)).encode()
    path = tmp_path / "bimanual.csv"
    path.write_bytes(raw)
    check_outcome(read_bimanual_csv, path)


@FUZZ
@given(data=st.data())
def test_mutated_bandit_csv(tmp_path, data):
    if data.draw(st.booleans()):
        raw = data.draw(byte_mutations(BANDIT.encode()))
    else:
        raw = data.draw(cell_mutations(BANDIT)).encode()
    path = tmp_path / "bandit.csv"
    path.write_bytes(raw)
    columns = {"subject": "id", "choice": "arm", "reward": "win", "episode": "block"}
    check_outcome(lambda p: read_bandit_csv(p, columns=columns), path)


WALKWAY = "".join(
    f"{t}#{0.1 * t:.1f},{0.2 * t:.1f},{10 * t}#1,1;-1,0.5;#2,2;#0,0;1,0;2,0.5;#2,1\n"
    for t in range(4)
)


@FUZZ
@given(data=st.data())
def test_mutated_walkway_trial(tmp_path, data):
    if data.draw(st.booleans()):
        raw = data.draw(byte_mutations(WALKWAY.encode()))
    else:
        raw = data.draw(cell_mutations(WALKWAY.replace(";", ",;"))).replace(",;", ";").encode()
    path = tmp_path / "subj07" / "07_1_4.data"
    path.parent.mkdir(exist_ok=True)
    path.write_bytes(raw)
    check_outcome(read_walkway_vr, path)


def test_the_seeds_themselves_read_back(tmp_path):
    mcap_seeds = seed_mcaps()
    for k, log in enumerate(seed_logs()):
        path = tmp_path / f"{k}.csv"
        path.write_text(log_to_csv_text(log))
        assert read_csv_log(path).equals(log)
        path = tmp_path / f"{k}.mcap"
        path.write_bytes(mcap_seeds[k])
        assert read_mcap_log(path).equals(log)
    assert len(read_bimanual_csv(io_path(tmp_path, BIMANUAL))) == 14
    bandit = read_bandit_csv(io_path(tmp_path, BANDIT), columns={"subject": "id", "choice": "arm",
                                                                   "reward": "win"})
    assert len(bandit) == 16 and pd.api.types.is_integer_dtype(bandit.steps["action"])
    trial = tmp_path / "subj07" / "07_1_4.data"
    trial.parent.mkdir()
    trial.write_text(WALKWAY)
    assert len(read_walkway_vr(trial)) == 3


def io_path(tmp_path, text: str):
    path = tmp_path / f"t{abs(hash(text))}.csv"
    open(path, "w", encoding="utf-8").write(text)
    return path
