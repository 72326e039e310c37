"""The MCAP file of a behaviour log.

Layout (``docs/log-format.md``): profile ``"modfit"``; a metadata record
``"modfit"`` whose values are JSON strings of the :class:`LogMeta` fields
(plus ``columns``, the step columns in order, and ``n_steps``); channel
``/steps`` (schema ``modfit.Step``, JSON) with one message per step; channel
``/episodes`` (schema ``modfit.Episode``, JSON) with one message per episode,
written just before the episode's first step. ``log_time`` is the running
step index. Small chunks, so a file cut off mid-recording loses little, and
the reader is the sequential (non-seeking) one, so it can say where a cut
file ends.
"""

from __future__ import annotations

import dataclasses
import json
import os
import struct
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd
from mcap.decoder import DecoderFactory
from mcap.exceptions import EndOfFile, InvalidMagic
from mcap.records import Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from modfit.common import modfit_version
from modfit.errors import LogFormatError
from modfit.formats.atomic import atomic_write
from modfit.formats.log import BehaviourLog, LogMeta
from modfit.formats.validate import STR_DTYPE, canonical_columns, is_info

PROFILE = "modfit"
METADATA_NAME = "modfit"
STEPS_TOPIC = "/steps"
EPISODES_TOPIC = "/episodes"
STEP_SCHEMA = "modfit.Step"
EPISODE_SCHEMA = "modfit.Episode"
CHUNK_SIZE = 64 * 1024
MAGIC = b"\x89MCAP0\r\n"
STEP_UNIT = "/steps message"


class JsonDecoderFactory(DecoderFactory):
    """Decodes messages whose encoding is ``"json"`` (the mcap package has none built in)."""

    def decoder_for(
        self, message_encoding: str, schema: Schema | None
    ) -> Callable[[bytes], Any] | None:
        if message_encoding == "json":
            return lambda data: json.loads(data.decode("utf-8"))
        return None


# --------------------------------------------------------------------------- writing
def _step_schema(log: BehaviourLog) -> dict:
    types = {"str": "string", "int": "integer", "float": "number"}
    present = set(log.steps.columns)
    props = {
        c.name: {"type": types[c.kind]} for c in canonical_columns(log.meta) if c.name in present
    }
    required = [c.name for c in canonical_columns(log.meta) if c.nonempty]
    return {
        "title": STEP_SCHEMA,
        "description": "One step of a modfit behaviour log (docs/log-format.md); "
        "empty fields are left out.",
        "type": "object",
        "properties": props,
        "patternProperties": {"^info_": {"type": ["number", "string"]}},
        "required": required,
        "additionalProperties": False,
    }


_EPISODE_JSON_SCHEMA = {
    "title": EPISODE_SCHEMA,
    "description": "First step of an episode of a modfit behaviour log.",
    "type": "object",
    "properties": {
        "subject": {"type": "string"},
        "episode": {"type": "integer"},
        "condition": {"type": "string"},
        "active": {"type": "string"},
        "first_step": {"type": "integer"},
    },
    "required": ["subject", "episode", "active", "first_step"],
}


def _python_column(s: pd.Series) -> list:
    """Values of a column as JSON-ready Python objects, None where missing."""
    if pd.api.types.is_float_dtype(s.dtype):
        vals = s.to_numpy(dtype=np.float64, na_value=np.nan)
        out = vals.astype(object)
        out[np.isnan(vals)] = None
        return out.tolist()
    if pd.api.types.is_integer_dtype(s.dtype) and not isinstance(
        s.dtype, pd.api.extensions.ExtensionDtype
    ):
        return s.to_numpy().tolist()
    obj = s.astype(object)
    out = obj.where(obj.notna(), None).tolist()
    return [v.item() if isinstance(v, np.generic) else v for v in out]


