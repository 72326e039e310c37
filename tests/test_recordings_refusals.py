"""Bad recordings and maps are refused, naming the file, topic, message index or field path,
and nothing is written (issue 24, item 1); a choice task's recording gives a bandit log."""

from __future__ import annotations

import json
import sys

import pytest
import recording_writers as rw

from modfit.cli.main import main
from modfit.errors import LogFormatError, UserError
from modfit.formats.recording_log import read_recording
from modfit.formats.recording_map import read_map

MAP = """
kind = "walkway"
[frame]
up = "y"
handedness = "left"
[walker]
topic = "/walker"
time = "t"
position = "head"
{heading}
forward = "z"
[targets]
topic = "/scene"
items = "targets"
position = "pos"
[path]
topic = "/scene"
points = "path.points"
[labels]
subject = "s1"
trial = 1
condition = "targ"
"""
YAW = 'yaw = "yaw"'


def walker(k, **over):
    msg = {"t": 0.1 * k, "head": {"x": 0.1 * k, "y": 1.7, "z": 0.0}, "yaw": 90.0,
           "q": {"x": 0.0, "y": 0.7071067811865476, "z": 0.0, "w": 0.7071067811865476}}
    msg.update(over)
    return msg


SCENE = {"targets": [{"pos": [1.0, 0.5, 0.2]}],
         "path": {"points": [{"x": 0.0, "y": 0.0, "z": 0.0}, {"x": 2.0, "y": 0.0, "z": 0.0}]}}


def record(path, walkers=None, scene=SCENE, encoding="json", n=8):
    """A small JSON recording (chunks of 4 KiB): a scene, then ``n`` walker messages along
    +x."""
    walkers = [walker(k) for k in range(n)] if walkers is None else walkers
    with open(path, "wb") as f:
        j = rw._Json(f, {"/walker": rw.WALKER_SCHEMA, "/scene": rw.SCENE_SCHEMA},
                     chunk_size=4096)
        if encoding != "json":
            sid = j.w.register_schema("lab.Walker", "jsonschema", b"{}")
            j.ch["/walker"] = j.w.register_channel("/walker", encoding, sid)
        j.add("/scene", scene, 0)
        for k, m in enumerate(walkers):
            j.add("/walker", m, k * 100_000_000)
        j.w.finish()
    return path


def write_map(tmp_path, text=MAP, heading=YAW):
    p = tmp_path / "map.toml"
    p.write_text(text.replace("{heading}", heading))
    return p


def test_a_small_recording_reads(tmp_path):
    log = read_recording(record(tmp_path / "r.mcap"), write_map(tmp_path))
    assert len(log) == 7 and log.subjects == ["s1"]
    assert log.steps["info_x"].iloc[3] == pytest.approx(0.3)
    assert log.steps["info_heading"].iloc[0] == pytest.approx(0.0)  # yaw 90 about y faces +x


@pytest.mark.parametrize("change, message", [
    (("/walker", "/pose"), r"r.mcap, field 'walker.topic': the map's walker.topic '/pose' is "
     r"not in the recording \(its topics: /scene, /walker\)"),
    (('position = "head"', 'position = "head.positon"'),
     r"topic '/walker' message 0, field 'head.positon': no field 'positon' in 'head' "
     r"\(the fields there: x, y, z\)"),
    (('points = "path.points"', 'points = "path.point"'),
     r"topic '/scene' message 0, field 'path.point': no field 'point' in 'path'"),
])
def test_map_naming_what_is_not_there(tmp_path, change, message):
    rec = record(tmp_path / "r.mcap")
    with pytest.raises(LogFormatError, match=message):
        read_recording(rec, write_map(tmp_path, MAP.replace(*change)))


@pytest.mark.parametrize("walkers, message", [
    ([walker(k, yaw="north" if k == 3 else 90.0) for k in range(8)],
     r"topic '/walker' message 3, field 'yaw': yaw: expected a number, found \"north\""),
    ([walker(k, head={"x": True, "y": 0, "z": 0}) for k in range(8)],
     r"topic '/walker' message 0, field 'head': x: expected a number, found true"),
    ([walker(k, t=0.7 if k == 4 else 0.1 * k) for k in range(8)],
     r"topic '/walker' message 5, field 't': the clock goes backwards: 0.500000000 s after "
     r"0.700000000 s at message 4"),
    ([walker(k, t=0.1 if k == 2 else 0.1 * k) for k in range(8)],
     r"topic '/walker' message 2, field 't': the clock does not advance"),
    ([], r"no walker messages on topic '/walker'"),
])
def test_bad_walker_messages(tmp_path, walkers, message):
    rec = record(tmp_path / "r.mcap", walkers)
    with pytest.raises(LogFormatError, match=message):
        read_recording(rec, write_map(tmp_path))


