"""The map of a foreign recording: which topics and field paths give what (a TOML file).

A lab's MCAP recording (ROS 2, Foxglove protobuf, JSON) does not know
modfit's log. A map says, in a few lines of TOML, where the walker's pose,
the scene's targets, obstacles and path, or a choice task's choices and
rewards are, in which units and axes, and how a pose stream becomes steps.
``docs/log-format.md`` ("Foreign recordings") documents every key with
complete examples. :func:`read_map` parses and checks a map; reading the
recording itself is :mod:`modfit.formats.foreign_mcap`'s job.

Every refusal names the map file and the key (``walker.position``), with
what was expected.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from modfit.errors import LogFormatError

__all__ = [
    "AXES",
    "ChoiceMap",
    "Frame",
    "LabelSource",
    "RoleMap",
    "StepRule",
    "WalkwayMap",
    "read_map",
]

AXES = ("x", "y", "z")
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
"""Position units and their size in metres."""
ANGLE_UNITS = ("deg", "rad")
STEP_RULES = ("native", "resample", "speed")
LABELS_WALKWAY = ("subject", "trial", "condition")
LABELS_CHOICE = ("subject",)
_TIME_WORDS = ("log_time", "publish_time")
_PATH_PART = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\[(\d+|\*)\])*$")


@dataclass(frozen=True)
class Frame:
    """The recording's axes: units, up axis, handedness and the axis that becomes walkway x.

    The walkway's ground plane is ``(x, z)`` seen from above with angles
    counter-clockwise from ``+x`` (modfit's convention). ``x_axis`` is the
    signed recording axis that becomes the walkway's ``x``; the walkway's
    ``z`` is the ground axis counter-clockwise from it seen from above:
    ``up x x_axis`` in a right-handed frame, ``x_axis x up`` in a left-handed
    one. Vectors are ``(axis index, sign)`` pairs.
    """

    scale: float
    up: tuple[int, float]
    handedness: str
    x_axis: tuple[int, float]
    z_axis: tuple[int, float]
    units: str


@dataclass(frozen=True)
class StepRule:
    """How a pose stream becomes steps: ``native``, ``resample`` (every ``dt`` s) or
    ``speed`` (resampled, standing still before the start and after the end trimmed)."""

    rule: str
    dt: float | None = None
    min_speed: float | None = None


@dataclass(frozen=True)
class RoleMap:
    """Where one thing lies in the recording: a topic, and field paths in its messages."""

    name: str  # the map's key: walker, targets, obstacles, path, choices
    topic: str
    time: str = "log_time"
    items: str | None = None
    where: tuple[tuple[str, Any], ...] = ()
    fields: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class LabelSource:
    """Where a label (subject, trial, condition) comes from: exactly one of a topic's
    field, a metadata record's key, a capture group of the file name, or a value."""

    label: str
    topic: str | None = None
    field: str | None = None
    metadata: str | None = None
    key: str | None = None
    name: re.Pattern | None = None
    value: str | None = None


@dataclass(frozen=True)
class WalkwayMap:
    """A map of a walkway recording (``kind = "walkway"``)."""

    path: Path
    frame: Frame
    steps: StepRule
    walker: RoleMap
    heading: str  # "quaternion" or "yaw"
    yaw_unit: str
    forward: tuple[int, float]
    scene: dict[str, RoleMap]  # targets, obstacles, path (targets, obstacles optional)
    labels: dict[str, LabelSource]
    conditions: dict[str, str]
    kind: str = "walkway"


@dataclass(frozen=True)
class ChoiceMap:
    """A map of a choice-task recording (``kind = "choice"``)."""

    path: Path
    choices: RoleMap  # fields: choice, reward, and optionally block, trial
    labels: dict[str, LabelSource]
    arms: int | tuple[str, ...] | None
    kind: str = "choice"


class _Table:
    """One TOML table with the map's path, its dotted name, and the keys used so far."""

    def __init__(self, data: Any, where: str, path: Path):
        self.path = path
        self.where = where
        if not isinstance(data, dict):
            raise self.error(f"expected a table, found {_kind(data)}")
        self.data = data
        self.used: set[str] = set()

    def error(self, message: str, key: str | None = None) -> LogFormatError:
        name = self.where if key is None else (f"{self.where}.{key}" if self.where else key)
        return LogFormatError(self.path, message, field=name or None)

    def get(self, key: str, default: Any = None, *, kind: type | tuple = str,
            required: bool = False) -> Any:
        self.used.add(key)
        if key not in self.data:
            if required:
                raise self.error("missing; " + _REQUIRED_HINT.get(key, "it is required"), key)
            return default
        value = self.data[key]
        if isinstance(value, bool) and kind is not bool:
            raise self.error(f"expected {_kind_name(kind)}, found {value!r}", key)
        if not isinstance(value, kind):
            raise self.error(f"expected {_kind_name(kind)}, found {_kind(value)} {value!r}", key)
        return value

    def table(self, key: str, *, required: bool = False) -> _Table | None:
        self.used.add(key)
        if key not in self.data:
            if required:
                raise self.error("missing table; " + _REQUIRED_HINT.get(key, "it is required"),
                                 key)
            return None
        return _Table(self.data[key], f"{self.where}.{key}" if self.where else key, self.path)

    def done(self) -> None:
        """Refuse keys the map does not know (a typo would otherwise be ignored)."""
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            known = ", ".join(sorted(self.used))
            raise self.error(f"unknown key(s) {', '.join(unknown)}; known here: {known}",
                             unknown[0])


_REQUIRED_HINT = {
    "kind": 'expected kind = "walkway" or kind = "choice"',
    "topic": "name the topic that holds it",
    "walker": "the walker's pose: [walker] topic, position and orientation or yaw",
    "path": "the walkway's path: [path] topic and points",
    "position": "the field path of a point with x, y, z fields (or a list of 3 numbers)",
    "points": "the field path of a list of points",
    "choices": "the choices: [choices] topic, choice and reward field paths",
    "choice": "the field path of the choice",
    "reward": "the field path of the reward",
    "labels": "where the subject (and trial, condition) come from",
    "subject": 'e.g. subject = { metadata = "session", key = "subject" }',
    "forward": "the walker's body axis that points where it faces at zero rotation (x in "
    "ROS and Foxglove, z in Unity; a sign is allowed, -y)",
}


def _kind(value: Any) -> str:
    return {dict: "a table", list: "a list", str: "a string", bool: "a boolean",
            int: "an integer", float: "a number"}.get(type(value), type(value).__name__)


def _kind_name(kind: type | tuple) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join(_kind(k()) if k is not dict else "a table" for k in kinds)


def _axis(text: str, table: _Table, key: str) -> tuple[int, float]:
    t = text.strip().lower()
    sign = -1.0 if t.startswith("-") else 1.0
    t = t.lstrip("+-")
    if t not in AXES:
        raise table.error(f"expected an axis x, y or z (with an optional sign, -y), found "
                          f"{text!r}", key)
    return AXES.index(t), sign


def field_path(text: str, table: _Table, key: str, *, wildcard: bool = False) -> str:
    """Check a field path ``a.b[0].c`` (``[*]`` only where ``wildcard``)."""
    parts = text.split(".")
    if not text or not all(_PATH_PART.match(p) for p in parts):
        raise table.error(f"{text!r} is not a field path; expected names joined by dots, "
                          "with [N] to index a list (e.g. pose.position, markers[0].points)",
                          key)
    if "[*]" in text and not wildcard:
        raise table.error(f"{text!r}: [*] is only for 'items' (a list of items)", key)
    return text


def _frame(t: _Table | None, path: Path) -> Frame:
    if t is None:
        t = _Table({}, "frame", path)
    units = t.get("units", "m")
    if units not in UNITS:
        raise t.error(f"expected m, cm or mm, found {units!r}", "units")
    up = _axis(t.get("up", "y"), t, "up")
    hand = t.get("handedness", "left" if "up" not in t.data else None)
    if hand is None:
        raise t.error('missing; with up given, say handedness = "right" (ROS, Foxglove) or '
                      '"left" (Unity)', "handedness")
    if hand not in ("left", "right"):
        raise t.error(f'expected "right" or "left", found {hand!r}', "handedness")
    first = next(i for i in range(3) if i != up[0])
    x_axis = _axis(t.get("x", AXES[first]), t, "x")
    if x_axis[0] == up[0]:
        raise t.error(f"the walkway's x axis cannot be the up axis ({AXES[up[0]]})", "x")
    t.done()
    # z = up x X (right-handed) or X x up (left-handed), each a signed unit axis
    u, x = up[0], x_axis[0]
    k = 3 - u - x
    cyclic = (u + 1) % 3 == x  # (u, x, k) in cyclic order: u x x = +k
    s = (1.0 if cyclic else -1.0) * up[1] * x_axis[1] * (1.0 if hand == "right" else -1.0)
    return Frame(UNITS[units], up, hand, x_axis, (k, s), units)


def _steps(t: _Table | None, path: Path) -> StepRule:
    if t is None:
        return StepRule("native")
    rule = t.get("rule", required=True)
    if rule not in STEP_RULES:
        raise t.error(f"expected native, resample or speed, found {rule!r}", "rule")
    dt = min_speed = None
    if rule in ("resample", "speed"):
        dt = float(t.get("dt", kind=(int, float), required=True))
        if not (math.isfinite(dt) and dt > 0):
            raise t.error(f"expected a positive number of seconds, found {dt!r}", "dt")
    if rule == "speed":
        min_speed = float(t.get("min_speed", kind=(int, float), required=True))
        if not (math.isfinite(min_speed) and min_speed > 0):
            raise t.error(f"expected a positive speed (m/s), found {min_speed!r}", "min_speed")
    t.done()
    return StepRule(rule, dt, min_speed)


def _role(t: _Table, name: str, fields: dict[str, bool], *, lists: bool = True) -> RoleMap:
    """A role's topic, time, items, where and the field paths ``fields`` (name -> required)."""
    topic = t.get("topic", required=True)
    time = t.get("time", "log_time")
    if time not in _TIME_WORDS:
        field_path(time, t, "time")
    items = t.get("items") if lists else None
    if items is not None:
        field_path(items, t, "items", wildcard=True)
    where: list[tuple[str, Any]] = []
    w = t.table("where") if lists else None
    if w is not None:
        for key, value in w.data.items():
            field_path(key, w, key)
            if isinstance(value, bool) or not isinstance(value, str | int | float):
                raise w.error(f"expected a string or a number to compare with, found "
                              f"{_kind(value)}", key)
            where.append((key, value))
            w.used.add(key)
    got = {}
    for key, required in fields.items():
        value = t.get(key, required=required)
        if value is not None:
            got[key] = field_path(value, t, key)
    return RoleMap(name, topic, time, items, tuple(where), got)


def _label(value: Any, t: _Table, label: str) -> LabelSource:
    if isinstance(value, str | int) and not isinstance(value, bool):
        return LabelSource(label, value=str(value))
    src = _Table(value, f"{t.where}.{label}", t.path)
    ways = [k for k in ("topic", "metadata", "name", "value") if k in src.data]
    if len(ways) != 1:
        raise src.error("expected exactly one of topic (with field), metadata (with key), "
                        f"name (a regular expression of the file name) or value; found "
                        f"{', '.join(ways) or 'none'}")
    way = ways[0]
    if way == "topic":
        out = LabelSource(label, topic=src.get("topic"),
                          field=field_path(src.get("field", required=True), src, "field"))
    elif way == "metadata":
        out = LabelSource(label, metadata=src.get("metadata"), key=src.get("key", required=True))
    elif way == "name":
        text = src.get("name")
        try:
            rx = re.compile(text)
        except re.error as exc:
            raise src.error(f"{text!r} is not a regular expression ({exc})", "name") from None
        if rx.groups < 1:
            raise src.error(f"{text!r} has no (group): the label is its first group "
                            f"(or the group named {label})", "name")
        out = LabelSource(label, name=rx)
    else:
        out = LabelSource(label, value=str(src.get("value", kind=(str, int))))
    src.done()
    return out


def _labels(t: _Table | None, allowed: tuple[str, ...], path: Path) -> dict[str, LabelSource]:
    if t is None:
        raise LogFormatError(path, "missing table; " + _REQUIRED_HINT["labels"],
                             field="labels")
    out = {}
    for label in allowed:
        if label in t.data:
            t.used.add(label)
            out[label] = _label(t.data[label], t, label)
    return out


def _walkway(top: _Table, path: Path) -> WalkwayMap:
    frame = _frame(top.table("frame"), path)
    steps = _steps(top.table("steps"), path)
    w = top.table("walker", required=True)
    assert w is not None
    walker = _role(w, "walker", {"position": True, "orientation": False, "yaw": False},
                   lists=False)
    has_q, has_yaw = "orientation" in walker.fields, "yaw" in walker.fields
    if has_q == has_yaw:
        raise w.error("give the heading as exactly one of orientation (a quaternion with x, y, "
                      "z, w fields) or yaw (an angle about the up axis)",
                      "yaw" if has_yaw else "orientation")
    yaw_unit = w.get("yaw_unit", "deg" if has_yaw else None)
    if has_yaw and yaw_unit not in ANGLE_UNITS:
        raise w.error(f"expected deg or rad, found {yaw_unit!r}", "yaw_unit")
    if has_q and yaw_unit is not None:
        raise w.error("yaw_unit is for a yaw field, not a quaternion", "yaw_unit")
    forward = _axis(w.get("forward", required=True), w, "forward")
    if forward[0] == frame.up[0]:
        raise w.error(f"the walker's forward axis cannot be the up axis ({AXES[frame.up[0]]})",
                      "forward")
    w.done()
    scene = {}
    for name, fields in (("targets", {"position": True}), ("obstacles", {"position": True}),
                         ("path", {"points": True})):
        t = top.table(name, required=name == "path")
        if t is None:
            continue
        scene[name] = _role(t, name, fields)
        t.done()
    lt = top.table("labels")
    labels = _labels(lt, LABELS_WALKWAY, path)
    conditions: dict[str, str] = {}
    if lt is not None:
        c = lt.table("conditions")
        if c is not None:
            for key, value in c.data.items():
                c.used.add(key)
                if value not in ("none", "obst", "targ", "both"):
                    raise c.error(f"expected none, obst, targ or both, found {value!r}", key)
                conditions[str(key)] = value
        lt.done()
    for label in LABELS_WALKWAY:
        if label not in labels:
            raise LogFormatError(path, "missing; " + _LABEL_HINT[label], field=f"labels.{label}")
    return WalkwayMap(path, frame, steps, walker, "quaternion" if has_q else "yaw",
                      yaw_unit or "deg", forward, scene, labels, conditions)


_LABEL_HINT = {
    "subject": 'e.g. subject = { metadata = "session", key = "subject" }',
    "trial": 'e.g. trial = { name = "_(\\\\d+)\\\\.mcap$" }, or { topic = "/trial", '
    'field = "number" } (each message starts a trial)',
    "condition": 'e.g. condition = { metadata = "session", key = "condition" }: one of none, '
    "obst, targ, both (or 1-4, the .data files' TASK codes; [labels.conditions] translates "
    "others)",
}


def _choice(top: _Table, path: Path) -> ChoiceMap:
    c = top.table("choices", required=True)
    assert c is not None
    role = _role(c, "choices", {"choice": True, "reward": True, "block": False, "trial": False},
                 lists=False)
    arms_raw = c.get("arms", kind=(int, list))
    arms: int | tuple[str, ...] | None = None
    if isinstance(arms_raw, int):
        if arms_raw < 2:
            raise c.error(f"{arms_raw}: a bandit needs at least two arms", "arms")
        arms = arms_raw
    elif isinstance(arms_raw, list):
        names = tuple(str(x) for x in arms_raw)
        if len(names) < 2 or len(set(names)) < len(names):
            raise c.error("expected two or more distinct labels, in code order", "arms")
        arms = names
    c.done()
    lt = top.table("labels")
    labels = _labels(lt, LABELS_CHOICE, path)
    if lt is not None:
        lt.done()
    if "subject" not in labels:
        raise LogFormatError(path, "missing; " + _LABEL_HINT["subject"], field="labels.subject")
    return ChoiceMap(path, role, labels, arms)


def read_map(path: str | Path) -> WalkwayMap | ChoiceMap:
    """Parse and check a recording map (TOML).

    Parameters
    ----------
    path : str or Path
        The map file (``docs/log-format.md``, "Foreign recordings").

    Returns
    -------
    WalkwayMap or ChoiceMap

    Raises
    ------
    modfit.errors.LogFormatError
        For a missing file, TOML that does not parse (with its line), an
        unknown or missing key, or a value of the wrong kind (naming the key).
    """
    p = Path(path)
    if not p.is_file():
        raise LogFormatError(p, "no such map file; expected a TOML file (docs/log-format.md, "
                             "'Foreign recordings')")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise LogFormatError(p, f"not UTF-8 text ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise LogFormatError(p, f"not TOML: {exc}") from None
    top = _Table(data, "", p)
    kind = top.get("kind", required=True)
    if kind == "walkway":
        out: WalkwayMap | ChoiceMap = _walkway(top, p)
    elif kind == "choice":
        out = _choice(top, p)
    else:
        raise top.error(f'expected "walkway" or "choice", found {kind!r}', "kind")
    top.done()
    return out
