"""Foreign MCAP recordings of real walkway trials, written with the MCAP ecosystem's own writers.

Used by tests/test_recordings_*.py. Each writer takes trials read from the
shared ``.data`` files and the time of every sample (int ns), and writes the
walker's pose at those times and the scene (targets, obstacles, path) each
time it changes, in one lab's layout:

- :func:`write_ros2`: ``mcap_ros2.writer.Writer``, ``geometry_msgs/msg/PoseStamped``
  and ``visualization_msgs/msg/MarkerArray``; ROS axes (z up, right-handed,
  metres), trial labels in a metadata record.
- :func:`write_protobuf`: ``mcap_protobuf.writer.Writer``, ``foxglove.PoseInFrame``
  and ``foxglove.SceneUpdate`` (``foxglove-schemas-protobuf``); the labels in
  the file name.
- :func:`write_json`: ``mcap.writer.Writer`` with a JSON schema of our own, in
  Unity's axes (y up, left-handed, a yaw in degrees); several trials in one
  recording, each started by a message on ``/trial``.
- :func:`write_webxr`: JSON in centimetres, y up, right-handed, facing ``-z``
  (WebXR/OpenGL), a yaw in radians, other topic names.

The poses are given at the ``.data`` samples' own times, or at a higher rate
(:func:`upsample`: the positions on the straight lines between samples).
"""

from __future__ import annotations

import json
import math

import numpy as np

TRIAL_TOPIC = "/trial"


