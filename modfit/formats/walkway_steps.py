"""How a walker's pose stream at its own rate becomes a trial's samples (the map's ``[steps]``).

A recording's poses come at their own times (90 Hz, irregular, ...); the
walkway models read samples, one per step. Three rules, declared in the map
(``docs/log-format.md``, "Foreign recordings"):

``native``
    Each pose message is one sample, at its own time.
``resample`` (``dt`` seconds)
    Samples at ``t0, t0 + dt, t0 + 2 dt, ...`` up to the last pose's time
    (``t0``: the first pose's time). Position: linear interpolation between
    the two poses around each sample time (a pose at exactly that time is
    taken as it is); heading: linear interpolation along the shorter arc.
``speed`` (``dt`` seconds, ``min_speed`` m/s)
    Resampled as ``resample``; then the standing before the walk and after it
    is cut: the trial begins at the sample before the first one reached at
    ``min_speed`` or faster (displacement from the previous sample / ``dt``)
    and ends at the last one reached so.

Whatever the rule, the scene (targets, obstacles) of a sample is the scene
as it stands at its time: the last scene message at or before it. The
functions work on plain arrays, so a ``.data`` trial given sample times
(:func:`resample_trial`) is stepped by exactly the code that steps a
recording.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from modfit.formats.recording_map import StepRule

__all__ = ["PoseStream", "SceneStream", "Stepped", "resample_trial", "step_stream"]

NS = 1_000_000_000


@dataclass(frozen=True)
class PoseStream:
    """The walker's poses: ``times`` (int64 ns, strictly increasing), ``xy`` [N, 2] (m, the
    walkway's ground plane), ``heading`` [N] (degrees counter-clockwise from +x)."""

    times: np.ndarray
    xy: np.ndarray
    heading: np.ndarray


@dataclass(frozen=True)
class SceneStream:
    """One kind of scene object as it changes: ``times`` (int64 ns, non-decreasing) and the
    objects ``[K_m, 2]`` of each message (the whole set at that time)."""

    times: np.ndarray
    objects: tuple


@dataclass(frozen=True)
class Stepped:
    """The samples of a trial: ``times`` (int64 ns), ``index`` (the pose message of each
    sample under ``native``, else the sample's number), ``xy``, ``heading`` and the scene
    per sample (``{"targets": (array [K, 2], ...), ...}``)."""

    times: np.ndarray
    index: np.ndarray
    xy: np.ndarray
    heading: np.ndarray
    scene: dict


def _wrap(deg: np.ndarray) -> np.ndarray:
    return (np.asarray(deg, dtype=float) + 180.0) % 360.0 - 180.0


def sample_times(rule: StepRule, times: np.ndarray, start: int) -> np.ndarray:
    """The sample times (int64 ns) of ``rule`` over pose ``times`` from ``start`` on."""
    if rule.rule == "native":
        return times[times >= start]
    assert rule.dt is not None
    span = int(times[-1]) - int(start)
    step = rule.dt * NS
    n = int(np.floor(span / step + 1e-9)) + 1
    return int(start) + np.rint(np.arange(max(n, 0)) * step).astype(np.int64)


def step_stream(rule: StepRule, pose: PoseStream, scene: dict[str, SceneStream],
                start: int | None = None) -> Stepped:
    """The samples of ``pose`` under ``rule``, each with the scene as it stands at its time.

    Parameters
    ----------
    rule : StepRule
    pose : PoseStream
    scene : dict of SceneStream
        By kind (``targets``, ``obstacles``); a sample before a kind's first
        message has none of it (callers start at ``start`` to avoid that).
    start : int, optional
        The first sample time (ns) allowed; default the first pose's.

    Returns
    -------
    Stepped
        Possibly with fewer than 2 samples (the caller refuses those).
    """
    t0 = int(pose.times[0]) if start is None else int(start)
    when = sample_times(rule, pose.times, t0)
    rel_pose = (pose.times - t0).astype(float)
    rel = (when - t0).astype(float)
    if rule.rule == "native":
        first = int(np.searchsorted(pose.times, t0))
        index = np.arange(first, first + len(when), dtype=np.int64)
        xy = pose.xy[index]
        heading = pose.heading[index]
    else:
        index = np.arange(len(when), dtype=np.int64)
        xy = np.column_stack([np.interp(rel, rel_pose, pose.xy[:, k]) for k in range(2)])
        unwrapped = np.degrees(np.unwrap(np.radians(pose.heading)))
        heading = _wrap(np.interp(rel, rel_pose, unwrapped))
        # a pose message exactly at a sample time is taken as it is (no rounding)
        at = np.searchsorted(pose.times, when)
        exact = (at < len(pose.times)) & (pose.times[np.minimum(at, len(pose.times) - 1)]
                                          == when)
        xy[exact] = pose.xy[at[exact]]
        heading[exact] = pose.heading[at[exact]]
    if rule.rule == "speed" and len(when) >= 2:
        assert rule.dt is not None and rule.min_speed is not None
        speed = np.hypot(*np.diff(xy, axis=0).T) / rule.dt
        fast = np.flatnonzero(speed >= rule.min_speed) + 1
        keep = slice(0, 0) if fast.size == 0 else slice(int(fast[0]) - 1, int(fast[-1]) + 1)
        when, xy, heading = when[keep], xy[keep], heading[keep]
        index = np.arange(len(when), dtype=np.int64)
    objects = {}
    for kind, stream in scene.items():
        k = np.searchsorted(stream.times, when, side="right") - 1
        empty = np.empty((0, 2))
        objects[kind] = tuple(stream.objects[j] if j >= 0 else empty for j in k)
    return Stepped(when, index, np.ascontiguousarray(xy), np.asarray(heading, dtype=float),
                   objects)


def resample_trial(trial, times, rule: StepRule):
    """A recorded trial stepped by ``rule``, as if its samples were poses at ``times``.

    Parameters
    ----------
    trial : WalkwayTrial
        E.g. read from a ``.data`` file.
    times : array of int
        Each sample's time (ns, strictly increasing).
    rule : StepRule

    Returns
    -------
    trial : WalkwayTrial
        The samples of :func:`step_stream` (``lines``: their numbers), the
        scene as it stands at each (the trial's sample at or before it), the
        trial's path kept.
    times : ndarray of int64
        The new samples' times (ns).
    """
    t = np.asarray(times, dtype=np.int64)
    pose = PoseStream(t, np.asarray(trial.xy, dtype=float), np.asarray(trial.heading, dtype=float))
    scene = {k: SceneStream(t, tuple(getattr(trial, k))) for k in ("targets", "obstacles")}
    s = step_stream(rule, pose, scene)
    out = dataclasses.replace(trial, lines=s.index.copy(), xy=s.xy, heading=s.heading,
                              targets=s.scene["targets"], obstacles=s.scene["obstacles"])
    return out, s.times
