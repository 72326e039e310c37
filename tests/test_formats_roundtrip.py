"""CSV and MCAP round trips, truncated and foreign MCAP files, atomic writes, detection."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from modfit.agent.spec import ModuleSpec
from modfit.errors import LogFormatError, UserError
from modfit.formats import BehaviourLog, LogMeta, atomic_write, read_log, write_log
from modfit.formats.csv_log import read_csv_log, write_csv_log
from modfit.formats.detect import detect_format
from modfit.formats.mcap_log import read_mcap_log, write_mcap_log

META = LogMeta(
    "gridworld",
    (ModuleSpec("a", 4, 3), ModuleSpec("b", 2, 5)),
    shared_actions=False,
    settings={"size": 5, "names": ["x", "y"], "p": 0.25},
    source="test",
    generator={"model": "m", "variant": "v", "seed": 3, "params": {"alpha": 0.1}},
    subjects={"s0": {"params": {"alpha": 0.1}}},
    notes=("one", "two"),
)

finite = st.floats(allow_nan=False, allow_infinity=False)
texts = st.text(st.characters(codec="utf-8", exclude_categories=("Cs", "Cc")), min_size=1)


@st.composite
def logs(draw) -> BehaviourLog:
    n = draw(st.integers(1, 30))
    n_sub = draw(st.integers(1, min(3, n)))
    subj = np.sort(np.arange(n) % n_sub)
    ep_len = draw(st.integers(1, 5))
    episode = np.zeros(n, dtype=np.int64)
    step = np.zeros(n, dtype=np.int64)
    for s in range(n_sub):
        idx = np.flatnonzero(subj == s)
        episode[idx] = np.arange(len(idx)) // ep_len
        step[idx] = np.arange(len(idx)) % ep_len
    starts = np.r_[True, (subj[1:] != subj[:-1]) | (episode[1:] != episode[:-1])]
    eid = np.cumsum(starts) - 1
    n_ep = int(eid[-1]) + 1
    sets = draw(st.lists(st.sampled_from(["a", "b", "a|b"]), min_size=n_ep, max_size=n_ep))
    active = np.array(sets, dtype=object)[eid]
    is_a = np.array(["a" in x for x in active])
    is_b = np.array(["b" in x for x in active])
    ints = st.integers(0, 1)
    df = pd.DataFrame(
        {
            "subject": np.array(["s0", "s 1", 'q"u,o'], dtype=object)[subj],
            "episode": episode,
            "step": step,
            "condition": np.array(["c", "d,e"], dtype=object)[eid % 2],
            "active": active,
            "action_a": pd.array(
                [draw(st.integers(0, 2)) if x else None for x in is_a], dtype="Int64"
            ),
            "action_b": pd.array(
                [draw(st.integers(0, 4)) if x else None for x in is_b], dtype="Int64"
            ),
            "state_a": pd.array([draw(st.integers(0, 3)) if x else None for x in is_a], "Int64"),
            "state_b": pd.array([draw(ints) if x else None for x in is_b], dtype="Int64"),
            "reward": draw(st.lists(finite, min_size=n, max_size=n)),
            "reward_a": draw(st.lists(st.one_of(finite, st.just(np.nan)), min_size=n, max_size=n)),
            "info_x": draw(st.lists(st.floats(allow_nan=False), min_size=n, max_size=n)),
            "info_k": draw(st.lists(st.integers(-(2**53), 2**53), min_size=n, max_size=n)),
            "info_name": pd.Series(
                draw(
                    st.lists(
                        texts.filter(lambda t: t.strip() == t and not _numeric(t)),
                        min_size=n,
                        max_size=n,
                    )
                ),
                dtype=object,
            ),
        }
    )
    if n >= 2:  # integers with an empty cell and a full one: nullable Int64 both ways
        gap = draw(st.lists(st.one_of(st.none(), st.integers(-(2**40), 2**40)),
                            min_size=n, max_size=n))
        df["info_gap"] = pd.array([draw(st.integers(-5, 5)), *gap[1:-1], None], dtype="Int64")
    return BehaviourLog(df, META)


def _numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


HYP = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@HYP
@given(logs())
def test_csv_round_trip(tmp_path_factory, log):
    path = tmp_path_factory.mktemp("rt") / "log.csv"
    write_csv_log(log, path)
    back = read_csv_log(path)
    assert back.meta == log.meta
    pd.testing.assert_frame_equal(back.steps, log.steps)
    assert back.equals(log)


@HYP
@given(logs())
def test_csv_mcap_csv_round_trip(tmp_path_factory, log):
    d = tmp_path_factory.mktemp("rt")
    write_csv_log(log, d / "a.csv")
    first = read_csv_log(d / "a.csv")
    write_mcap_log(first, d / "b.mcap")
    mid = read_mcap_log(d / "b.mcap")
    pd.testing.assert_frame_equal(mid.steps, first.steps)
    assert mid.meta == first.meta
    write_csv_log(mid, d / "c.csv")
    assert (d / "a.csv").read_bytes() == (d / "c.csv").read_bytes()


def small_log(n_steps: int = 3000) -> BehaviourLog:
    rng = np.random.default_rng(0)
    ep = np.arange(n_steps) // 10
    meta = LogMeta("bandit", (ModuleSpec("arm", 1, 4),), shared_actions=True)
    df = pd.DataFrame(
        {
            "subject": np.where(np.arange(n_steps) < n_steps // 2, "p1", "p2"),
            "episode": ep,
            "step": np.arange(n_steps) % 10,
            "active": "arm",
            "action": rng.integers(0, 4, n_steps),
            "state_arm": 0,
            "reward": rng.random(n_steps),
            "reward_arm": np.nan,
            "info_logp": np.log(rng.random(n_steps)),
        }
    )
    return BehaviourLog(df, meta)


@pytest.fixture(scope="module")
def mcap_bytes(tmp_path_factory):
    path = tmp_path_factory.mktemp("m") / "log.mcap"
    write_mcap_log(small_log(), path)
    return path.read_bytes()


def test_mcap_all_empty_column_and_meta_kept(tmp_path, mcap_bytes):
    (tmp_path / "x.mcap").write_bytes(mcap_bytes)
    back = read_mcap_log(tmp_path / "x.mcap")
    assert back.equals(small_log())
    assert "reward_arm" in back.steps.columns


@pytest.mark.parametrize("fraction", [0.0005, 0.01, 0.2, 0.5, 0.9, 0.999])
def test_truncated_mcap(tmp_path, mcap_bytes, fraction):
    cut = max(9, int(len(mcap_bytes) * fraction))
    path = tmp_path / "cut.mcap"
    path.write_bytes(mcap_bytes[:cut])
    with pytest.raises(LogFormatError) as info:
        read_mcap_log(path)
    text = str(info.value)
    assert str(path) in text and "truncated" in text and "expected an MCAP footer" in text
    if "after message" in text:
        good = int(text.split("after message ")[1].split()[0]) + 1
        assert "of 3000" in text
        partial = read_mcap_log(path, allow_truncated=True)
        assert len(partial) == good
        pd.testing.assert_frame_equal(partial.steps, small_log().steps.iloc[:good])
        assert "damaged" in partial.meta.notes[-1]


def test_truncated_at_every_region_never_drops_silently(tmp_path, mcap_bytes):
    path = tmp_path / "cut.mcap"
    for cut in range(8, len(mcap_bytes), max(1, len(mcap_bytes) // 40)):
        path.write_bytes(mcap_bytes[:cut])
        with pytest.raises(LogFormatError, match="truncated"):
            read_mcap_log(path)


def test_not_mcap(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"hello world, not mcap at all")
    with pytest.raises(LogFormatError, match="not an MCAP file") as info:
        read_mcap_log(p)
    assert str(p) in str(info.value)
    p.write_bytes(b"")
    with pytest.raises(LogFormatError, match="not an MCAP file"):
        read_mcap_log(p)


def test_foreign_mcap(tmp_path):
    from mcap.writer import Writer

    p = tmp_path / "other.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        try:
            w.start(profile="ros2")
        finally:
            w.finish()
    with pytest.raises(LogFormatError, match="not a modfit log"):
        read_mcap_log(p)


def test_atomic_write_keeps_old_file(tmp_path):
    p = tmp_path / "out.txt"
    p.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_write(p) as f:
            f.write("new, half written")
            raise RuntimeError("boom")
    assert p.read_text() == "old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out.txt"]
    with atomic_write(p, "wb") as f:
        f.write(b"new")
    assert p.read_bytes() == b"new"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out.txt"]


def test_writer_failure_leaves_old_log(tmp_path, monkeypatch):
    p = tmp_path / "log.csv"
    p.write_text("precious")
    log = small_log(20)
    import modfit.formats.csv_log as csv_log

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(pd.DataFrame, "to_csv", broken)
    with pytest.raises(OSError):
        csv_log.write_csv_log(log, p)
    assert p.read_text() == "precious"


def test_detect_and_top_level(tmp_path):
    log = small_log(40)
    write_log(log, tmp_path / "a.csv")
    write_log(log, tmp_path / "a.mcap")
    assert detect_format(tmp_path / "a.csv") == "csv"
    assert detect_format(tmp_path / "a.mcap") == "mcap"
    assert read_log(tmp_path / "a.csv").equals(log)
    assert read_log(tmp_path / "a.mcap").equals(log)
    (tmp_path / "b.csv").write_text("subject,trial,choice_left,choice_right,reward\ns,1,0,1,1\n")
    assert detect_format(tmp_path / "b.csv") == "bimanual-csv"
    (tmp_path / "c.txt").write_text("what is this\n")
    with pytest.raises(LogFormatError, match="bimanual-csv") as info:
        read_log(tmp_path / "c.txt")
    assert "walkway-vr" in str(info.value) and "mcap" in str(info.value)
    with pytest.raises(UserError, match="extension"):
        write_log(log, tmp_path / "a.json")
    with pytest.raises(LogFormatError, match="no such file"):
        read_log(tmp_path / "missing.csv")
    with pytest.raises(UserError, match="unknown log format"):
        read_log(tmp_path / "a.csv", format="xml")
    (tmp_path / "vr").mkdir()
    (tmp_path / "vr" / "t1.data").write_text("")
    assert detect_format(tmp_path / "vr") == "walkway-vr"


def test_convert_salvages_a_cut_mcap_only_when_asked(tmp_path, capsys):
    from modfit.cli.main import main
    from modfit.simulation import simulate_log

    full = tmp_path / "full.mcap"
    write_log(simulate_log("bandit", "bandit", n_subjects=2, seed=3), full)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full.read_bytes()[: full.stat().st_size * 2 // 3])
    assert main(["convert", str(cut), str(tmp_path / "a.csv")]) == 2
    assert "--allow-truncated" in capsys.readouterr().err
    assert main(["convert", str(cut), str(tmp_path / "b.csv"), "--allow-truncated"]) == 0
    salvaged = read_log(tmp_path / "b.csv")
    assert 0 < len(salvaged) < 800
    assert any("damaged" in note for note in salvaged.meta.notes)
