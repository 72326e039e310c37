"""CSV readers on what people's tools write and on broken tables: exact file lines, one reason.

Each class of failure has its own cases: files without rows, ragged rows (too many
and too few cells, after comment headers, blank lines and multi-line cells),
duplicated names; and what is accepted: a UTF-8 byte-order mark, CRLF line ends.
"""

from __future__ import annotations

import pytest

import modfit
from modfit.errors import LogFormatError
from modfit.formats import read_log, write_log
from modfit.formats.bandit_csv import read_bandit_csv
from modfit.formats.bimanual_csv import read_bimanual_csv
from modfit.formats.csv_log import read_csv_log

BOM = b"\xef\xbb\xbf"

BIMANUAL = (
    "subject,trial,choice_left,choice_right,reward_left,reward_right\n"
    "p1,1,0,1,1,0\n"
    "p1,2,1,1,0,1\n"
    "p1,3,0,0,1,1\n"
    "p2,1,1,0,0,0\n"
    "p2,2,0,1,1,1\n"
    "p2,3,1,1,0,1\n"
)
BANDIT = "id,arm,win\na,L,1\na,R,0\na,L,1\nb,R,1\nb,R,0\nb,L,0\n"
BANDIT_COLUMNS = {"subject": "id", "choice": "arm", "reward": "win"}


@pytest.fixture(scope="module")
def canonical(tmp_path_factory):
    """A simulated bimanual log as canonical CSV text (lines: magic, metadata, header, rows)."""
    path = tmp_path_factory.mktemp("c") / "log.csv"
    write_log(modfit.simulate_log("bimanual", "bimanual-credit", n_subjects=2, seed=4), path)
    return path.read_bytes()


def refused(path, reader=read_log, **kw) -> LogFormatError:
    with pytest.raises(LogFormatError) as info:
        reader(path, **kw)
    assert str(path) in str(info.value)
    assert "\n" not in str(info.value)
    return info.value


# ------------------------------------------------------------------ accepted: BOM, CRLF
@pytest.mark.parametrize("bom", [False, True])
@pytest.mark.parametrize("crlf", [False, True])
def test_canonical_csv_with_bom_and_crlf_reads_and_fits_the_same(tmp_path, canonical, bom, crlf):
    data = canonical.replace(b"\n", b"\r\n") if crlf else canonical
    path = tmp_path / "excel.csv"
    path.write_bytes((BOM if bom else b"") + data)
    plain = tmp_path / "plain.csv"
    plain.write_bytes(canonical)
    log, ref = read_log(path), read_log(plain)
    assert log.steps.equals(ref.steps) and log.meta == ref.meta
    got = modfit.fit(log, "bimanual-credit", starts=1, progress=False)
    want = modfit.fit(ref, "bimanual-credit", starts=1, progress=False)
    assert got.subjects_["loglik"].tolist() == want.subjects_["loglik"].tolist()
    assert got.params_.equals(want.params_)


@pytest.mark.parametrize("bom", [False, True])
@pytest.mark.parametrize("crlf", [False, True])
def test_bimanual_csv_with_bom_and_crlf_reads_and_fits_the_same(tmp_path, bom, crlf):
    text = BIMANUAL.replace("\n", "\r\n") if crlf else BIMANUAL
    path = tmp_path / "excel.csv"
    path.write_bytes((BOM if bom else b"") + text.encode())
    plain = tmp_path / "plain.csv"
    plain.write_text(BIMANUAL)
    assert read_log(path, format=None).meta.task == "bimanual"
    log, ref = read_bimanual_csv(path), read_bimanual_csv(plain)
    assert log.steps.equals(ref.steps)
    got = modfit.fit(log, "bimanual-decomposed", starts=1, progress=False)
    want = modfit.fit(ref, "bimanual-decomposed", starts=1, progress=False)
    assert got.subjects_["loglik"].tolist() == want.subjects_["loglik"].tolist()


