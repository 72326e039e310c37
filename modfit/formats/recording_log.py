"""A foreign MCAP recording read through a map: walkway trials, or a choice task's log.

:func:`read_recording` reads one recording (or a folder of them, one per
trial or per subject) with a map (:mod:`modfit.formats.recording_map`) and
gives the same objects the ``.data`` reader gives: walkway samples go
through :func:`modfit.formats.walkway_trials.trial_from_samples` and
:func:`modfit.formats.walkway_vr.walkway_frame`, so fitting, ``predict`` and
everything downstream read a recording as they read a ``.data`` folder. The
log's ``meta.source`` is ``recording:PATH`` and ``meta.settings["recording"]``
names the map, so the walker model reads the scenes again from there
(:func:`read_recording_trials`).

Positions are turned into the walkway's ground plane by the map's frame
(units, up axis, handedness); the heading (a quaternion or a yaw) becomes
degrees counter-clockwise from the walkway's ``+x``. Refusals name the file,
the topic, the message index and the field path, and nothing is written.
"""

from __future__ import annotations

import fnmatch
import math
from pathlib import Path

import numpy as np

from modfit.errors import LogFormatError
from modfit.formats.foreign_mcap import (
    PathError,
    Recording,
    as_list,
    as_number,
    get_path,
    is_list,
)
from modfit.formats.recording_map import (
    AXES,
    ChoiceMap,
    RoleMap,
    WalkwayMap,
    read_map,
)
from modfit.formats.recording_source import (
    label_value,
    message_times,
    open_recording,
    recording_files,
    refusal,
)
from modfit.formats.walkway_steps import PoseStream, SceneStream, step_stream

__all__ = ["read_recording", "read_recording_trials", "recording_files"]

TASK_OF = {"none": 1, "obst": 2, "targ": 3, "both": 4}


class _Ground:
    """The map's frame: recording points and directions to the walkway's ground plane."""

    def __init__(self, m: WalkwayMap):
        f = m.frame
        self.scale = f.scale
        self.ix, self.sx = f.x_axis
        self.iz, self.sz = f.z_axis
        self.names = (AXES[self.ix], AXES[self.iz])
        self.up = np.zeros(3)
        self.up[f.up[0]] = f.up[1]
        self.forward = np.zeros(3)
        self.forward[m.forward[0]] = m.forward[1]
        self.yaw_rad = m.yaw_unit == "rad"

    def point(self, v) -> tuple[float, float]:
        if is_list(v):
            items = list(v)
            if len(items) != 3:
                raise PathError(f"expected a point of 3 numbers [x, y, z], found {len(items)}")
            x = as_number(items[self.ix], f"[{self.ix}]")
            z = as_number(items[self.iz], f"[{self.iz}]")
        else:
            x = as_number(get_path(v, self.names[0]), self.names[0])
            z = as_number(get_path(v, self.names[1]), self.names[1])
        return x * self.sx * self.scale, z * self.sz * self.scale

    def heading(self, direction: np.ndarray) -> float:
        gx, gz = direction[self.ix] * self.sx, direction[self.iz] * self.sz
        if math.hypot(gx, gz) < 1e-9:
            raise PathError("the walker faces straight up or down: its heading on the ground "
                            "is undefined")
        return math.degrees(math.atan2(gz, gx))

    def from_quaternion(self, q) -> float:
        x, y, z, w = (as_number(get_path(q, c), c) for c in ("x", "y", "z", "w"))
        n = math.sqrt(x * x + y * y + z * z + w * w)
        if n < 1e-12:
            raise PathError("a quaternion of zero length (x = y = z = w = 0) has no rotation")
        u = np.array([x, y, z]) / n
        w /= n
        f = self.forward
        t = 2.0 * np.cross(u, f)
        return self.heading(f + w * t + np.cross(u, t))

    def from_yaw(self, value) -> float:
        a = as_number(value, "yaw")
        a = a if self.yaw_rad else math.radians(a)
        f = self.forward
        return self.heading(f * math.cos(a) + np.cross(self.up, f) * math.sin(a))


def _walker(rec: Recording, m: WalkwayMap, g: _Ground) -> PoseStream:
    role = m.walker
    t = message_times(rec, role)
    tm = rec.topics[role.topic]
    xy = np.empty((len(t), 2))
    h = np.empty(len(t))
    for k, msg in enumerate(tm.messages):
        key = role.fields["position"]
        try:
            xy[k] = g.point(get_path(msg, key))
            if m.heading == "quaternion":
                key = role.fields["orientation"]
                h[k] = g.from_quaternion(get_path(msg, key))
            else:
                key = role.fields["yaw"]
                h[k] = g.from_yaw(get_path(msg, key))
        except PathError as exc:
            raise refusal(rec.path, role, k, key, str(exc)) from None
    return PoseStream(t, xy, h)


def _matches(value, want) -> bool:
    if isinstance(want, str):
        return fnmatch.fnmatchcase(str(value), want)
    try:
        return float(value) == float(want)
    except (TypeError, ValueError):
        return False


