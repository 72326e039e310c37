"""The fast CSV readers give what the checked parser gives.

A canonical CSV log is read three ways: by pandas' typed columns (modfit/formats/csv_typed.py,
which ``read_csv_log`` uses on large tables), by splitting a plain table at once
(modfit/formats/csv_bulk.py), and with both switched off (the checked parser, row by row).
On every table, valid or not, they must agree: the same steps and types, or the same
refusal, word for word. And on plain tables the split gives the checked parser's cells.
"""

from __future__ import annotations

import functools
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import modfit
import modfit.formats.csv_log as csv_log
from modfit.errors import LogFormatError
from modfit.formats import BehaviourLog
from modfit.formats.csv_bulk import plain_table
from modfit.formats.csv_log import log_to_csv_text, read_csv_log
from modfit.formats.csv_table import parse_table
from modfit.formats.csv_typed import typed_columns
from modfit.formats.validate import canonical_columns

ODD_CELLS = ["", "1", "0", "-0", "+1", "01", "1.0", "1.5", "1e0", "1E2", "-1", "nan", "NaN",
             "inf", "-inf", "True", "false", "1_0", "\u0661", "x", "9007199254740993",
             "4611686018427387904", "99999999999999999999", "0.1", "3.14159265358979311600",
             "1e400", "2.5e-320"]


@functools.cache
def seed_log() -> BehaviourLog:
    log = modfit.simulate_log("bandit", "bandit", n_subjects=2, n_episodes=2, seed=5)
    steps = log.steps[log.steps["step"] < 6].reset_index(drop=True)
    steps["info_count"] = np.arange(len(steps))
    steps["info_p"] = np.linspace(0.1, 0.9, len(steps))
    steps["info_tag"] = np.where(steps["step"] % 2 == 0, "a", "b")
    return BehaviourLog(steps, log.meta)


def _read(text: str, how: str, tmp: Path):
    """Read ``text`` as a CSV log ``how``: "typed", "plain" or "checked"."""
    path = tmp / f"{how}.csv"
    path.write_text(text, encoding="utf-8", newline="")
    real = csv_log.plain_table, csv_log.TYPED_MIN_CHARS
    csv_log.TYPED_MIN_CHARS = 0 if how == "typed" else 10**18
    if how == "checked":
        csv_log.plain_table = lambda *a, **k: None
    try:
        return "ok", read_csv_log(path)
    except LogFormatError as exc:
        return "refused", str(exc).replace(str(path), "LOG")
    finally:
        csv_log.plain_table, csv_log.TYPED_MIN_CHARS = real


def _same(text: str) -> None:
    with tempfile.TemporaryDirectory() as d:
        checked = _read(text, "checked", Path(d))
        for how in ("typed", "plain"):
            fast = _read(text, how, Path(d))
            assert fast[0] == checked[0], (how, fast, checked)
            if fast[0] == "refused":
                assert fast[1] == checked[1], how
                continue
            a, b = fast[1], checked[1]
            pd.testing.assert_frame_equal(a.steps, b.steps, check_exact=True)
            assert list(a.steps.dtypes) == list(b.steps.dtypes)


FUZZ = settings(max_examples=120, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])


@FUZZ
@given(st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 10**6),
                          st.sampled_from(ODD_CELLS)), min_size=0, max_size=4))
def test_a_log_with_odd_cells_reads_the_same_or_is_refused_the_same(edits):
    text = log_to_csv_text(seed_log())
    head, body = text.split("\n", 2)[:2], text.split("\n", 2)[2]
    lines = body.rstrip("\n").split("\n")
    rows = [ln.split(",") for ln in lines]
    for r, c, cell in edits:
        row = rows[1 + r % (len(rows) - 1)]
        row[c % len(row)] = cell
    _same("\n".join(head) + "\n" + "\n".join(",".join(r) for r in rows) + "\n")


@pytest.mark.parametrize("change", ["crlf", "blank line", "quoted", "space", "short row",
                                    "long row", "no trailing newline", "unknown column",
                                    "header only", "duplicate column"])
def test_tables_that_are_not_plain_read_the_same(change):
    text = log_to_csv_text(seed_log())
    meta, body = text.split("\n", 2)[:2], text.split("\n", 2)[2]
    lines = body.rstrip("\n").split("\n")
    if change == "crlf":
        out = "\r\n".join(meta + lines) + "\r\n"
    else:
        if change == "blank line":
            lines.insert(3, "")
        elif change == "quoted":
            lines[2] = lines[2].replace(",a", ',"a"', 1)
        elif change == "space":
            lines[2] = lines[2].replace(",", ", ", 1)
        elif change == "short row":
            lines[2] = lines[2].rsplit(",", 1)[0]
        elif change == "long row":
            lines[2] += ",1"
        elif change == "unknown column":
            lines[0] = lines[0].replace("reward", "rewrd", 1)
        elif change == "header only":
            lines = lines[:1]
        elif change == "duplicate column":
            lines[0] = lines[0].replace("info_tag", "info_p")
        out = "\n".join(meta + lines) + ("" if change == "no trailing newline" else "\n")
    _same(out)


def test_plain_tables_are_split_as_the_checked_parser_splits_them():
    body = log_to_csv_text(seed_log()).split("\n", 2)[2]
    for text in (body, body.replace("\n", "\r\n"), body.rstrip("\n"),
                 body.replace(",a", ", a ", 1), "\ufeff" + body):
        got, want = plain_table(text, "x.csv", first_line=3), parse_table(text, "x.csv",
                                                                          first_line=3)
        assert got is not None
        assert list(got.cells) == list(want.cells)
        for name in want.cells:
            assert got.cells[name].tolist() == want.cells[name].tolist()
        assert got.lines.tolist() == want.lines.tolist() and got.header_line == 3
    for text in (body.replace(",a", ',"a"', 1), body.replace("\n", "\n\n", 1),
                 body.replace("info_tag", "info_x,y"), "\n" + body, body.split("\n")[0]):
        assert plain_table(text, "x.csv", first_line=3) is None
    with pytest.raises(LogFormatError, match="more than once"):
        plain_table(body.replace("info_tag", "info_p"), "x.csv", first_line=3)


def test_large_plain_tables_are_read_typed_and_others_are_not():
    kinds = {c.name: c for c in canonical_columns(seed_log().meta)}
    body = log_to_csv_text(seed_log()).split("\n", 2)[2]
    assert typed_columns(body, kinds) is not None
    assert typed_columns(body.replace("\n", "\r\n"), kinds) is not None
    assert typed_columns(body.replace(",a", ',"a"', 1), kinds) is None
    assert typed_columns(body.replace("info_tag", "info_x,y"), kinds) is None
    # a float column written as whole numbers is read again as text: 1 and 1.0 differ
    cols = typed_columns(body.replace(",0.1,", ",1.0,"), kinds)[1]
    assert cols["info_p"].dtype == np.float64
    assert typed_columns(body, kinds)[1]["info_count"].dtype == np.int64