def test_a_quaternion_of_zero_length(tmp_path):
    zero = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 0.0}
    rec = record(tmp_path / "r.mcap", [walker(k, q=zero if k == 2 else walker(k)["q"])
                                       for k in range(8)])
    m = write_map(tmp_path, heading='orientation = "q"')
    with pytest.raises(LogFormatError, match=r"topic '/walker' message 2, field 'q': a "
                       r"quaternion of zero length"):
        read_recording(rec, m)
    ok = record(tmp_path / "ok.mcap")  # the same rotation as yaw 90 about y
    assert read_recording(ok, m).steps["info_heading"].iloc[0] == pytest.approx(0.0)


def test_an_encoding_without_a_decoder(tmp_path):
    rec = record(tmp_path / "r.mcap", encoding="flatbuffer")
    with pytest.raises(LogFormatError, match=r"topic '/walker': message encoding 'flatbuffer' "
                       r"has no decoder in modfit"):
        read_recording(rec, write_map(tmp_path))


def _ros2(path, schema_text):
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        sid = w.register_schema("geometry_msgs/msg/PoseStamped", "ros2msg", schema_text.encode())
        ch = w.register_channel("/walker", "cdr", sid)
        w.add_message(ch, 0, b"\x00\x01\x00\x00", 0)
        w.finish()
    return path


def test_a_decoder_not_installed_names_the_extra(tmp_path, monkeypatch):
    rec = _ros2(tmp_path / "r.mcap", rw.POSE_STAMPED)
    monkeypatch.setitem(sys.modules, "mcap_ros2.decoder", None)
    monkeypatch.setitem(sys.modules, "mcap_ros2", None)
    with pytest.raises(UserError, match=r"topic '/walker' is ROS 2 \('cdr' messages\), whose "
                       r"decoder \(mcap-ros2-support\) is not installed: pip install "
                       r"\"modfit\[recordings\]\""):
        read_recording(rec, write_map(tmp_path))


def test_a_schema_that_does_not_parse(tmp_path):
    pytest.importorskip("mcap_ros2", reason="needs modfit[recordings]")
    rec = _ros2(tmp_path / "r.mcap", "this is ! not a message definition")
    with pytest.raises(LogFormatError, match=r"topic '/walker': its schema "
                       r"'geometry_msgs/msg/PoseStamped' does not parse"):
        read_recording(rec, write_map(tmp_path))


