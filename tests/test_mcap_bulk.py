"""The bulk MCAP reader (modfit/formats/mcap_bulk.py) gives what the checked reader gives.

A log's ``/steps`` messages are written with odd field values (missing, of the wrong JSON type,
null, NaN, big integers, booleans, extra fields, raw text pyarrow and Python read differently),
out of order, or cut short, and the file is read both ways. Wherever the bulk reader returns a
log, the checked reader (message by message, ``json.loads`` each) must return the same steps
and types; and ``read_mcap_log`` must give what the checked reader gives, log or refusal, word
for word.
"""

from __future__ import annotations

import functools
import json
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from mcap.writer import CompressionType, Writer

import modfit
import modfit.formats.mcap_bulk as mcap_bulk
import modfit.formats.mcap_log as mcap_log
from modfit.formats import BehaviourLog

pytest.importorskip("pyarrow")


@pytest.fixture(autouse=True, scope="module")
def bulk_for_small_files():
    """read_mcap_log reads these small files in bulk too (it does from BULK_MIN_BYTES on)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(mcap_log, "BULK_MIN_BYTES", 0)
        yield

ODD_VALUES = [None, float("nan"), float("inf"), -0.0, 0, -1, 1, 2, 1.0, 1.5, True, False, "1", "x",
              "", "\u00e9t\u00e9", "a\nb", "2020-01-01", 2**53 + 1, 2**62, 2**63, 2**64, -(2**63),
              1e300, 2.5e-320, [1], {"a": 1}]
# payload text that Python's json and pyarrow's reader may take differently
ODD_TEXT = [b"", b"{}", b"[]", b"5", b'{"a":1}{"b":2}', b" ", b"-0", b"1e400", b"NaN", b"-NaN",
            b"Infinity", b"-Infinity", b"Inf", b"01", b"1.", b"\xff", b"\xed\xa0\x80"]


@functools.cache
def seeds() -> tuple[BehaviourLog, ...]:
    bandit = modfit.simulate_log("bandit", "bandit", n_subjects=2, n_episodes=2, seed=5)
    steps = bandit.steps[bandit.steps["step"] < 5].reset_index(drop=True)
    steps["info_count"] = np.arange(len(steps))
    steps["info_p"] = np.linspace(0.1, 0.9, len(steps))
    steps["info_tag"] = np.where(steps["step"] % 2 == 0, "a", "b")
    bimanual = modfit.simulate_log("bimanual", "bimanual-credit", n_subjects=2, seed=3,
                                   progress=False)
    short = bimanual.steps[bimanual.steps["step"] < 6].reset_index(drop=True)
    return BehaviourLog(steps, bandit.meta), BehaviourLog(short, bimanual.meta)


def records(log: BehaviourLog) -> list[dict]:
    """The log's steps as the writer's JSON objects (empty cells left out)."""
    frame = log.steps.astype(object)
    out = []
    for row in frame.itertuples(index=False):
        out.append({c: (v.item() if isinstance(v, np.generic) else v)
                    for c, v in zip(frame.columns, row, strict=True) if not pd.isna(v)})
    return out


def write_raw(path: Path, log: BehaviourLog, payloads: list[bytes], *, chunk_size: int = 700,
              columns: list | None = None) -> None:
    """An MCAP log as write_mcap_log writes it, with these ``/steps`` payloads."""
    meta = {k: json.dumps(v) for k, v in log.meta.to_json_dict().items()}
    meta["columns"] = json.dumps(list(log.steps.columns) if columns is None else columns)
    meta["n_steps"] = json.dumps(len(payloads))
    with open(path, "wb") as f:
        writer = Writer(f, chunk_size=chunk_size, compression=CompressionType.ZSTD,
                        enable_data_crcs=True)
        writer.start(profile="modfit", library="test")
        writer.add_metadata("modfit", meta)
        schema = writer.register_schema("modfit.Step", "jsonschema", b"{}")
        steps = writer.register_channel("/steps", "json", schema)
        episodes = writer.register_channel("/episodes", "json", schema)
        for i, data in enumerate(payloads):
            if i % 5 == 0:
                writer.add_message(episodes, i, b'{"first_step":%d}' % i, i)
            writer.add_message(steps, i, data, i, sequence=i)
        writer.finish()


def outcome(read, path):
    try:
        return "ok", read(path)
    except Exception as exc:  # noqa: BLE001 - whatever the checked reader raises, the same
        return type(exc).__name__, str(exc)


def same_log(a: BehaviourLog, b: BehaviourLog) -> None:
    pd.testing.assert_frame_equal(a.steps, b.steps, check_exact=True)
    assert list(a.steps.dtypes) == list(b.steps.dtypes)
    assert a.meta == b.meta
    for name in a.column_names:  # -0.0 and 0.0 are equal to pandas, not to a file
        x, y = a._cols()[name], b._cols()[name]
        if getattr(x, "dtype", None) is not None and x.dtype.kind == "f":
            assert np.array_equal(np.signbit(x), np.signbit(y)), name


def check(path: Path, *, allow_truncated: bool = False) -> bool:
    """Both readers agree on ``path``; True if the bulk reader read it."""
    bulk = mcap_log._read_bulk(str(path)) if not allow_truncated else None
    checked = outcome(lambda p: mcap_log._read_checked(str(p), allow_truncated), path)
    if bulk is not None:
        assert checked[0] == "ok", checked
        same_log(bulk, checked[1])
    public = outcome(lambda p: mcap_log.read_mcap_log(p, allow_truncated=allow_truncated), path)
    assert public[0] == checked[0], (public, checked)
    if public[0] == "ok":
        same_log(public[1], checked[1])
    else:
        assert public[1] == checked[1]
    return bulk is not None


def dumps(record: dict) -> bytes:
    return json.dumps(record, separators=(",", ":"), ensure_ascii=False).encode()


EDIT = st.one_of(
    st.tuples(st.just("set"), st.integers(0, 10**6), st.integers(0, 10**6),
              st.sampled_from(range(len(ODD_VALUES)))),
    st.tuples(st.just("drop"), st.integers(0, 10**6), st.integers(0, 10**6), st.just(0)),
    st.tuples(st.just("extra"), st.integers(0, 10**6), st.sampled_from(["info_new", "bogus"]),
              st.sampled_from(range(len(ODD_VALUES)))),
    st.tuples(st.just("text"), st.integers(0, 10**6), st.integers(0, 10**6),
              st.sampled_from(range(len(ODD_TEXT)))),
    st.tuples(st.just("swap"), st.integers(0, 10**6), st.integers(0, 10**6), st.just(0)),
)
FUZZ = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FUZZ
@given(seed=st.integers(0, 1), edits=st.lists(EDIT, max_size=2),
       batch=st.sampled_from([300, 4 << 20]), cut=st.sampled_from([None, 0.5, 0.9]))
def test_odd_steps_read_the_same_as_the_checked_reader_reads_them(seed, edits, batch, cut):
    log = seeds()[seed]
    rows = records(log)
    texts: dict[int, bytes] = {}
    for what, r, c, v in edits:
        i = r % len(rows)
        keys = list(rows[i])
        if what == "set":
            rows[i][keys[c % len(keys)]] = ODD_VALUES[v]
        elif what == "drop":
            del rows[i][keys[c % len(keys)]]
        elif what == "extra":
            rows[i][c] = ODD_VALUES[v]
        elif what == "text":  # a raw value in place of a field's, or of the whole message
            key = keys[c % len(keys)]
            raw = ODD_TEXT[v]
            texts[i] = raw if c % 3 == 0 else dumps(rows[i]).replace(
                dumps({key: rows[i][key]})[1:-1], b'"' + key.encode() + b'":' + raw, 1)
        else:
            j = c % len(rows)
            rows[i], rows[j] = rows[j], rows[i]
    payloads = [texts.get(i, dumps(row)) for i, row in enumerate(rows)]
    with tempfile.TemporaryDirectory() as d, pytest.MonkeyPatch.context() as mp:
        mp.setattr(mcap_bulk, "BATCH_BYTES", batch)
        path = Path(d) / "log.mcap"
        write_raw(path, log, payloads)
        event("read in bulk" if check(path) else "read by the checked reader")
        if cut is not None:  # truncation is handled as before
            data = path.read_bytes()
            path.write_bytes(data[: int(len(data) * cut)])
            assert not check(path)
            check(path, allow_truncated=True)


@pytest.mark.parametrize("seed", [0, 1])
def test_plain_logs_are_read_in_bulk_in_batches(tmp_path, monkeypatch, seed):
    log = seeds()[seed]
    path = tmp_path / "log.mcap"
    modfit.write_log(log, path)
    for batch in (300, 4 << 20):  # many batches, one batch
        monkeypatch.setattr(mcap_bulk, "BATCH_BYTES", batch)
        assert check(path)
        assert mcap_log._read_bulk(str(path)).equals(log)


@pytest.mark.parametrize("field,value,bulk", [
    ("info_p", float("nan"), True),         # NaN is a number to both readers
    ("info_p", 7, True),                    # an integer among floats: floats
    ("info_p", 2**62, False),               # past 2**53 (a float would round it): checked
    ("info_count", 2**63, False),           # past int64: Python's int, pyarrow's double
    ("info_tag", "\u00e9t\u00e9", True),    # UTF-8 text
    ("info_tag", "2020-01-01", True),       # text that pyarrow would read as a date
    ("info_tag", True, False),              # text mixed with a boolean
    ("reward", -0.0, False),                # pyarrow reads -0 as -0.0, Python as 0: checked
    ("reward", 1, True),                    # an integer reward
    ("info_new", 3, False),                 # a field the metadata's column list lacks
    ("action", 1.0, False),                 # refused: an integer expected
    ("subject", None, False),               # refused: null
    ("reward", "1.0", False),               # refused: a number expected
])
def test_odd_fields_read_the_same_in_bulk_or_not(tmp_path, monkeypatch, field, value, bulk):
    log = seeds()[0]
    rows = records(log)
    rows[3][field] = value
    path = tmp_path / "log.mcap"
    write_raw(path, log, [dumps(r) for r in rows])
    monkeypatch.setattr(mcap_bulk, "BATCH_BYTES", 300)
    assert check(path) is bulk


def test_a_boolean_info_column_is_read_in_bulk(tmp_path):
    log = seeds()[0]
    rows = records(log)
    for i, r in enumerate(rows):
        r["info_flag"] = i % 2 == 0
    path = tmp_path / "log.mcap"
    write_raw(path, log, [dumps(r) for r in rows], columns=[*log.steps.columns, "info_flag"])
    assert check(path)
    assert mcap_log.read_mcap_log(path).steps["info_flag"].tolist() == [
        i % 2 == 0 for i in range(len(rows))]


def test_a_payload_that_is_two_objects_is_not_read_in_bulk(tmp_path):
    log = seeds()[0]
    payloads = [dumps(r) for r in records(log)]
    payloads[2] = payloads[2] + b" " + payloads[3]  # one message, two objects
    payloads[3] = b"{}"
    path = tmp_path / "log.mcap"
    write_raw(path, log, payloads)
    assert not check(path)
    with pytest.raises(modfit.errors.LogFormatError, match="/steps message 2: not JSON"):
        mcap_log.read_mcap_log(path)


@pytest.mark.parametrize("raw", ODD_TEXT)
@pytest.mark.parametrize("where", ["info_p", "reward", "message"])
def test_raw_text_python_and_pyarrow_may_read_differently(tmp_path, raw, where):
    log = seeds()[0]
    payloads = [dumps(r) for r in records(log)]
    row = records(log)[4]
    payloads[4] = raw if where == "message" else dumps(row).replace(
        dumps({where: row[where]})[1:-1], b'"' + where.encode() + b'":' + raw, 1)
    path = tmp_path / "log.mcap"
    write_raw(path, log, payloads)
    check(path)


def test_infinite_info_values_are_read_in_bulk(tmp_path):
    log = seeds()[0]
    rows = records(log)
    rows[2]["info_p"], rows[5]["info_p"] = float("inf"), float("-inf")
    path = tmp_path / "log.mcap"
    write_raw(path, log, [dumps(r) for r in rows])
    assert check(path)


@functools.cache
def index_ranges() -> tuple[bytes, tuple[tuple[int, int], ...]]:
    """A written log's bytes and the byte ranges of its message index records."""
    from mcap.records import MessageIndex
    from mcap.stream_reader import StreamReader

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "log.mcap"
        modfit.write_log(seeds()[1], path)
        data = path.read_bytes()
        ranges, start = [], 8
        with open(path, "rb") as f:
            for record in StreamReader(f, emit_chunks=True).records:
                if isinstance(record, MessageIndex):
                    ranges.append((start, f.tell()))
                start = f.tell()
    return data, tuple(ranges)


