"""A foreign recording's mapped topics: opened, their clocks checked, labels looked up.

What :mod:`modfit.formats.recording_log` (walkway trials) and
:mod:`modfit.formats.recording_choice` (choice tasks) share: the recordings
at a path, the topics a map reads (each must be in the recording), each
message's time by the map's ``time`` (a clock going backwards is refused),
and the subject, trial and condition labels (a topic, the file's metadata,
its name, or a value). Refusals name the file, topic, message index and
field path.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from modfit.errors import LogFormatError
from modfit.formats.foreign_mcap import PathError, Recording, as_number, get_path, read_topics
from modfit.formats.recording_map import ChoiceMap, LabelSource, RoleMap, WalkwayMap

__all__ = ["label_value", "mapped_topics", "message_times", "open_recording", "recording_files",
           "refusal"]


def recording_files(path: str | os.PathLike) -> list[Path]:
    """The ``.mcap`` recordings at ``path``: the file, or a folder's ``*.mcap`` (else
    ``*/*.mcap``), sorted by name."""
    p = Path(path)
    if p.is_file():
        return [p]
    if not p.is_dir():
        raise LogFormatError(p, "no such file or folder; expected an MCAP recording or a "
                             "folder of them")
    files = sorted(p.glob("*.mcap")) or sorted(p.glob("*/*.mcap"))
    if not files:
        raise LogFormatError(p, "no .mcap recordings in this folder or its subfolders")
    return files


def refusal(rec_path, role: RoleMap | None, k: int | None, key: str | None, message: str,
         topic: str | None = None) -> LogFormatError:
    t = topic if topic is not None else (role.topic if role is not None else None)
    unit = f"topic {t!r} message" if t is not None else "message"
    if k is None and t is not None:
        message = f"topic {t!r}: {message}"
    return LogFormatError(rec_path, message, row=k, field=key, unit=unit)


def message_times(rec: Recording, role: RoleMap) -> np.ndarray:
    """Each message's time (int64 ns) by the role's ``time``; clocks going back are refused."""
    tm = rec.topics[role.topic]
    if role.time in ("log_time", "publish_time"):
        t = np.asarray(getattr(tm, role.time), dtype=np.int64)
    else:
        out = []
        for k, msg in enumerate(tm.messages):
            try:
                v = get_path(msg, role.time)
                out.append(stamp_ns(v, role.time))
            except PathError as exc:
                raise refusal(rec.path, role, k, role.time, str(exc)) from None
        t = np.asarray(out, dtype=np.int64)
    strict = role.name == "walker"
    bad = np.flatnonzero(np.diff(t) <= 0 if strict else np.diff(t) < 0)
    if bad.size:
        k = int(bad[0]) + 1
        how = "goes backwards" if t[k] < t[k - 1] else "does not advance"
        raise refusal(rec.path, role, k, role.time,
                   f"the clock {how}: {t[k] / 1e9:.9f} s after {t[k - 1] / 1e9:.9f} s at "
                   f"message {k - 1}" + ("; every walker message needs its own, later time"
                                         if strict else ""))
    return t


def stamp_ns(v, what: str) -> int:
    """A time as int ns: a ROS Time (sec, nanosec), a protobuf Timestamp (seconds, nanos) or
    a number of seconds."""
    for sec, nsec in (("sec", "nanosec"), ("seconds", "nanos")):
        try:
            s = get_path(v, sec)
            n = get_path(v, nsec)
        except PathError:
            continue
        return int(as_number(s, sec)) * 1_000_000_000 + int(as_number(n, nsec))
    return int(round(as_number(v, what) * 1e9))


def as_text(v) -> str:
    if isinstance(v, float) and v.is_integer():
        return str(int(v))
    return str(v)


def label_value(rec: Recording, src: LabelSource, at: int | None, where: str) -> str:
    """The label's value in the recording (a topic's latest message at or before ``at``)."""
    key = f"labels.{src.label}"
    if src.value is not None:
        return src.value
    if src.metadata is not None:
        record = rec.metadata.get(src.metadata)
        if record is None:
            have = ", ".join(sorted(rec.metadata)) or "none"
            raise LogFormatError(rec.path, f"no metadata record {src.metadata!r} (its records: "
                                 f"{have})", field=key)
        if src.key not in record:
            raise LogFormatError(rec.path, f"metadata record {src.metadata!r} has no key "
                                 f"{src.key!r} (its keys: {', '.join(sorted(record))})",
                                 field=key)
        return str(record[src.key])
    if src.name is not None:
        name = Path(rec.path).name
        found = src.name.search(name)
        if not found:
            raise LogFormatError(rec.path, f"the file name {name!r} does not match "
                                 f"{src.name.pattern!r}", field=key)
        group = src.label if src.label in src.name.groupindex else 1
        return found.group(group)
    assert src.topic is not None and src.field is not None
    tm = rec.topics[src.topic]
    times = np.asarray(tm.log_time, dtype=np.int64)
    k = len(times) - 1 if at is None else int(np.searchsorted(times, at, side="right")) - 1
    if k < 0:
        raise refusal(rec.path, None, None, key, f"no message at or before {where}",
                   topic=src.topic)
    try:
        v = get_path(tm.messages[k], src.field)
    except PathError as exc:
        raise refusal(rec.path, None, k, src.field, str(exc), topic=src.topic) from None
    if isinstance(v, bool) or not isinstance(v, str | int | float):
        raise refusal(rec.path, None, k, src.field, f"expected a text or a number for the "
                   f"{src.label}, found {type(v).__name__}", topic=src.topic)
    return as_text(v)


def mapped_topics(m: WalkwayMap | ChoiceMap) -> dict[str, str]:
    """Every topic the map reads -> the map key that names it."""
    out: dict[str, str] = {}
    roles = [m.walker, *m.scene.values()] if isinstance(m, WalkwayMap) else [m.choices]
    for r in roles:
        out.setdefault(r.topic, f"{r.name}.topic")
    for src in m.labels.values():
        if src.topic is not None:
            out.setdefault(src.topic, f"labels.{src.label}.topic")
    return out


def open_recording(path: Path, m: WalkwayMap | ChoiceMap, allow_truncated: bool) -> Recording:
    """Decode the topics ``m`` reads; a topic the recording does not have is refused."""
    topics = mapped_topics(m)
    rec = read_topics(path, topics, allow_truncated=allow_truncated)
    for topic, key in topics.items():
        if topic not in rec.all_topics:
            have = ", ".join(sorted(rec.all_topics)) or "none"
            raise LogFormatError(path, f"the map's {key} {topic!r} is not in the recording "
                                 f"(its topics: {have})", field=key)
    return rec
