"""``modfit convert LOG --foxglove OUT.mcap --routes R.csv`` on a real walkway trial.

Issue 24, item 2. One trial of the shared data (31_12_4: targets and obstacles, some touched),
with route predictions made by ``modfit.routes.predict_routes`` (the walker at
its parameter defaults), is written as Foxglove messages and read back with
``mcap``'s reader and ``mcap-protobuf-support``'s decoder factory: every
message is checked against the Foxglove schema installed
(``foxglove-schemas-protobuf``), and the poses, the scene and the routes
against the trial and the R.csv they came from.
"""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import VR

pytest.importorskip("mcap_protobuf", reason="needs modfit[recordings]")
pytest.importorskip("foxglove_schemas_protobuf", reason="needs modfit[recordings]")

from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame  # noqa: E402
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate  # noqa: E402
from google.protobuf import descriptor_pb2  # noqa: E402
from google.protobuf.json_format import MessageToDict  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap_protobuf.decoder import DecoderFactory  # noqa: E402

from modfit.cli.main import main  # noqa: E402
from modfit.formats.foxglove_walkway import FRAME, TRIAL_GAP  # noqa: E402
from modfit.formats.walkway_trials import read_walkway_trial  # noqa: E402

NAME = "31_12_4"
RATE = 10.0  # the default time base: 10 samples per second
TYPES = {"/pose": PoseInFrame, "/scene": SceneUpdate, "/routes": SceneUpdate}
DOC = Path(__file__).resolve().parents[1] / "docs" / "log-format.md"


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    """The trial's folder, the trial, an R.csv of real route predictions, and the output."""
    src = Path(VR) / "subj31" / f"{NAME}.data"
    if not src.is_file():
        pytest.skip(f"walkway VR data not found at {VR}")
    from modfit.models.registry import get_model
    from modfit.routes import predict_routes

    tmp = tmp_path_factory.mktemp("fox")
    folder = tmp / "walk"
    folder.mkdir()
    shutil.copy(src, folder / src.name)
    trial = read_walkway_trial(folder / src.name)
    model = get_model("walkway-walker")
    defaults = {p.name: p.default for p in model.parameters_for(None)}
    fits = pd.DataFrame([{"subject": "31", "model": "walkway-walker", **defaults,
                          "condition": "both", "error": None}])
    lines = trial.lines
    queries = pd.DataFrame({"trial": [NAME] * 3,
                            "origin": [int(lines[10]), int(lines[10]), int(lines[60])],
                            "target": [int(lines[20]), int(lines[40]), int(lines[-1])],
                            "note": ["near", "far", "to the end"]})
    routes = tmp / "R.csv"
    predict_routes(folder, fits, queries).to_csv(routes, index=False)
    out = tmp / f"{NAME}.mcap"
    assert main(["convert", str(folder), "--foxglove", str(out), "--routes", str(routes)]) == 0
    return folder, trial, routes, out