def write_mcap_log(log: BehaviourLog, path: str | os.PathLike, *, episodes: bool = True) -> None:
    """Write a log as an MCAP file, atomically.

    Parameters
    ----------
    log : BehaviourLog
        The log.
    path : str or os.PathLike
        Destination; replaced only once the whole file is written.
    episodes : bool, default True
        Also write the ``/episodes`` channel.
    """
    steps = log.steps
    cols = list(steps.columns)
    n = len(steps)
    values = [_python_column(steps[c]) for c in cols]
    meta_record = {k: json.dumps(v) for k, v in log.meta.to_json_dict().items()}
    meta_record["columns"] = json.dumps(cols)
    meta_record["n_steps"] = json.dumps(n)
    try:
        compression = CompressionType.ZSTD
        import zstandard  # noqa: F401
    except ImportError:  # pragma: no cover
        compression = CompressionType.NONE

    if n:
        subj = steps["subject"].to_numpy(dtype=object)
        ep = steps["episode"].to_numpy()
        starts = set(
            np.flatnonzero(np.r_[True, (subj[1:] != subj[:-1]) | (ep[1:] != ep[:-1])]).tolist()
        )
    else:
        starts = set()
    has_cond = "condition" in steps.columns

    with atomic_write(path, "wb") as f:
        writer = Writer(f, chunk_size=CHUNK_SIZE, compression=compression)
        try:
            writer.start(profile=PROFILE, library=f"modfit {modfit_version()}")
            writer.add_metadata(METADATA_NAME, meta_record)
            step_schema = writer.register_schema(
                STEP_SCHEMA, "jsonschema", json.dumps(_step_schema(log)).encode()
            )
            step_ch = writer.register_channel(STEPS_TOPIC, "json", step_schema)
            if episodes:
                ep_schema = writer.register_schema(
                    EPISODE_SCHEMA, "jsonschema", json.dumps(_EPISODE_JSON_SCHEMA).encode()
                )
                ep_ch = writer.register_channel(EPISODES_TOPIC, "json", ep_schema)
            dumps = json.JSONEncoder(separators=(",", ":"), ensure_ascii=False).encode
            for i, row in enumerate(zip(*values, strict=True)):
                record = {c: v for c, v in zip(cols, row, strict=True) if v is not None}
                if episodes and i in starts:
                    ep_msg = {
                        "subject": record["subject"],
                        "episode": record["episode"],
                        "active": record["active"],
                        "first_step": i,
                    }
                    if has_cond and "condition" in record:
                        ep_msg["condition"] = record["condition"]
                    writer.add_message(ep_ch, i, dumps(ep_msg).encode(), i)
                writer.add_message(step_ch, i, dumps(record).encode(), i, sequence=i)
        finally:
            writer.finish()


# --------------------------------------------------------------------------- reading
def _infer_objects(values: list) -> pd.Series:
    """Type an ``info_`` column from JSON values (None = missing)."""
    present = [v for v in values if v is not None]
    if not present:
        return pd.Series(values, dtype="float64")
    if all(isinstance(v, str) for v in present):
        return pd.Series(values, dtype=object).astype(STR_DTYPE)
    if all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        dtype = "Int64" if len(present) < len(values) else "int64"
        return pd.Series(values, dtype=object).astype(dtype)
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return pd.Series([np.nan if v is None else float(v) for v in values], dtype="float64")
    return pd.Series(values, dtype=object)