def _items(msg, role: RoleMap) -> list:
    items = [msg] if role.items is None else get_path(msg, role.items)
    if role.items is not None and "[*]" not in role.items:
        items = as_list(items, role.items)
    out = []
    for it in items:
        if all(_matches(get_path(it, k), v) for k, v in role.where):
            out.append(it)
    return out


def _scene(rec: Recording, role: RoleMap, g: _Ground) -> SceneStream:
    t = message_times(rec, role)
    objects = []
    for k, msg in enumerate(rec.topics[role.topic].messages):
        key = role.items or role.topic
        try:
            items = _items(msg, role)
            pts: list[tuple[float, float]] = []
            if "points" in role.fields:
                key = role.fields["points"]
                for it in items:
                    pts.extend(g.point(p) for p in as_list(get_path(it, key), key))
            else:
                key = role.fields["position"]
                pts = [g.point(get_path(it, key)) for it in items]
        except PathError as exc:
            raise refusal(rec.path, role, k, key, str(exc)) from None
        objects.append(np.asarray(pts, dtype=float).reshape(-1, 2))
    return SceneStream(t, tuple(objects))


def _condition(m: WalkwayMap, rec: Recording, value: str) -> str:
    if value in m.conditions:
        return m.conditions[value]
    if value in TASK_OF:
        return value
    if value in ("1", "2", "3", "4"):
        return ("none", "obst", "targ", "both")[int(value) - 1]
    raise LogFormatError(rec.path, f"condition {value!r}: expected none, obst, targ, both or "
                         "1-4 (the .data files' TASK codes); translate the recording's own "
                         "names in [labels.conditions], e.g. path_only = \"none\"",
                         field="labels.condition")


def _walkway_trials(path: Path, m: WalkwayMap, allow_truncated: bool):
    """``[(subject, trial, task, samples, notes)]`` of one recording."""
    rec = open_recording(path, m, allow_truncated)
    g = _Ground(m)
    if not rec.topics[m.walker.topic].messages:
        raise LogFormatError(path, f"no walker messages on topic {m.walker.topic!r}"
                             + (f" ({rec.truncated})" if rec.truncated else ""),
                             field="walker.topic")
    for name, role in m.scene.items():
        if not rec.topics[role.topic].messages:
            raise LogFormatError(path, f"no messages on the {name} topic {role.topic!r}",
                                 field=f"{name}.topic")
    pose = _walker(rec, m, g)
    scene = {name: _scene(rec, role, g) for name, role in m.scene.items()}
    trial_src = m.labels["trial"]
    if trial_src.topic is not None:
        bounds = np.asarray(rec.topics[trial_src.topic].log_time, dtype=np.int64)
        if not bounds.size:
            raise LogFormatError(path, f"no messages on the trial topic {trial_src.topic!r}",
                                 field="labels.trial")
    else:
        bounds = np.array([pose.times[0]], dtype=np.int64)
    edges: list[int | None] = [*(int(b) for b in bounds), None]
    out = []
    for j in range(len(bounds)):
        lo, hi = int(bounds[j]), edges[j + 1]
        keep = (pose.times >= lo) & (pose.times < hi if hi is not None else True)
        where = f"trial start {lo / 1e9:.9f} s"
        labels = {k: label_value(rec, src, lo if src.topic is not None else None, where)
                  for k, src in m.labels.items()}
        if not keep.any():
            raise LogFormatError(path, f"no walker messages in trial {labels['trial']} "
                                 f"(from {where})", field="walker.topic")
        seg = PoseStream(pose.times[keep], pose.xy[keep], pose.heading[keep])
        start = max([int(seg.times[0])] + [int(s.times[0]) for s in scene.values()])
        notes = []
        early = int((seg.times < start).sum())
        if early:
            notes.append(f"{path.name} trial {labels['trial']}: {early} walker message(s) before "
                         "the scene's first messages are not steps")
        if start > seg.times[-1]:
            raise LogFormatError(path, f"trial {labels['trial']}: the scene's first messages come "
                                 "after the walker's last", field="walker.topic")
        s = step_stream(m.steps, seg, {k: v for k, v in scene.items() if k != "path"}, start)
        if len(s.times) < 2:
            raise LogFormatError(path, f"trial {labels['trial']}: {len(s.times)} step(s) under "
                                 f"the steps rule {m.steps.rule!r}; a trial needs at least 2",
                                 field="steps")
        k = int(np.searchsorted(scene["path"].times, s.times[0], side="right")) - 1
        wp = scene["path"].objects[k] if k >= 0 else np.empty((0, 2))
        if wp.shape[0] < 2:
            raise LogFormatError(path, f"trial {labels['trial']}: the path as it stands at the "
                                 f"first step has {wp.shape[0]} point(s); expected at least 2",
                                 field="path.points")
        try:
            trial_no = int(labels["trial"])
        except ValueError:
            raise LogFormatError(path, f"trial {labels['trial']!r}: expected a whole number",
                                 field="labels.trial") from None
        cond = _condition(m, rec, labels["condition"])
        empty = np.empty((0, 2))
        targets = s.scene.get("targets", (empty,) * len(s.times))
        obstacles = s.scene.get("obstacles", (empty,) * len(s.times))
        samples = [
            (int(s.index[i]) + 1, i, float(s.xy[i, 0]), float(s.xy[i, 1]),
             float((90.0 - s.heading[i]) % 360.0), targets[i], obstacles[i], wp)
            for i in range(len(s.times))]
        if rec.truncated:
            notes.append(f"{path.name}: {rec.truncated}")
        out.append((str(labels["subject"]), trial_no, TASK_OF[cond], samples, notes))
    return out