@pytest.mark.parametrize("bom", [False, True])
@pytest.mark.parametrize("crlf", [False, True])
def test_bandit_csv_with_bom_and_crlf_reads_the_same(tmp_path, bom, crlf):
    text = BANDIT.replace("\n", "\r\n") if crlf else BANDIT
    path = tmp_path / "excel.csv"
    path.write_bytes((BOM if bom else b"") + text.encode())
    plain = tmp_path / "plain.csv"
    plain.write_text(BANDIT)
    log = read_bandit_csv(path, columns=BANDIT_COLUMNS)
    ref = read_bandit_csv(plain, columns=BANDIT_COLUMNS)
    assert log.steps.equals(ref.steps)
    assert log.replay_data("a").actions[:, 0].tolist() == [0, 1, 0]


def test_blank_lines_are_skipped_and_later_lines_keep_their_numbers(tmp_path):
    path = tmp_path / "b.csv"
    path.write_text(BIMANUAL.replace("p1,2,", "\n\np1,2,").replace("p2,2,0,1,1,1", "p2,2,0,1,x,1"))
    err = refused(path, read_bimanual_csv)
    assert err.row == 8 and err.field == "reward_left", str(err)
    assert "line 8" in str(err) and "'x'" in str(err)


# ------------------------------------------------------------------ no rows, no bytes
@pytest.mark.parametrize(
    "reader,text,kw",
    [
        (read_bandit_csv, "id,arm,win\n", {"columns": BANDIT_COLUMNS}),
        (read_bandit_csv, "id,arm,win", {"columns": BANDIT_COLUMNS}),
        (read_bimanual_csv, "subject,trial,choice_left,choice_right,reward\n", {}),
        (read_bimanual_csv, "subject,trial,choice_left,choice_right,reward\n\n\n", {}),
    ],
)
def test_header_without_rows_is_refused_with_a_reason(tmp_path, reader, text, kw):
    path = tmp_path / "h.csv"
    path.write_text(text)
    err = refused(path, reader, **kw)
    assert "no data rows" in str(err) and err.row == 1


def test_canonical_csv_with_header_and_no_rows_is_refused(tmp_path, canonical):
    path = tmp_path / "h.csv"
    path.write_bytes(b"\n".join(canonical.split(b"\n")[:3]) + b"\n")
    err = refused(path)
    assert "no data rows" in str(err) and err.row == 3


@pytest.mark.parametrize("reader", [read_bandit_csv, read_bimanual_csv, read_csv_log, read_log])
@pytest.mark.parametrize("content", [b"", b"\n\n", BOM, b"  \r\n"])
def test_empty_files_are_refused(tmp_path, reader, content):
    path = tmp_path / "empty.csv"
    path.write_bytes(content)
    err = refused(path, reader)
    assert "empty" in str(err)


def test_canonical_csv_with_metadata_and_no_header(tmp_path, canonical):
    path = tmp_path / "m.csv"
    path.write_bytes(b"\n".join(canonical.split(b"\n")[:2]) + b"\n")
    err = refused(path)
    assert err.row == 3 and "header" in str(err)


# ------------------------------------------------------------------ ragged rows, own line numbers
def _lines(data: bytes) -> list[bytes]:
    return data.split(b"\n")


@pytest.mark.parametrize("file_line", [4, 50, 101])
@pytest.mark.parametrize("change", ["extra", "missing"])
def test_ragged_canonical_row_names_the_file_line(tmp_path, canonical, file_line, change):
    lines = _lines(canonical)
    row = lines[file_line - 1]
    lines[file_line - 1] = row + b",7" if change == "extra" else row.rsplit(b",", 1)[0]
    path = tmp_path / "r.csv"
    path.write_bytes(b"\n".join(lines))
    err = refused(path)
    assert err.row == file_line, str(err)
    assert f"line {file_line}:" in str(err)
    assert ("more" if change == "extra" else "fewer") in str(err)


def test_ragged_row_after_a_cell_spanning_lines(tmp_path):
    text = 'id,arm,win,note\na,L,1,"two\nlines"\na,R,0,x\na,L,1,y,z\n'
    path = tmp_path / "q.csv"
    path.write_text(text)
    err = refused(path, read_bandit_csv, columns=BANDIT_COLUMNS)
    assert err.row == 5, str(err)