def read_back(path):
    """Every message: (topic, schema, log_time, publish_time, raw bytes, decoded)."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(c.topic, s, m.log_time, m.publish_time, m.data, d)
                for s, c, m, d in reader.iter_decoded_messages(log_time_order=False)]


def installed_files(cls) -> set[str]:
    """The .proto files the installed message type is built from (itself and what it uses)."""
    out, todo = set(), [cls.DESCRIPTOR.file]
    while todo:
        f = todo.pop()
        if f.name not in out:
            out.add(f.name)
            todo.extend(f.dependencies)
    return out


def test_every_message_parses_against_its_foxglove_schema(case):
    *_, out = case
    messages = read_back(out)
    assert {m[0] for m in messages} == set(TYPES)
    for topic, schema, log_time, publish_time, data, decoded in messages:
        cls = TYPES[topic]
        assert schema.encoding == "protobuf" and schema.name == cls.DESCRIPTOR.full_name
        fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
        embedded = {f.name: f for f in fds.file}
        assert set(embedded) == installed_files(cls)
        for f in embedded.values():  # the schema in the file is the installed one
            mine = descriptor_pb2.FileDescriptorProto()
            cls.DESCRIPTOR.file.pool.FindFileByName(f.name).CopyToProto(mine)
            assert f == mine, f.name
        parsed = cls.FromString(data)  # the installed type reads every byte as written
        assert parsed.SerializeToString() == data
        assert type(decoded).DESCRIPTOR.full_name == schema.name
        assert MessageToDict(decoded) == MessageToDict(parsed)
        assert publish_time == log_time
        stamps = ([parsed.timestamp] if topic == "/pose" else
                  [e.timestamp for e in parsed.entities] + [d.timestamp for d in parsed.deletions])
        assert stamps and all(s.ToNanoseconds() == log_time for s in stamps)
        frames = [parsed.frame_id] if topic == "/pose" else [e.frame_id for e in parsed.entities]
        assert all(fr == FRAME for fr in frames)


def test_the_poses_are_the_trials_samples_at_their_times(case):
    _, trial, _, out = case
    poses = [(t, d) for topic, _, t, _, _, d in read_back(out) if topic == "/pose"]
    assert len(poses) == trial.n_samples
    times = np.array([t for t, _ in poses])
    np.testing.assert_array_equal(times, np.rint(np.arange(trial.n_samples) * 1e9 / RATE))
    xy = np.array([[d.pose.position.x, d.pose.position.y] for _, d in poses])
    np.testing.assert_array_equal(xy, trial.xy)
    assert all(d.pose.position.z == 0.0 for _, d in poses)
    q = np.array([[d.pose.orientation.x, d.pose.orientation.y, d.pose.orientation.z,
                   d.pose.orientation.w] for _, d in poses])
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert np.all(q[:, :2] == 0.0)  # a turn about +z only
    yaw = np.degrees(2 * np.arctan2(q[:, 2], q[:, 3]))
    np.testing.assert_allclose((yaw - trial.heading + 180.0) % 360.0 - 180.0, 0.0, atol=1e-9)


def _entities(update, prefix):
    return [e for e in update.entities if e.id.startswith(prefix)]


def test_the_scene_is_the_trials_objects_and_path(case):
    _, trial, _, out = case
    scene = [(t, d) for topic, _, t, _, _, d in read_back(out) if topic == "/scene"]
    *updates, (t_clear, clear) = scene
    changes = [i for i in range(trial.n_samples)
               if i == 0 or not (np.array_equal(trial.targets[i], trial.targets[i - 1])
                                 and np.array_equal(trial.obstacles[i], trial.obstacles[i - 1]))]
    assert len(changes) > 1  # targets are touched in this trial
    assert [t for t, _ in updates] == [round(i * 1e9 / RATE) for i in changes]
    before: set[str] = set()
    for i, (_, up) in zip(changes, updates, strict=True):
        targets, obstacles = _entities(up, "target-"), _entities(up, "obstacle-")
        got_t = np.array([[e.spheres[0].pose.position.x, e.spheres[0].pose.position.y]
                          for e in targets]).reshape(-1, 2)
        got_o = np.array([[e.cylinders[0].pose.position.x, e.cylinders[0].pose.position.y]
                          for e in obstacles]).reshape(-1, 2)
        np.testing.assert_array_equal(got_t, trial.targets[i])
        np.testing.assert_array_equal(got_o, trial.obstacles[i])
        assert all(len(e.spheres) == 1 and not e.cylinders for e in targets)
        assert all(len(e.cylinders) == 1 and not e.spheres for e in obstacles)
        now = {e.id for e in targets + obstacles}
        assert len(now) == len(targets) + len(obstacles)
        assert {d.id for d in up.deletions} == before - now  # touched ones deleted by id
        before = now
        (path,) = _entities(up, "path")
        (line,) = path.lines
        np.testing.assert_array_equal([[p.x, p.y] for p in line.points], trial.waypoints)
        (label,) = _entities(up, "label")
        assert label.texts[0].text == f"{NAME} (both)"
        assert {kv.key: kv.value for kv in path.metadata} == {
            "trial": NAME, "subject": "31", "condition": "both"}
    # an object keeps its id while it stands
    first = {e.id: (e.spheres or e.cylinders)[0].pose.position.x
             for e in _entities(updates[0][1], "target-") + _entities(updates[0][1], "obstacle-")}
    for _, up in updates[1:]:
        for e in _entities(up, "target-") + _entities(up, "obstacle-"):
            assert (e.spheres or e.cylinders)[0].pose.position.x == first[e.id]
    assert t_clear == round((trial.n_samples - 1) * 1e9 / RATE + TRIAL_GAP * 1e9 / 2)
    assert not clear.entities and [d.type for d in clear.deletions] == [1]  # ALL


def test_the_routes_are_lines_from_each_origin_to_the_prediction(case):
    _, trial, routes_csv, out = case
    r = pd.read_csv(routes_csv)
    routes = [(t, d) for topic, _, t, _, _, d in read_back(out) if topic == "/routes"]
    *updates, (_, clear) = routes
    assert [d.type for d in clear.deletions] == [1] and not clear.entities
    entities = [(t, e) for t, up in updates for e in up.entities]
    assert len(entities) == len(r) == 3
    assert len(updates) == 2  # two predictions share their origin: one update
    end = round((trial.n_samples - 1) * 1e9 / RATE)
    for (t, e), row in zip(entities, r.itertuples(), strict=True):
        o, k = trial.sample_of_line(row.origin), trial.sample_of_line(row.target)
        assert t == round(o * 1e9 / RATE)
        assert e.id == f"route-{row.Index + 2}"  # the row's line in R.csv
        assert e.lifetime.ToNanoseconds() == end - t
        (line,) = e.lines
        got = [[p.x, p.y] for p in line.points]
        np.testing.assert_array_equal(got, [trial.xy[o], [row.x, row.z]])
        predicted, actual = e.spheres
        assert [predicted.pose.position.x, predicted.pose.position.y] == [row.x, row.z]
        np.testing.assert_array_equal([actual.pose.position.x, actual.pose.position.y],
                                      trial.xy[k])
        meta = {kv.key: kv.value for kv in e.metadata}
        assert meta["note"] == row.note and meta["fit"] == "31@both"
        assert meta["origin_line"] == str(row.origin) and meta["target_line"] == str(row.target)
        assert math.isfinite(row.x) and math.dist(trial.xy[o], (row.x, row.z)) > 0.05


def test_a_canonical_log_of_the_trial_gives_the_same_file(case, tmp_path):
    folder, _, routes, out = case
    log = tmp_path / "walk.csv"
    assert main(["convert", str(folder), str(log)]) == 0
    again = tmp_path / "again.mcap"
    assert main(["convert", str(log), "--foxglove", str(again), "--routes", str(routes)]) == 0
    assert again.read_bytes() == out.read_bytes()


def doc_map(tmp_path) -> Path:
    """docs/log-format.md's map ``foxglove-walkway``, as the docs print it, in a file."""
    text = re.search(r"```toml\n(# map: foxglove-walkway\n.*?)```", DOC.read_text(), re.S)
    assert text, "docs/log-format.md has no map foxglove-walkway"
    m = tmp_path / "fox.toml"
    m.write_text(text.group(1))
    return m