def sample_times(n: int, every: int, rate: int) -> np.ndarray:
    """Times (int ns) of ``n`` samples taken every ``every`` ticks of a ``rate`` Hz clock."""
    j = np.arange(n, dtype=np.int64) * every
    return (j * 1_000_000_000 + rate // 2) // rate


def upsample(trial, every: int, rate: int):
    """The trial's poses at ``rate`` Hz, ``every`` ticks per ``.data`` sample: positions on
    the straight line in time between two samples, headings along the shorter arc (by the
    interpolation :func:`modfit.formats.walkway_steps.step_stream` uses, so a sample time
    on a tick gives the same number); the samples themselves are among them."""
    n = trial.n_samples
    j = np.arange((n - 1) * every + 1, dtype=np.int64)
    t = (j * 1_000_000_000 + rate // 2) // rate
    knot = t[::every]
    xy = np.column_stack([np.interp(t.astype(float), knot.astype(float), trial.xy[:, k])
                          for k in range(2)])
    unwrapped = np.degrees(np.unwrap(np.radians(trial.heading)))
    h = (np.interp(t.astype(float), knot.astype(float), unwrapped) + 180.0) % 360.0 - 180.0
    xy[::every] = trial.xy
    h[::every] = trial.heading
    return t, xy, h, np.minimum(j // every, n - 1)


def _scene_changes(trial, sample_of_pose):
    """Indices of the poses at which the scene differs from the one before (the first pose
    too), and the sample whose scene it is."""
    out = []
    last = None
    for p, s in enumerate(sample_of_pose):
        key = (trial.targets[s].tobytes(), trial.obstacles[s].tobytes())
        if key != last:
            out.append((p, int(s)))
            last = key
    return out


def _stream(trial, times, rate_every):
    if rate_every is None:
        return times, trial.xy, trial.heading, np.arange(trial.n_samples)
    return upsample(trial, *rate_every)


def _file_path(trial) -> np.ndarray:
    """The path in the .data file's own order (the reader orients it)."""
    return trial.waypoints[::-1] if trial.reversed else trial.waypoints


# --------------------------------------------------------------------------- ROS 2
_HEADER = """================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""
_POSE = """================================================================================
MSG: geometry_msgs/Pose
Point position
Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
"""
POSE_STAMPED = "std_msgs/Header header\ngeometry_msgs/Pose pose\n" + _HEADER + _POSE
MARKER_ARRAY = """visualization_msgs/Marker[] markers
================================================================================
MSG: visualization_msgs/Marker
int32 ARROW=0
int32 CUBE=1
int32 SPHERE=2
int32 CYLINDER=3
int32 LINE_STRIP=4
int32 ADD=0
int32 DELETE=2
int32 DELETEALL=3
std_msgs/Header header
string ns
int32 id
int32 type
int32 action
geometry_msgs/Pose pose
geometry_msgs/Vector3 scale
std_msgs/ColorRGBA color
builtin_interfaces/Duration lifetime
bool frame_locked
geometry_msgs/Point[] points
std_msgs/ColorRGBA[] colors
string text
string mesh_resource
bool mesh_use_embedded_materials
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
================================================================================
MSG: std_msgs/ColorRGBA
float32 r
float32 g
float32 b
float32 a
================================================================================
MSG: builtin_interfaces/Duration
int32 sec
uint32 nanosec
""" + _HEADER + _POSE

EYE_HEIGHT = 1.7


def _yaw_quaternion(h_deg: float) -> dict:
    """The rotation about +z by the heading (ROS and Foxglove: forward +x, so yaw = heading)."""
    a = math.radians(h_deg) / 2.0
    return {"x": 0.0, "y": 0.0, "z": math.sin(a), "w": math.cos(a)}


def _stamp(t: int) -> dict:
    return {"sec": int(t) // 1_000_000_000, "nanosec": int(t) % 1_000_000_000}


def _marker(ns, i, kind, t, xy=None, points=()):
    pos = {"x": 0.0, "y": 0.0, "z": 0.0} if xy is None else {
        "x": float(xy[0]), "y": float(xy[1]), "z": 0.0}
    return {"header": {"stamp": _stamp(t), "frame_id": "world"}, "ns": ns, "id": i,
            "type": kind, "action": 0,
            "pose": {"position": pos, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
            "scale": {"x": 0.4, "y": 0.4, "z": 0.4}, "color": {"r": 1.0, "g": 0.0, "b": 0.0,
                                                                "a": 1.0},
            "lifetime": {"sec": 0, "nanosec": 0}, "frame_locked": False,
            "points": [{"x": float(p[0]), "y": float(p[1]), "z": 0.0} for p in points],
            "colors": [], "text": "", "mesh_resource": "", "mesh_use_embedded_materials": False}


def write_ros2(path, trial, times, rate_every=None, *, pose_topic="/walker/pose",
               scene_topic="/walkway/markers"):
    """One trial as ROS 2: PoseStamped (stamp = log time) and a MarkerArray per scene change
    (namespaces ``targets``, ``obstacles``, ``path``), labels in metadata ``trial``."""
    from mcap_ros2.writer import Writer

    t, xy, h, sample = _stream(trial, times, rate_every)
    with open(path, "wb") as f:
        w = Writer(f)
        w.add_metadata("trial", {"subject": trial.subject, "trial": str(trial.trial),
                                 "condition": trial.condition})
        pose_schema = w.register_msgdef("geometry_msgs/msg/PoseStamped", POSE_STAMPED)
        scene_schema = w.register_msgdef("visualization_msgs/msg/MarkerArray", MARKER_ARRAY)
        changes = dict(_scene_changes(trial, sample))
        wp = _file_path(trial)
        for p in range(len(t)):
            if p in changes:
                s = changes[p]
                markers = [_marker("targets", i, 2, t[p], v)
                           for i, v in enumerate(trial.targets[s])]
                markers += [_marker("obstacles", i, 3, t[p], v)
                            for i, v in enumerate(trial.obstacles[s])]
                markers.append(_marker("path", 0, 4, t[p], points=wp))
                w.write_message(scene_topic, scene_schema, {"markers": markers},
                                log_time=int(t[p]))
            msg = {"header": {"stamp": _stamp(t[p]), "frame_id": "world"},
                   "pose": {"position": {"x": float(xy[p, 0]), "y": float(xy[p, 1]),
                                         "z": EYE_HEIGHT},
                            "orientation": _yaw_quaternion(h[p])}}
            w.write_message(pose_topic, pose_schema, msg, log_time=int(t[p]))
        w.finish()


# --------------------------------------------------------------------------- Foxglove protobuf
def write_protobuf(path, trial, times, rate_every=None, *, pose_topic="/pose",
                   scene_topic="/scene"):
    """One trial as Foxglove protobuf: PoseInFrame and a SceneUpdate per scene change
    (entities ``target-K`` with a sphere, ``obstacle-K`` with a cylinder, ``path`` with a
    line); labels only in the file name."""
    from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from mcap_protobuf.writer import Writer

    t, xy, h, sample = _stream(trial, times, rate_every)
    changes = dict(_scene_changes(trial, sample))
    wp = _file_path(trial)
    with open(path, "wb") as f:
        w = Writer(f)
        for p in range(len(t)):
            if p in changes:
                s = changes[p]
                up = SceneUpdate()
                for kind, objs in (("target", trial.targets[s]),
                                   ("obstacle", trial.obstacles[s])):
                    for i, v in enumerate(objs):
                        e = up.entities.add()
                        e.id = f"{kind}-{i}"
                        e.frame_id = "world"
                        e.timestamp.FromNanoseconds(int(t[p]))
                        prim = e.spheres.add() if kind == "target" else e.cylinders.add()
                        prim.pose.position.x, prim.pose.position.y = float(v[0]), float(v[1])
                        prim.pose.orientation.w = 1.0
                e = up.entities.add()
                e.id = "path"
                line = e.lines.add()
                for v in wp:
                    pt = line.points.add()
                    pt.x, pt.y = float(v[0]), float(v[1])
                w.write_message(scene_topic, up, log_time=int(t[p]), publish_time=int(t[p]))
            msg = PoseInFrame()
            msg.timestamp.FromNanoseconds(int(t[p]))
            msg.frame_id = "world"
            msg.pose.position.x, msg.pose.position.y = float(xy[p, 0]), float(xy[p, 1])
            msg.pose.position.z = EYE_HEIGHT
            q = _yaw_quaternion(h[p])
            msg.pose.orientation.z, msg.pose.orientation.w = q["z"], q["w"]
            w.write_message(pose_topic, msg, log_time=int(t[p]), publish_time=int(t[p]))
        w.finish()


# --------------------------------------------------------------------------- JSON
WALKER_SCHEMA = {"title": "lab.Walker", "type": "object",
                 "properties": {"t": {"type": "number"},
                                "head": {"type": "object"}, "yaw": {"type": "number"}}}
SCENE_SCHEMA = {"title": "lab.Scene", "type": "object",
                "properties": {"targets": {"type": "array"}, "obstacles": {"type": "array"},
                               "path": {"type": "object"}}}
TRIAL_SCHEMA = {"title": "lab.Trial", "type": "object",
                "properties": {"subject": {"type": "string"}, "number": {"type": "integer"},
                               "task": {"type": "integer"}}}


class _Json:
    """An MCAP file of JSON messages, with a JSON schema per topic."""

    def __init__(self, f, schemas: dict, chunk_size: int = 1024 * 1024):
        from mcap.writer import Writer

        self.w = Writer(f, chunk_size=chunk_size)
        self.w.start(profile="", library="modfit tests")
        self.ch = {}
        for topic, schema in schemas.items():
            sid = self.w.register_schema(schema["title"], "jsonschema",
                                         json.dumps(schema).encode())
            self.ch[topic] = self.w.register_channel(topic, "json", sid)

    def add(self, topic, msg, t):
        self.w.add_message(self.ch[topic], int(t), json.dumps(msg).encode(), int(t))


def write_json(path, trials, times_of, rate_every=None, *, task_codes=True):
    """Several trials in one JSON recording, Unity's axes (x, y up, z; left-handed), the yaw
    in degrees clockwise from +z (the .data files' heading); ``/trial`` starts each trial."""
    with open(path, "wb") as f:
        j = _Json(f, {"/walker": WALKER_SCHEMA, "/scene": SCENE_SCHEMA,
                      TRIAL_TOPIC: TRIAL_SCHEMA})
        offset = 0
        for trial in trials:
            t, xy, h, sample = _stream(trial, times_of(trial), rate_every)
            t = t + offset
            j.add(TRIAL_TOPIC, {"subject": trial.subject, "number": trial.trial,
                                "task": trial.task if task_codes else trial.condition}, t[0])
            changes = dict(_scene_changes(trial, sample))
            for p in range(len(t)):
                if p in changes:
                    s = changes[p]
                    j.add("/scene", {
                        "targets": [{"id": i, "pos": [float(v[0]), 0.5, float(v[1])]}
                                    for i, v in enumerate(trial.targets[s])],
                        "obstacles": [{"id": i, "pos": [float(v[0]), 0.5, float(v[1])]}
                                      for i, v in enumerate(trial.obstacles[s])],
                        "path": {"points": [{"x": float(v[0]), "y": 0.0, "z": float(v[1])}
                                            for v in _file_path(trial)]}}, t[p])
                j.add("/walker", {"t": int(t[p]) / 1e9,
                                  "head": {"x": float(xy[p, 0]), "y": EYE_HEIGHT,
                                           "z": float(xy[p, 1])},
                                  "yaw": 90.0 - float(h[p])}, t[p])
            offset = int(t[-1]) + 5_000_000_000
        j.w.finish()


def write_webxr(path, trial, times, rate_every=None):
    """One trial in a layout of its own: centimetres, y up, right-handed, the walker facing
    -z at zero yaw, the yaw in radians; topics ``/xr/viewer``, ``/xr/objects``,
    ``/xr/route``; labels in a metadata record ``session``."""
    t, xy, h, sample = _stream(trial, times, rate_every)
    with open(path, "wb") as f:
        j = _Json(f, {"/xr/viewer": {"title": "xr.Viewer", "type": "object"},
                      "/xr/objects": {"title": "xr.Objects", "type": "object"},
                      "/xr/route": {"title": "xr.Route", "type": "object"}})
        j.w.add_metadata("session", {"participant": f"P{trial.subject}",
                                     "block": str(trial.trial), "instruction": trial.condition})
        changes = dict(_scene_changes(trial, sample))
        # ground (x, z) of the walkway -> (x, -z) of the recording, in cm; heading h -> yaw
        # about +y of the -z forward axis: (-sin a, 0, -cos a) = (cos h, 0, -sin h), a = h - 90
        j.add("/xr/route", {"vertices": [[100 * float(v[0]), 0.0, -100 * float(v[1])]
                                         for v in _file_path(trial)]}, t[0])
        for p in range(len(t)):
            if p in changes:
                s = changes[p]
                objs = [{"kind": "coin", "at": {"x": 100 * float(v[0]), "y": 30.0,
                                                "z": -100 * float(v[1])}}
                        for v in trial.targets[s]]
                objs += [{"kind": "rock", "at": {"x": 100 * float(v[0]), "y": 30.0,
                                                 "z": -100 * float(v[1])}}
                         for v in trial.obstacles[s]]
                j.add("/xr/objects", {"objects": objs}, t[p])
            j.add("/xr/viewer", {"position": {"x": 100 * float(xy[p, 0]), "y": 160.0,
                                              "z": -100 * float(xy[p, 1])},
                                 "yaw": math.radians(float(h[p]) - 90.0)}, t[p])
        j.w.finish()