def test_a_recording_cut_short(tmp_path, capsys):
    rec = record(tmp_path / "r.mcap", n=400)
    data = rec.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    m = write_map(tmp_path)
    with pytest.raises(LogFormatError, match=r"cut.mcap: truncated: the file ends early.*"
                       r"--allow-truncated"):
        read_recording(cut, m)
    log = read_recording(cut, m, allow_truncated=True)
    assert 1 < len(log) < 399
    assert any("truncated" in n for n in log.meta.notes)
    out = tmp_path / "out.csv"
    assert main(["convert", str(cut), "--map", str(m), str(out)]) == 2
    assert not out.exists()
    assert main(["convert", str(cut), "--map", str(m), "--allow-truncated", str(out)]) == 0
    assert "truncated" in capsys.readouterr().err
    from mcap.reader import make_reader

    with open(rec, "rb") as f:
        chunk = make_reader(f).get_summary().chunk_indexes[1]
    changed = bytearray(data)  # a byte inside the second chunk's compressed records
    changed[chunk.chunk_start_offset + chunk.chunk_length // 2] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(changed))
    with pytest.raises(LogFormatError, match="corrupted"):
        read_recording(bad, m, allow_truncated=True)


@pytest.mark.parametrize("text, message", [
    ('kind = "walk"', r"map.toml, field 'kind': expected \"walkway\" or \"choice\""),
    (MAP.replace('up = "y"', 'up = "w"'), r"field 'frame.up': expected an axis x, y or z"),
    (MAP.replace('handedness = "left"', ""), r"field 'frame.handedness': missing"),
    (MAP.replace('forward = "z"', 'forward = "y"'), r"field 'walker.forward': the walker's "
     "forward axis cannot be the up axis"),
    (MAP.replace('items = "targets"', 'itms = "targets"'),
     r"field 'targets.itms': unknown key\(s\) itms"),
    (MAP.replace("[walker]", "[walker\n"), r"map.toml: not TOML"),
    (MAP.replace('position = "head"', 'position = "head..x"'), r"field 'walker.position': "
     r"'head..x' is not a field path"),
])
def test_bad_maps(tmp_path, text, message):
    with pytest.raises(LogFormatError, match=message):
        read_map(write_map(tmp_path, text))


def test_convert_with_a_bad_map_writes_nothing(tmp_path, capsys):
    rec = record(tmp_path / "r.mcap")
    out = tmp_path / "out.mcap"
    m = write_map(tmp_path, MAP.replace("/scene", "/world"))
    assert main(["convert", str(rec), "--map", str(m), str(out)]) == 2
    assert "'/world' is not in the recording" in capsys.readouterr().err
    assert not out.exists()


def test_a_foreign_recording_without_a_map_is_told_to_use_one(tmp_path, capsys):
    rec = record(tmp_path / "r.mcap")
    assert main(["convert", str(rec), str(tmp_path / "o.csv")]) == 2
    assert "--map MAP.toml" in capsys.readouterr().err


CHOICE_MAP = """
kind = "choice"
[choices]
topic = "/task/outcome"
choice = "response.key"
reward = "feedback.points"
block = "block"
trial = "trial"
arms = ["left", "right"]
[labels]
subject = { metadata = "session", key = "participant" }
"""


def _choices(path, rows, participant="P7"):
    with open(path, "wb") as f:
        j = rw._Json(f, {"/task/outcome": {"title": "task.Outcome", "type": "object"}})
        j.w.add_metadata("session", {"participant": participant})
        for k, (trial, block, key, points) in enumerate(rows):
            j.add("/task/outcome", {"trial": trial, "block": block, "response": {"key": key},
                                    "feedback": {"points": points}}, k * 1_000_000)
        j.w.finish()
    return path


def test_a_choice_task_recording_is_a_bandit_log(tmp_path):
    rows = [(2, 1, "right", 0.0), (1, 1, "left", 1.0), (3, 1, "left", 1.0), (1, 2, "right", 1)]
    (tmp_path / "map.toml").write_text(CHOICE_MAP)
    log = read_recording(_choices(tmp_path / "c.mcap", rows), tmp_path / "map.toml")
    assert log.meta.task == "bandit" and log.subjects == ["P7"]
    assert log.steps["action"].tolist() == [0, 1, 0, 1]  # trial order within each block
    assert log.steps["reward"].tolist() == [1.0, 0.0, 1.0, 1.0]
    assert log.steps["episode"].tolist() == [0, 0, 0, 1]
    assert log.meta.settings["recording"]["map"].endswith("map.toml")
    bad = _choices(tmp_path / "b.mcap", [(1, 1, "left", "lots")])
    with pytest.raises(LogFormatError, match=r"topic '/task/outcome' message 0, field "
                       r"'feedback.points': feedback.points: expected a number, found "
                       + json.dumps("lots")):
        read_recording(bad, tmp_path / "map.toml")


def test_the_speed_rule_cuts_the_standing_before_and_after():
    import numpy as np

    from modfit.formats.recording_map import StepRule
    from modfit.formats.walkway_steps import PoseStream, step_stream

    x = np.r_[np.zeros(5), np.arange(1, 11) * 0.1, np.full(5, 1.0)]  # stand, walk 1 m/s, stand
    t = np.arange(len(x), dtype=np.int64) * 100_000_000
    pose = PoseStream(t, np.column_stack([x, np.zeros_like(x)]), np.zeros_like(x))
    s = step_stream(StepRule("speed", dt=0.1, min_speed=0.5), pose, {})
    assert s.xy[:, 0].tolist() == pytest.approx(np.arange(11) * 0.1)
    assert step_stream(StepRule("native"), pose, {}).times.tolist() == t.tolist()
    half = step_stream(StepRule("resample", dt=0.05), pose, {})
    assert len(half.times) == 2 * len(t) - 1
    assert half.xy[11, 0] == pytest.approx(0.15)  # at 0.55 s, half way from 0.1 m to 0.2 m
