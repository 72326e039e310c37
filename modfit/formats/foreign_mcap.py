"""Messages of a foreign MCAP recording, decoded by the MCAP ecosystem's own decoder factories.

:func:`read_topics` goes through a recording once, sequentially (the same
damage-aware scan as modfit's own MCAP logs, :mod:`modfit.formats.mcap_log`:
a file cut short is told apart from one whose bytes were changed), and
decodes the messages of the topics a map names with

- ``mcap_ros2.decoder.DecoderFactory`` (message encoding ``cdr``, schema
  ``ros2msg``; the ``mcap-ros2-support`` package),
- ``mcap_protobuf.decoder.DecoderFactory`` (``protobuf``; ``mcap-protobuf-support``),
- JSON (``json``; built in).

The first two are the optional extra ``modfit[recordings]``; a recording
that needs one that is missing is refused with the install command.
:func:`get_path` walks a field path (``pose.position.x``, ``markers[0]``)
through any of the three kinds of decoded message, naming the topic, the
message index and the path where it fails.
"""

from __future__ import annotations

import json
import numbers
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from modfit.errors import LogFormatError, UserError
from modfit.formats.mcap_log import JsonDecoderFactory, _Damage, scan_mcap

__all__ = ["EXTRA", "Recording", "TopicMessages", "get_path", "read_topics"]

EXTRA = 'pip install "modfit[recordings]"'
_FACTORIES = {
    "cdr": ("mcap_ros2.decoder", "mcap-ros2-support", "ROS 2"),
    "protobuf": ("mcap_protobuf.decoder", "mcap-protobuf-support", "protobuf"),
}


@dataclass
class TopicMessages:
    """The decoded messages of one topic, in file order, with their log and publish times (ns)."""

    topic: str
    schema: str = ""
    messages: list = field(default_factory=list)
    log_time: list = field(default_factory=list)
    publish_time: list = field(default_factory=list)


@dataclass
class Recording:
    """What :func:`read_topics` read: the topics asked for, the metadata records, notes."""

    path: str
    topics: dict[str, TopicMessages]
    metadata: dict[str, dict[str, str]]
    all_topics: dict[str, str]  # every channel's topic -> its schema name
    truncated: str | None = None  # why the file ends early (read up to the cut)


def _factory(encoding: str, path: str, topic: str):
    """The decoder factory of ``encoding``; refused with the install line if missing."""
    if encoding == "json":
        return JsonDecoderFactory()
    if encoding not in _FACTORIES:
        raise LogFormatError(
            path, f"topic {topic!r}: message encoding {encoding!r} has no decoder in modfit; "
            "it reads cdr (ROS 2), protobuf and json recordings")
    module, package, what = _FACTORIES[encoding]
    try:
        mod = __import__(module, fromlist=["DecoderFactory"])
    except ImportError:
        raise UserError(
            f"{path}: topic {topic!r} is {what} ({encoding!r} messages), whose decoder "
            f"({package}) is not installed: {EXTRA}") from None
    return mod.DecoderFactory()


def _decoder(channel, schema, path: str, factories: dict) -> Callable[[bytes], Any]:
    enc = channel.message_encoding
    if enc not in factories:
        factories[enc] = _factory(enc, path, channel.topic)
    name = schema.name if schema is not None else "(no schema)"
    try:
        dec = factories[enc].decoder_for(enc, schema)
    except Exception as exc:
        text = " ".join(str(exc).split())[:200]
        raise LogFormatError(
            path, f"topic {channel.topic!r}: its schema {name!r} does not parse "
            f"({type(exc).__name__}: {text})") from None
    if dec is None:
        senc = schema.encoding if schema is not None else "none"
        raise LogFormatError(
            path, f"topic {channel.topic!r}: no decoder for message encoding {enc!r} with "
            f"schema encoding {senc!r} (schema {name!r}); expected cdr with ros2msg, protobuf "
            "with protobuf, or json")
    return dec


def read_topics(path: str | os.PathLike, topics: Iterable[str], *,
                allow_truncated: bool = False) -> Recording:
    """Decode every message of ``topics`` in an MCAP recording.

    Parameters
    ----------
    path : str or os.PathLike
        The recording.
    topics : iterable of str
        The topics to decode (others are skipped undecoded).
    allow_truncated : bool, default False
        For a file that really ends early (cut off before its footer): keep
        the messages of its complete chunks (``Recording.truncated`` says
        where it ends) instead of refusing it. A file of full length that
        does not parse is corrupted and refused whatever this says.

    Raises
    ------
    modfit.errors.LogFormatError
        For a file that is not MCAP, cut short (without ``allow_truncated``),
        corrupted, with a message encoding no decoder reads, a schema that
        does not parse, or a message that does not decode (naming its topic
        and index).
    modfit.errors.UserError
        For a ROS 2 or protobuf recording without the decoder installed
        (``pip install "modfit[recordings]"``).
    """
    path = os.fspath(path)
    wanted = set(topics)
    out = {t: TopicMessages(t) for t in wanted}
    schemas: dict = {}
    channels: dict = {}
    decoders: dict[int, Callable[[bytes], Any]] = {}
    factories: dict = {}
    metadata: dict[str, dict[str, str]] = {}

    def visit(record, offset: int, chunk: int | None) -> None:
        kind = type(record).__name__
        if kind == "Schema":
            schemas[record.id] = record
        elif kind == "Channel":
            channels[record.id] = record
        elif kind == "Metadata":
            metadata[record.name] = dict(record.metadata)
        elif kind == "Message":
            ch = channels.get(record.channel_id)
            if ch is None:
                raise _Damage(f"a message on channel {record.channel_id}, which was "
                              "never declared", offset, chunk, content=True)
            if ch.topic not in wanted:
                return
            dec = decoders.get(ch.id)
            if dec is None:
                dec = _decoder(ch, schemas.get(ch.schema_id), path, factories)
                decoders[ch.id] = dec
            tm = out[ch.topic]
            try:
                msg = dec(record.data)
            except Exception as exc:
                text = " ".join(str(exc).split())[:160]
                raise LogFormatError(
                    path, f"does not decode ({type(exc).__name__}: {text})",
                    row=len(tm.messages), unit=f"topic {ch.topic!r} message") from None
            if not tm.schema:
                s = schemas.get(ch.schema_id)
                tm.schema = s.name if s is not None else ""
            tm.messages.append(msg)
            tm.log_time.append(int(record.log_time))
            tm.publish_time.append(int(record.publish_time))

    end = scan_mcap(path, visit)
    if end.corrupted:
        where, why = end.where_why()
        raise LogFormatError(
            path, f"corrupted at {where}: {why}; the file has its full length (it ends with "
            "the MCAP magic bytes), so bytes inside it were changed; restore it from a copy")
    cut = None
    if end.truncated:
        n_read = sum(len(tm.messages) for tm in out.values())
        detail = f" ({end.damage.what})" if end.damage is not None else ""
        cut = (f"truncated: the file ends early, at byte {end.size}, without an MCAP footer"
               f"{detail}; {n_read} messages of the mapped topics read before the cut")
        if not allow_truncated:
            raise LogFormatError(
                path, cut + "; to read it up to the cut: --allow-truncated (or "
                "allow_truncated=True)")
    all_topics = {}
    for ch in channels.values():
        s = schemas.get(ch.schema_id)
        all_topics[ch.topic] = s.name if s is not None else ""
    return Recording(path, out, metadata, all_topics, cut)