def test_the_output_reads_back_through_the_documented_foxglove_map(case, tmp_path):
    from modfit.formats.recording_log import read_recording_trials

    _, trial, _, out = case
    (back,) = read_recording_trials(out, doc_map(tmp_path)).values()
    assert (back.subject, back.trial, back.condition) == ("31", 12, "both")
    np.testing.assert_allclose(back.xy, trial.xy, rtol=0, atol=1e-12)
    np.testing.assert_allclose((back.heading - trial.heading + 180) % 360 - 180, 0, atol=1e-9)
    np.testing.assert_array_equal(back.waypoints, trial.waypoints)
    for a, b in zip(back.targets + back.obstacles, trial.targets + trial.obstacles, strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_recording_read_through_the_map_gives_the_same_messages(case, tmp_path):
    """The output is a Foxglove recording: read through the map and written again, its scenes
    come back byte for byte and its poses to rounding (the heading goes through a quaternion
    and back); the trials behind a log read with --map are found through the map."""
    *_, out = case
    again = tmp_path / "again.mcap"
    assert main(["convert", str(out), "--map", str(doc_map(tmp_path)), "--foxglove",
                 str(again)]) == 0
    first, second = read_back(out), read_back(again)
    assert [(m[0], m[2]) for m in second] == [(m[0], m[2]) for m in first if m[0] != "/routes"]
    first = [m for m in first if m[0] != "/routes"]
    for a, b in zip(first, second, strict=True):
        if a[0] == "/scene":
            assert a[4] == b[4]
            continue
        pa, pb = a[5].pose, b[5].pose
        assert (pa.position.x, pa.position.y, pa.position.z) == (
            pb.position.x, pb.position.y, pb.position.z)
        np.testing.assert_allclose(
            [pa.orientation.z, pa.orientation.w], [pb.orientation.z, pb.orientation.w],
            rtol=0, atol=1e-12)