@settings(FUZZ, max_examples=60)
@given(which=st.integers(0, 10**6), at=st.integers(0, 10**6), byte=st.integers(0, 255),
       cut=st.booleans())
def test_damaged_message_indexes_are_refused_the_same_with_their_entries_unparsed(
        which, at, byte, cut):
    import modfit.formats.mcap_scan as mcap_scan

    data, ranges = index_ranges()
    start, stop = ranges[which % len(ranges)]
    pos = start + at % (stop - start)
    raw = data[:pos] if cut else data[:pos] + bytes([byte]) + data[pos + 1:]
    with tempfile.TemporaryDirectory() as d, pytest.MonkeyPatch.context() as mp:
        path = Path(d) / "log.mcap"
        path.write_bytes(raw)
        for truncated in (False, True):
            read = functools.partial(mcap_log.read_mcap_log, allow_truncated=truncated)
            skipped = outcome(read, path)
            mp.setattr(mcap_scan, "_IndexSkippingReader", mcap_scan.StreamReader)
            parsed = outcome(read, path)
            mp.undo()
            assert skipped[0] == parsed[0], (skipped, parsed)
            if skipped[0] == "ok":
                same_log(skipped[1], parsed[1])
            else:
                assert skipped[1] == parsed[1]


def test_without_pyarrow_every_log_is_read_the_checked_way(tmp_path, monkeypatch):
    import modfit.formats.json_columns as json_columns

    log = seeds()[1]
    path = tmp_path / "log.mcap"
    modfit.write_log(log, path)
    assert mcap_log._read_bulk(str(path)) is not None
    monkeypatch.setattr(json_columns, "arrow_json", lambda: None)
    assert mcap_log._read_bulk(str(path)) is None
    assert mcap_log.read_mcap_log(path).equals(log)


def test_a_small_file_is_read_the_checked_way(tmp_path, monkeypatch):
    log = seeds()[0]
    path = tmp_path / "log.mcap"
    modfit.write_log(log, path)
    monkeypatch.setattr(mcap_log, "BULK_MIN_BYTES", path.stat().st_size + 1)
    monkeypatch.setattr(mcap_log, "_read_bulk", lambda p: pytest.fail("read in bulk"))
    assert mcap_log.read_mcap_log(path).equals(log)