def read_mcap_log(path: str | os.PathLike, *, allow_truncated: bool = False) -> BehaviourLog:
    """Read an MCAP behaviour log.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    allow_truncated : bool, default False
        Return the complete steps of a file that was cut off (with a note
        in ``meta.notes``) instead of raising.

    Returns
    -------
    BehaviourLog

    Raises
    ------
    modfit.errors.LogFormatError
        For a file that is not MCAP, not a modfit log, cut off (naming the
        last complete step message), or whose steps break the schema
        (naming the ``/steps`` message index).
    """
    path = os.fspath(path)
    decoder_factory = JsonDecoderFactory()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    decoders: dict[int, Callable[[bytes], Any]] = {}
    meta_raw: dict[str, str] | None = None
    rows: list[dict] = []
    footer = False
    problem: str | None = None
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
        if head != MAGIC:
            raise LogFormatError(
                path, f"not an MCAP file: expected the MCAP magic bytes, found {head[:8]!r}"
            )
        f.seek(0)
        reader = StreamReader(f, validate_crcs=True)
        try:
            for record in reader.records:
                if isinstance(record, Header):
                    if record.profile != PROFILE:
                        raise LogFormatError(
                            path,
                            f"an MCAP file but not a modfit log: profile {record.profile!r}, "
                            f"expected {PROFILE!r}",
                        )
                elif isinstance(record, Metadata) and record.name == METADATA_NAME:
                    meta_raw = dict(record.metadata)
                elif isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels.get(record.channel_id)
                    if channel is None:
                        raise LogFormatError(
                            path,
                            f"message on unknown channel {record.channel_id}",
                            row=len(rows),
                            unit=STEP_UNIT,
                        )
                    if channel.topic != STEPS_TOPIC:
                        continue
                    decoder = decoders.get(channel.id)
                    if decoder is None:
                        decoder = decoder_factory.decoder_for(
                            channel.message_encoding, schemas.get(channel.schema_id)
                        )
                        if decoder is None:
                            raise LogFormatError(
                                path,
                                f"channel {STEPS_TOPIC}: message encoding "
                                f"{channel.message_encoding!r}, expected 'json'",
                            )
                        decoders[channel.id] = decoder
                    try:
                        msg = decoder(record.data)
                    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                        problem = f"message {len(rows)} does not decode ({exc})"
                        break
                    if not isinstance(msg, dict):
                        raise LogFormatError(
                            path, "expected a JSON object", row=len(rows), unit=STEP_UNIT
                        )
                    rows.append(msg)
                elif isinstance(record, Footer):
                    footer = True
        except LogFormatError:
            raise
        except InvalidMagic:
            problem = "the file does not end with the MCAP magic bytes"
        except (EndOfFile, struct.error):
            problem = "the file ends inside a record"
        except Exception as exc:  # any other failure to parse means a damaged file
            problem = f"{type(exc).__name__}: {exc}".rstrip(": ")
    if meta_raw is None:
        if problem is not None or not footer:
            raise LogFormatError(
                path,
                f"truncated before the {METADATA_NAME!r} metadata record (no step messages "
                f"read); expected an MCAP footer ({problem or 'the file ends early'})",
            )
        raise LogFormatError(
            path, f"an MCAP file but not a modfit log: no {METADATA_NAME!r} metadata record"
        )
    try:
        fields = {k: json.loads(v) for k, v in meta_raw.items()}
    except json.JSONDecodeError as exc:
        raise LogFormatError(path, f"metadata record {METADATA_NAME!r}: not JSON ({exc})") from None
    columns = fields.pop("columns", None)
    n_steps = fields.pop("n_steps", None)
    meta = LogMeta.from_json_dict(fields, path=path)
    if problem is not None or not footer:
        total = f"{n_steps}" if isinstance(n_steps, int) else "an unknown number"
        last = f"after message {len(rows) - 1}" if rows else "before the first message"
        detail = f" ({problem})" if problem else ""
        msg = f"truncated {last} of {total} /steps messages; expected an MCAP footer{detail}"
        if not allow_truncated:
            raise LogFormatError(
                path, msg + f"; to keep the {len(rows)} complete steps: modfit convert "
                "--allow-truncated (or read_mcap_log(..., allow_truncated=True))"
            )
        meta = dataclasses.replace(
            meta, notes=(*meta.notes, f"read from a damaged file: {msg}; {len(rows)} steps kept")
        )
    elif isinstance(n_steps, int) and n_steps != len(rows):
        raise LogFormatError(
            path, f"the metadata says {n_steps} /steps messages, the file holds {len(rows)}"
        )
    return BehaviourLog(_frame(rows, columns, meta), meta, path=path, _unit=STEP_UNIT)


def _frame(rows: list[dict], columns: Any, meta: LogMeta) -> pd.DataFrame:
    order: list[str] = list(columns) if isinstance(columns, list) else []
    seen = set(order)
    for r in rows:
        for k in r:
            if k not in seen:
                seen.add(k)
                order.append(k)
    data = {}
    for c in order:
        values = [r.get(c) for r in rows]
        data[c] = _infer_objects(values) if is_info(c) else pd.Series(values, dtype=object)
    return pd.DataFrame(data, index=pd.RangeIndex(len(rows)))