# --------------------------------------------------------------------------- field paths
_MISSING = object()


def _fields_of(obj: Any) -> list[str]:
    if isinstance(obj, dict):
        return [str(k) for k in obj]
    desc = getattr(obj, "DESCRIPTOR", None)
    if desc is not None and hasattr(desc, "fields_by_name"):
        return list(desc.fields_by_name)
    slots = _slots(obj)
    if slots:
        return slots
    if hasattr(obj, "__dict__"):
        return [k for k in vars(obj) if not k.startswith("_")]
    return []


def _slots(obj: Any) -> list[str]:
    """The fields of a ROS 2 message as ``mcap_ros2`` decodes it (a class with ``__slots__``)."""
    slots = getattr(type(obj), "__slots__", ())
    return [str(k) for k in slots if not str(k).startswith("_")] if isinstance(
        slots, list | tuple) else []


def _attr(obj: Any, name: str) -> Any:
    if isinstance(obj, dict):
        return obj.get(name, _MISSING)
    desc = getattr(obj, "DESCRIPTOR", None)
    if desc is not None and hasattr(desc, "fields_by_name"):
        return getattr(obj, name) if name in desc.fields_by_name else _MISSING
    if name.startswith("_"):
        return _MISSING
    slots = _slots(obj)
    if slots:
        return getattr(obj, name) if name in slots else _MISSING
    if hasattr(obj, "__dict__"):
        return vars(obj).get(name, _MISSING)
    return _MISSING


def is_list(obj: Any) -> bool:
    """A list of a decoded message (JSON list, ROS 2 sequence, protobuf repeated field)."""
    return not isinstance(obj, str | bytes | dict) and hasattr(obj, "__len__") and hasattr(
        obj, "__getitem__") and not hasattr(obj, "DESCRIPTOR") and not hasattr(obj, "__dict__") \
        and not _slots(obj)


class PathError(Exception):
    """A field path that does not lead anywhere in a message (``where``: the part it failed at)."""

    def __init__(self, message: str):
        super().__init__(message)


def get_path(obj: Any, path: str) -> Any:
    """The value at field path ``path`` (``a.b[0].c``) of a decoded message.

    Raises
    ------
    PathError
        Naming the part that does not exist (with the fields there are) or
        the index out of range. ``[*]`` gives every element (a list).
    """
    cur = [obj]
    star = False
    done = ""
    for part in path.split("."):
        name, _, rest = part.partition("[")
        indices = [i.rstrip("]") for i in rest.split("[")] if rest else []
        nxt = []
        for o in cur:
            v = _attr(o, name)
            if v is _MISSING:
                have = ", ".join(_fields_of(o)[:12]) or "none"
                at = f" in {done!r}" if done else ""
                raise PathError(f"no field {name!r}{at} (the fields there: {have})")
            nxt.append(v)
        cur = nxt
        done = f"{done}.{name}" if done else name
        for ix in indices:
            nxt = []
            for o in cur:
                if not is_list(o):
                    raise PathError(f"{done!r} is not a list, so [{ix}] does not apply")
                if ix == "*":
                    nxt.extend(list(o))
                    star = True
                else:
                    k = int(ix)
                    if k >= len(o):
                        raise PathError(f"{done}[{k}]: the list has {len(o)} element(s)")
                    nxt.append(o[k])
            cur = nxt
            done = f"{done}[{ix}]"
    return cur if star else cur[0]


def as_number(value: Any, what: str) -> float:
    """A finite number (a boolean, a string or NaN is refused with ``PathError``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        shown = json.dumps(value) if isinstance(value, str | int | float | bool | None) else (
            type(value).__name__)
        raise PathError(f"{what}: expected a number, found {shown[:60]}")
    x = float(value)
    if x != x or x in (float("inf"), float("-inf")):
        raise PathError(f"{what}: expected a finite number, found {x}")
    return x


def as_list(value: Any, what: str) -> list:
    if not is_list(value):
        raise PathError(f"{what}: expected a list, found {type(value).__name__}")
    return list(value)
