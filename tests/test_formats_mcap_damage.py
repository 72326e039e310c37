"""A damaged MCAP file is called corrupted (with its chunk or offset), a cut one truncated."""

from __future__ import annotations

import re

import pytest
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

import modfit
from modfit.errors import LogFormatError
from modfit.formats import write_log
from modfit.formats.mcap_log import read_mcap_log


@pytest.fixture(scope="module")
def mcap(tmp_path_factory):
    """Bytes of a simulated bandit log and the byte ranges of its chunk records."""
    path = tmp_path_factory.mktemp("m") / "log.mcap"
    write_log(modfit.simulate_log("bandit", "bandit", n_subjects=3, seed=2), path)
    chunks = []
    with open(path, "rb") as f:
        start = 8
        for record in StreamReader(f, emit_chunks=True).records:
            if isinstance(record, Chunk):
                chunks.append((start, f.tell()))
            start = f.tell()
    return path.read_bytes(), chunks


def flipped(data: bytes, at: int, bit: int = 3) -> bytes:
    b = bytearray(data)
    b[at] ^= 1 << bit
    return bytes(b)


def refusal(path, **kw) -> str:
    with pytest.raises(LogFormatError) as info:
        read_mcap_log(path, **kw)
    text = str(info.value)
    assert str(path) in text and "\n" not in text
    return text


@pytest.mark.parametrize("which", [0, 1, -1])
def test_bit_flip_inside_a_chunk_is_corruption_named_by_chunk_and_offset(tmp_path, mcap, which):
    data, chunks = mcap
    assert len(chunks) >= 3
    start, stop = chunks[which]
    path = tmp_path / "flip.mcap"
    path.write_bytes(flipped(data, (start + stop) // 2))
    for kw in ({}, {"allow_truncated": True}):
        text = refusal(path, **kw)
        assert "corrupted" in text and "truncated" not in text
        assert "--allow-truncated" not in text
        number = which % len(chunks)
        assert f"chunk {number}, byte offset {start}" in text, text
        assert "CRC mismatch" in text or "Zstd" in text, text


def test_flip_outside_the_chunks_is_corruption_too(tmp_path, mcap):
    data, chunks = mcap
    path = tmp_path / "flip.mcap"
    for at in (chunks[0][0] - 20, len(data) - 40):  # the metadata record; the summary
        path.write_bytes(flipped(data, at))
        text = refusal(path)
        assert "corrupted" in text and "--allow-truncated" not in text
        assert re.search(r"byte offset \d+", text)


@pytest.mark.parametrize("keep", [0.3, 0.7, 0.99])
def test_a_file_that_ends_early_is_truncation_and_offers_allow_truncated(tmp_path, mcap, keep):
    data, _ = mcap
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[: int(len(data) * keep)])
    text = refusal(path)
    assert "truncated" in text and "corrupted" not in text
    assert "--allow-truncated" in text and "ends early" in text
    salvaged = read_mcap_log(path, allow_truncated=True)
    assert any("damaged" in n for n in salvaged.meta.notes)


def test_cut_file_whose_last_bytes_are_flipped_is_still_named_by_its_cut(tmp_path, mcap):
    data, _ = mcap
    path = tmp_path / "cut.mcap"
    path.write_bytes(flipped(data[: len(data) // 2], len(data) // 2 - 3))
    assert "truncated" in refusal(path)


def test_the_intact_file_reads(tmp_path, mcap):
    data, _ = mcap
    path = tmp_path / "ok.mcap"
    path.write_bytes(data)
    assert read_mcap_log(path).equals(modfit.simulate_log("bandit", "bandit", n_subjects=3, seed=2))


@pytest.mark.parametrize(
    "column,value,expected",
    [
        ("reward", "1.0", "a number"),
        ("reward", True, "a number"),
        ("action", 1.0, "an integer"),
        ("episode", True, "an integer"),
        ("subject", 7, "a string"),
        ("info_p0", [1, 2], "a number, a boolean or a string"),
    ],
)
def test_step_fields_of_the_wrong_json_type_are_refused(tmp_path, column, value, expected):
    from modfit.formats import BehaviourLog
    from modfit.formats.mcap_log import write_mcap_log

    log = modfit.simulate_log("bandit", "bandit", n_subjects=1, n_episodes=1, seed=1)
    steps = log.steps.astype(object).copy()
    steps.iat[3, steps.columns.get_loc(column)] = value
    path = tmp_path / "types.mcap"
    write_mcap_log(BehaviourLog(steps, log.meta, validate=False), path, episodes=False)
    with pytest.raises(LogFormatError) as info:
        read_mcap_log(path)
    assert info.value.row == 3 and info.value.field == column
    assert f"expected {expected}" in str(info.value)


def test_boolean_info_fields_round_trip(tmp_path):
    from modfit.formats import BehaviourLog

    log = modfit.simulate_log("bandit", "bandit", n_subjects=1, n_episodes=1, seed=1)
    steps = log.steps.copy()
    steps["info_flag"] = steps["step"] % 2 == 0
    flagged = BehaviourLog(steps, log.meta)
    write_log(flagged, tmp_path / "b.mcap")
    assert read_mcap_log(tmp_path / "b.mcap").steps["info_flag"].tolist() == (
        steps["info_flag"].tolist()
    )