def _all_walkway(path, m: WalkwayMap, allow_truncated: bool):
    found: dict[tuple[str, int], tuple] = {}
    for f in recording_files(path):
        for subj, trial, task, samples, notes in _walkway_trials(f, m, allow_truncated):
            if (subj, trial) in found:
                raise LogFormatError(f, f"trial {trial} of subject {subj} is also in "
                                     f"{found[subj, trial][0]}", field="labels.trial")
            found[subj, trial] = (f, task, samples, notes)
    return dict(sorted(found.items(), key=lambda kv: (_num(kv[0][0]), kv[0][1])))


def _num(s: str):
    return (0, int(s), "") if s.isdigit() else (1, 0, s)


_CACHE: dict[tuple, dict] = {}


def read_recording_trials(path, map_path, *, allow_truncated: bool = False, subjects=None):
    """The walkway trials of a recording (or folder of them), read through a map.

    Returns
    -------
    dict
        ``{(subject, trial): WalkwayTrial}`` in subject and trial order
        (``lines``: each sample's pose message index under the ``native``
        rule, else its number). Recordings already read in this process
        (same files, sizes and modification times, same map) are not read
        again.
    """
    from modfit.formats.walkway_trials import trial_from_samples

    m = read_map(map_path)
    if not isinstance(m, WalkwayMap):
        raise LogFormatError(map_path, f"a {m.kind!r} map; the walkway trials need kind = "
                             '"walkway"', field="kind")
    files = recording_files(path)
    key = (tuple((str(f.resolve()), f.stat().st_size, f.stat().st_mtime_ns) for f in files),
           str(Path(map_path).resolve()), Path(map_path).stat().st_mtime_ns, allow_truncated)
    if key not in _CACHE:
        _CACHE[key] = {k: trial_from_samples(v[2], k[0], k[1], v[1], v[0])
                       for k, v in _all_walkway(path, m, allow_truncated).items()}
    out = _CACHE[key]
    if subjects is not None:
        wanted = {str(s) for s in subjects}
        out = {k: v for k, v in out.items() if k[0] in wanted}
    return out


def _meta_settings(path, m, allow_truncated: bool) -> dict:
    rule = {"rule": m.steps.rule} if isinstance(m, WalkwayMap) else None
    if rule is not None and m.steps.dt is not None:
        rule["dt"] = m.steps.dt
    if rule is not None and m.steps.min_speed is not None:
        rule["min_speed"] = m.steps.min_speed
    out = {"map": str(Path(m.path).resolve()), "allow_truncated": bool(allow_truncated)}
    if rule is not None:
        f = m.frame
        out["steps"] = rule
        out["frame"] = {"units": f.units, "up": _signed(f.up), "handedness": f.handedness,
                        "x": _signed(f.x_axis), "z": _signed(f.z_axis)}
    return {"recording": out}


def _signed(axis) -> str:
    return ("-" if axis[1] < 0 else "") + AXES[axis[0]]


def read_recording(path, map_path, *, allow_truncated: bool = False):
    """Read a foreign MCAP recording (or a folder of them) through a map, as a BehaviourLog.

    Parameters
    ----------
    path : str or Path
        A ``.mcap`` file, or a folder of them (one per trial or per subject).
    map_path : str or Path
        The map (TOML; ``docs/log-format.md``, "Foreign recordings").
    allow_truncated : bool, default False
        Read a recording cut short up to the cut (with a note) instead of
        refusing it.

    Returns
    -------
    BehaviourLog
        A walkway map gives task ``walkway-vr`` (the ``.data`` reader's
        columns); a choice map task ``bandit``.

    Raises
    ------
    modfit.errors.LogFormatError
        For a bad map or recording, naming the file, topic, message index
        and field path.
    modfit.errors.UserError
        For a ROS 2 or protobuf recording without ``modfit[recordings]``.
    """
    from modfit.formats.log import BehaviourLog, LogMeta

    m = read_map(map_path)
    if isinstance(m, ChoiceMap):
        from modfit.formats.recording_choice import choice_log

        return choice_log(path, m, allow_truncated, _meta_settings(path, m, allow_truncated))
    from modfit.formats.walkway_vr import walkway_frame

    trials = _all_walkway(path, m, allow_truncated)
    notes = tuple(n for v in trials.values() for n in v[3])
    steps, meta = walkway_frame(
        [(k[0], k[1], v[1], v[2]) for k, v in trials.items()], source=f"recording:{path}",
        settings=_meta_settings(path, m, allow_truncated), notes=notes)
    return BehaviourLog(steps, LogMeta(**meta), path=str(path))