def test_validation_errors_name_file_lines_after_blank_lines(tmp_path, canonical):
    lines = _lines(canonical)
    header = lines[2].decode().split(",")
    cells = lines[9].decode().split(",")
    cells[header.index("episode")] = "x"
    lines[9] = ",".join(cells).encode()
    path = tmp_path / "v.csv"
    path.write_bytes(b"\n".join(lines[:5] + [b"", b""] + lines[5:]))
    err = refused(path)
    assert err.row == 12 and err.field == "episode", str(err)


def test_unterminated_quote_names_a_line(tmp_path):
    path = tmp_path / "u.csv"
    path.write_text('id,arm,win\na,L,1\na,"R,0\n')
    err = refused(path, read_bandit_csv, columns=BANDIT_COLUMNS)
    assert err.row is not None and "line" in str(err)


# ------------------------------------------------------------------ header names
@pytest.mark.parametrize(
    "header,word",
    [("id,arm,win,arm", "more than once"), ("id,arm,,win", "no name"), ("id, arm,arm", "once")],
)
def test_duplicated_or_empty_column_names_are_refused(tmp_path, header, word):
    n = len(header.split(","))
    path = tmp_path / "d.csv"
    path.write_text(header + "\n" + ",".join(["1"] * n) + "\n")
    err = refused(path, read_bandit_csv, columns=BANDIT_COLUMNS)
    assert word in str(err) and err.row == 1


def test_duplicated_canonical_column_is_refused_not_renamed(tmp_path, canonical):
    lines = _lines(canonical)
    lines[2] = lines[2].replace(b"episode", b"step", 1)
    path = tmp_path / "d.csv"
    path.write_bytes(b"\n".join(lines))
    err = refused(path)
    assert err.row == 3 and err.field == "step" and "more than once" in str(err)


def test_bandit_csv_by_name_through_read_log(tmp_path):
    path = tmp_path / "b.csv"
    path.write_text("subject,choice,reward\na,0,1\na,1,0\n")
    log = read_log(path, format="bandit-csv")
    assert log.meta.task == "bandit" and len(log) == 2


# ------------------------------------------------------------------ metadata of the wrong type
@pytest.mark.parametrize(
    "change,field",
    [
        ({"modules": [{"name": "left", "n_states": 1.5, "n_actions": 2},
                      {"name": "right", "n_states": 1, "n_actions": 2}]}, "modules"),
        ({"modules": [{"name": "left", "n_states": True, "n_actions": 2},
                      {"name": "right", "n_states": 1, "n_actions": 2}]}, "modules"),
        ({"modules": [{"name": 3, "n_states": 1, "n_actions": 2},
                      {"name": "right", "n_states": 1, "n_actions": 2}]}, "modules"),
        ({"task": 3}, "task"),
        ({"task": ""}, "task"),
        ({"notes": "one note"}, "notes"),
        ({"notes": [1]}, "notes"),
        ({"schema_version": 0}, "schema_version"),
        ({"schema_version": True}, "schema_version"),
        ({"schema_version": 99}, "schema_version"),
        ({"source": 5}, "source"),
    ],
)
def test_metadata_of_the_wrong_type_is_refused(tmp_path, canonical, change, field):
    import json

    lines = _lines(canonical)
    meta = json.loads(lines[1][2:])
    meta.update(change)
    lines[1] = b"# " + json.dumps(meta).encode()
    path = tmp_path / "meta.csv"
    path.write_bytes(b"\n".join(lines))
    err = refused(path)
    assert err.row == 2 and err.field == field, str(err)


@pytest.mark.parametrize("value", ["1e30", "-1e30", "99999999999999999999"])
def test_huge_integers_are_refused_not_wrapped(tmp_path, canonical, value):
    lines = _lines(canonical)
    header = lines[2].decode().split(",")
    cells = lines[5].decode().split(",")
    cells[header.index("step")] = value
    lines[5] = ",".join(cells).encode()
    path = tmp_path / "huge.csv"
    path.write_bytes(b"\n".join(lines))
    err = refused(path)
    assert err.row == 6 and err.field == "step" and value in str(err), str(err)
