"""Walkway trials as Foxglove messages: the walker's pose, the scene and predicted routes.

:func:`write_foxglove_walkway` writes one MCAP file (``mcap-protobuf-support``'s
writer, ``foxglove-schemas-protobuf``'s message types) that Foxglove's 3D panel
plays:

- ``/pose``: ``foxglove.PoseInFrame``, one per sample: the walker on the
  floor (``z = 0``), turned by its heading about ``+z``.
- ``/scene``: ``foxglove.SceneUpdate`` at a trial's first sample and at each
  sample whose targets or obstacles differ from the sample before: every
  object standing then (entities ``target-K``, one sphere each, and
  ``obstacle-K``, one cylinder each; ``K`` numbers an object for the whole
  trial, so a touched one is deleted by its id), the path (entity ``path``,
  one line strip along the waypoints, as wide as the walkway's path) and
  the trial's name (entity ``label``, a text).
- ``/routes``: ``foxglove.SceneUpdate`` at each predicted route's origin:
  entity ``route-L`` (``L`` the row's line in the R.csv), a line from the
  walker's position at the origin to the predicted point, a sphere at the
  predicted point and a smaller one where the walker really was at the
  target; it stays until the trial ends.

Frame ``walkway`` (every message): ``x`` is the files' ``x``, ``y`` the files'
``z``, ``z`` up, so that the heading (degrees counter-clockwise from ``+x``
seen from above, :mod:`modfit.tasks.walkway_geometry`) is the yaw about
``+z``. This is the layout of ``docs/log-format.md``'s map ``foxglove-walkway``,
so a file of one trial named ``SUBJECT_TRIAL_TASK.mcap`` reads back through it.

Time base. The walkway logs have no clock (a ``.data`` file's ``t`` counts
samples), so sample ``i`` of a trial is put at ``start + i / rate`` seconds,
``rate`` given (``modfit convert --rate``, default :data:`WALKWAY_RATE`).
Trials follow each other on one timeline, in the log's order: the first
starts at 0 s (log time 0 ns), each next one :data:`TRIAL_GAP` s after the
last sample of the one before; half-way through the gap a ``SceneUpdate``
deleting every entity clears ``/scene`` and ``/routes``. Every message's
log time, publish time and ``timestamp`` are that time. The MCAP metadata
record ``modfit`` lists each trial's name and first and last sample times.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from modfit.errors import UserError
from modfit.formats.atomic import atomic_path
from modfit.formats.log_trials import trial_name
from modfit.formats.walkway_trials import WalkwayTrial
from modfit.tasks.walkway import OBSTACLE_RADIUS, PATH_WIDTH, TARGET_RADIUS

__all__ = ["FRAME", "TRIAL_GAP", "WALKWAY_RATE", "FoxgloveSummary", "foxglove_types",
           "trial_times", "write_foxglove_walkway"]

FRAME = "walkway"
WALKWAY_RATE = 10.0
"""Samples per second of the time base (a display convention: the files have no clock)."""
TRIAL_GAP = 1.0
"""Seconds from one trial's last sample to the next trial's first."""
OBSTACLE_HEIGHT = 1.0
EXTRA = 'pip install "modfit[recordings]"'


def foxglove_types() -> SimpleNamespace:
    """The message types and writer, or a one-line error naming the extra to install."""
    try:
        from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
        from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
        from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
        from mcap_protobuf.writer import Writer
    except ImportError as exc:
        missing = (exc.name or "").split(".")[0].replace("_", "-") or str(exc)
        raise UserError(f"--foxglove needs foxglove-schemas-protobuf and mcap-protobuf-support "
                        f"({missing} is not installed): {EXTRA}") from None
    return SimpleNamespace(PoseInFrame=PoseInFrame, SceneUpdate=SceneUpdate,
                           SceneEntityDeletion=SceneEntityDeletion, Writer=Writer)


def trial_times(trials: list[WalkwayTrial], rate: float = WALKWAY_RATE) -> list[np.ndarray]:
    """Each trial's sample times (int ns) on the file's one timeline (see the module)."""
    if not (rate > 0 and np.isfinite(rate)):
        raise UserError(f"--rate {rate}: expected a positive number of samples per second")
    out, start = [], 0
    for t in trials:
        times = start + np.rint(np.arange(t.n_samples) * (1e9 / rate)).astype(np.int64)
        out.append(times)
        start = int(times[-1]) + round(TRIAL_GAP * 1e9)
    return out


@dataclass
class FoxgloveSummary:
    """What was written: messages per topic, and the trials."""

    messages: dict = field(default_factory=dict)
    trials: list = field(default_factory=list)

    def count(self, topic: str) -> None:
        self.messages[topic] = self.messages.get(topic, 0) + 1


class _Out:
    """The writer with the time of every message set once."""

    def __init__(self, writer, summary: FoxgloveSummary):
        self.w, self.summary = writer, summary

    def put(self, topic: str, msg, t: int) -> None:
        self.w.write_message(topic, msg, log_time=int(t), publish_time=int(t))
        self.summary.count(topic)


def _set_color(c, rgba) -> None:
    c.r, c.g, c.b, c.a = rgba


def _entity(update, eid: str, t: int, meta: dict):
    e = update.entities.add()
    e.id = eid
    e.frame_id = FRAME
    e.timestamp.FromNanoseconds(int(t))
    for k, v in meta.items():
        kv = e.metadata.add()
        kv.key, kv.value = str(k), str(v)
    return e


def _sphere(e, xy, diameter: float, rgba, z: float = 0.0) -> None:
    s = e.spheres.add()
    s.pose.position.x, s.pose.position.y, s.pose.position.z = float(xy[0]), float(xy[1]), z
    s.pose.orientation.w = 1.0
    s.size.x = s.size.y = s.size.z = diameter
    _set_color(s.color, rgba)


def _line(e, points, thickness: float, rgba) -> None:
    line = e.lines.add()
    line.type = 0  # LINE_STRIP
    line.pose.orientation.w = 1.0
    line.thickness = thickness
    for v in points:
        p = line.points.add()
        p.x, p.y = float(v[0]), float(v[1])
    _set_color(line.color, rgba)


class _Ids:
    """Stable ids ``PREFIX-K`` for objects that do not move and may vanish."""

    def __init__(self, prefix: str):
        self.prefix, self.next = prefix, 0
        self.known: dict[tuple[bytes, int], str] = {}

    def of(self, objects: np.ndarray) -> list[str]:
        seen: dict[bytes, int] = {}
        out = []
        for v in objects:
            b = np.asarray(v, dtype=float).tobytes()
            key = (b, seen.get(b, 0))
            seen[b] = key[1] + 1
            if key not in self.known:
                self.known[key] = f"{self.prefix}-{self.next}"
                self.next += 1
            out.append(self.known[key])
        return out


def _scene(fx, trial: WalkwayTrial, times: np.ndarray, meta: dict) -> list[tuple]:
    """The ``/scene`` updates of one trial, as (sample, message) in time order."""
    ids = {"target": _Ids("target"), "obstacle": _Ids("obstacle")}
    standing: set[str] = set()
    updates, last = [], None
    for i in range(trial.n_samples):
        key = (trial.targets[i].tobytes(), trial.obstacles[i].tobytes())
        if key == last:
            continue
        last = key
        t = int(times[i])
        up = fx.SceneUpdate()
        now: list[str] = []
        for kind, objs in (("target", trial.targets[i]), ("obstacle", trial.obstacles[i])):
            for eid, v in zip(ids[kind].of(objs), objs, strict=True):
                now.append(eid)
                e = _entity(up, eid, t, meta)
                if kind == "target":
                    _sphere(e, v, 2 * TARGET_RADIUS, (0.1, 0.75, 0.25, 1.0), TARGET_RADIUS)
                else:
                    c = e.cylinders.add()
                    c.pose.position.x, c.pose.position.y = float(v[0]), float(v[1])
                    c.pose.position.z = OBSTACLE_HEIGHT / 2
                    c.pose.orientation.w = 1.0
                    c.size.x = c.size.y = 2 * OBSTACLE_RADIUS
                    c.size.z = OBSTACLE_HEIGHT
                    c.bottom_scale = c.top_scale = 1.0
                    _set_color(c.color, (0.85, 0.2, 0.2, 1.0))
        for eid in sorted(standing - set(now)):  # touched: gone from this sample on
            d = up.deletions.add()
            d.timestamp.FromNanoseconds(t)
            d.type = fx.SceneEntityDeletion.MATCHING_ID
            d.id = eid
        standing = set(now)
        _line(_entity(up, "path", t, meta), trial.waypoints, PATH_WIDTH, (0.6, 0.6, 0.6, 0.35))
        label = _entity(up, "label", t, meta)
        text = label.texts.add()
        text.pose.position.x, text.pose.position.y = (float(v) for v in trial.waypoints[0])
        text.pose.position.z = 1.5
        text.pose.orientation.w = 1.0
        text.billboard, text.scale_invariant, text.font_size = True, True, 18.0
        text.text = f"{trial_name(trial)} ({trial.condition})"
        _set_color(text.color, (1.0, 1.0, 1.0, 1.0))
        updates.append((i, "/scene", up))
    return updates


def _routes(fx, trial, times, routes, meta) -> list[tuple]:
    """The ``/routes`` updates of one trial: one per origin, every route from it."""
    by_origin: dict[int, list] = {}
    for r in routes:
        by_origin.setdefault(r.origin, []).append(r)
    end = int(times[-1])
    updates = []
    for origin in sorted(by_origin):
        t = int(times[origin])
        up = fx.SceneUpdate()
        for r in by_origin[origin]:
            info = {**meta, "origin_line": int(trial.lines[r.origin]),
                    "target_line": int(trial.lines[r.target]), "csv_line": r.line, **r.extras}
            e = _entity(up, f"route-{r.line}", t, info)
            e.lifetime.FromNanoseconds(max(end - t, 1))
            _line(e, [r.start, r.end], 0.03, (0.25, 0.45, 1.0, 1.0))
            _sphere(e, r.end, 0.12, (0.25, 0.45, 1.0, 1.0))
            _sphere(e, trial.xy[r.target], 0.08, (1.0, 1.0, 1.0, 0.8))
        updates.append((origin, "/routes", up))
    return updates


def write_foxglove_walkway(trials: list[WalkwayTrial], path: str | os.PathLike, *,
                           routes=(), rate: float = WALKWAY_RATE,
                           source: str = "") -> FoxgloveSummary:
    """Write ``trials`` (and route predictions on them) as Foxglove messages, atomically.

    Parameters
    ----------
    trials : list of WalkwayTrial
        In the order they are to follow each other in time.
    path : str or PathLike
        The MCAP file; it appears only complete.
    routes : iterable of RouteLine, optional
        From :func:`modfit.formats.route_lines.read_route_lines` on ``trials``.
    rate : float
        Samples per second of the time base (see the module).
    source : str
        What the trials were read from (in the metadata record).

    Returns
    -------
    FoxgloveSummary
        The number of messages on each topic.

    Raises
    ------
    modfit.errors.UserError
        Without the optional extra (``pip install "modfit[recordings]"``), or for
        a rate that is not a positive number.
    """
    fx = foxglove_types()
    timeline = trial_times(trials, rate)
    by_trial: dict[str, list] = {}
    for r in routes:
        by_trial.setdefault(r.trial, []).append(r)
    summary = FoxgloveSummary()
    half_gap = round(TRIAL_GAP * 1e9 / 2)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        out = _Out(fx.Writer(f), summary)
        listing = [{"trial": trial_name(t), "subject": t.subject, "condition": t.condition,
                    "first_ns": int(ts[0]), "last_ns": int(ts[-1]), "samples": t.n_samples}
                   for t, ts in zip(trials, timeline, strict=True)]
        out.w.add_metadata("modfit", {
            "source": str(source), "frame": FRAME, "rate_hz": repr(float(rate)),
            "time_base": "sample i of a trial at its first sample's time + i / rate_hz s; "
                         f"trials {TRIAL_GAP} s apart", "trials": json.dumps(listing)})
        for trial, times in zip(trials, timeline, strict=True):
            name = trial_name(trial)
            meta = {"trial": name, "subject": trial.subject, "condition": trial.condition}
            summary.trials.append(name)
            events = _scene(fx, trial, times, meta)
            events += _routes(fx, trial, times, by_trial.get(name, ()), meta)
            events.sort(key=lambda ev: (ev[0], ev[1] != "/scene"))
            k = 0
            for i in range(trial.n_samples):
                while k < len(events) and events[k][0] == i:
                    out.put(events[k][1], events[k][2], times[i])
                    k += 1
                msg = fx.PoseInFrame()
                msg.timestamp.FromNanoseconds(int(times[i]))
                msg.frame_id = FRAME
                msg.pose.position.x, msg.pose.position.y = (float(v) for v in trial.xy[i])
                yaw = np.radians(trial.heading[i]) / 2.0
                msg.pose.orientation.z, msg.pose.orientation.w = float(np.sin(yaw)), float(
                    np.cos(yaw))
                out.put("/pose", msg, times[i])
            t_clear = int(times[-1]) + half_gap
            for topic in ("/scene", "/routes") if name in by_trial else ("/scene",):
                up = fx.SceneUpdate()
                d = up.deletions.add()
                d.timestamp.FromNanoseconds(t_clear)
                d.type = fx.SceneEntityDeletion.ALL
                out.put(topic, up, t_clear)
        out.w.finish()
    return summary
