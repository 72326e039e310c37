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
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from mcap.decoder import DecoderFactory
from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from modfit.common import modfit_version
from modfit.errors import LogFormatError
from modfit.formats.atomic import atomic_write
from modfit.formats.info_columns import infer_json
from modfit.formats.log import BehaviourLog, LogMeta
from modfit.formats.mcap_scan import MAGIC, ScanEnd, _Damage, scan_mcap
from modfit.formats.validate import canonical_columns, is_info

if TYPE_CHECKING:
    import pandas as pd

# the scan lives in mcap_scan; foreign recordings import it from here
__all__ = ["MAGIC", "JsonDecoderFactory", "ScanEnd", "_Damage", "read_mcap_log", "scan_mcap",
           "write_mcap_log"]

PROFILE = "modfit"
METADATA_NAME = "modfit"
STEPS_TOPIC = "/steps"
EPISODES_TOPIC = "/episodes"
STEP_SCHEMA = "modfit.Step"
EPISODE_SCHEMA = "modfit.Episode"
CHUNK_SIZE = 64 * 1024
STEP_UNIT = "/steps message"
#: Smaller files are read message by message: pyarrow's first use (about 0.2 s and 60 MB)
#: costs more than the bulk reader saves on fewer than about 20,000 steps.
BULK_MIN_BYTES = 2 << 20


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
    import pandas as pd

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
        # as text: a log written unvalidated may hold missing values (pandas' NA
        # does not compare to a bool)
        subj = steps["subject"].astype(str).to_numpy()
        ep = steps["episode"].astype(str).to_numpy()
        starts = set(
            np.flatnonzero(np.r_[True, (subj[1:] != subj[:-1]) | (ep[1:] != ep[:-1])]).tolist()
        )
    else:
        starts = set()
    has_cond = "condition" in steps.columns

    with atomic_write(path, "wb") as f:
        writer = Writer(
            f, chunk_size=CHUNK_SIZE, compression=compression, enable_data_crcs=True
        )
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
def read_mcap_log(path: str | os.PathLike, *, allow_truncated: bool = False) -> BehaviourLog:
    """Read an MCAP behaviour log.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    allow_truncated : bool, default False
        For a file that really ends early (cut off before its end, e.g. a
        recording that was interrupted): return the steps of its complete
        chunks (with a note in ``meta.notes``) instead of raising. A file
        of full length that does not parse is corrupted, and refused
        whatever this says.

    Returns
    -------
    BehaviourLog

    Raises
    ------
    modfit.errors.LogFormatError
        For a file that is not MCAP, not a modfit log, cut off (naming the
        last complete step message), corrupted (a CRC mismatch or a record
        that does not parse, naming the chunk and byte offset), or whose
        steps break the schema (naming the ``/steps`` message index).

    Notes
    -----
    A whole, plain file of at least ``BULK_MIN_BYTES`` is read in bulk
    (:mod:`modfit.formats.mcap_bulk`, where pyarrow is installed); any other
    file, and any file whose steps a check refuses, is read message by message,
    so that the refusal is the same.
    """
    path = os.fspath(path)
    if os.path.getsize(path) >= BULK_MIN_BYTES:
        bulk = _read_bulk(path)
        if bulk is not None:
            return bulk
    return _read_checked(path, allow_truncated)


def _meta_fields(meta_raw: dict[str, str], path: str) -> tuple[LogMeta, Any, Any]:
    """The metadata record's LogMeta, its ``columns`` and its ``n_steps``."""
    try:
        fields = {k: json.loads(v) for k, v in meta_raw.items()}
    except json.JSONDecodeError as exc:
        raise LogFormatError(path, f"metadata record {METADATA_NAME!r}: not JSON ({exc})") from None
    columns = fields.pop("columns", None)
    n_steps = fields.pop("n_steps", None)
    return LogMeta.from_json_dict(fields, path=path), columns, n_steps


def _read_bulk(path: str) -> BehaviourLog | None:
    """The log read in bulk, or None where the checked reader must read it (or refuse it)."""
    from modfit.formats.json_columns import NotBulk
    from modfit.formats.mcap_bulk import read_steps

    def kinds(meta_raw: dict[str, str]) -> dict[str, str]:
        return {c.name: c.kind for c in canonical_columns(_meta_fields(meta_raw, path)[0])}

    found = read_steps(path, profile=PROFILE, metadata_name=METADATA_NAME,
                       steps_topic=STEPS_TOPIC, kinds=kinds)
    if found is None or found.meta_raw is None:
        return None
    steps = found.steps
    try:
        meta, columns, n_steps = _meta_fields(found.meta_raw, path)
        if steps.n == 0 or (isinstance(n_steps, int) and n_steps != steps.n):
            return None
        order = list(columns) if isinstance(columns, list) else []
        if not all(isinstance(c, str) for c in order):
            return None
        by_name = {c.name: c for c in canonical_columns(meta)}
        typed = steps.columns(list(dict.fromkeys(order)), by_name)
        del found, steps
        return BehaviourLog(typed, meta, path=path, _unit=STEP_UNIT)
    except (NotBulk, LogFormatError):
        return None


def _read_checked(path: str, allow_truncated: bool) -> BehaviourLog:
    """The log read message by message, each decoded into a dict (every refusal is made here)."""
    decoder_factory = JsonDecoderFactory()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    decoders: dict[int, Callable[[bytes], Any]] = {}
    meta_raw: dict[str, str] | None = None
    rows: list[dict] = []

    def visit(record, offset: int, chunk: int | None) -> None:
        nonlocal meta_raw
        if isinstance(record, Header):
            if record.profile != PROFILE:
                raise LogFormatError(
                    path,
                    f"an MCAP file but not a modfit log: profile {record.profile!r}, "
                    f"expected {PROFILE!r}; a recording of another program is read "
                    "through a map: --map MAP.toml (docs/log-format.md, 'Foreign "
                    "recordings')",
                )
        elif isinstance(record, Metadata) and record.name == METADATA_NAME:
            meta_raw = dict(record.metadata)
        elif isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            msg = _step_message(record, channels, schemas, decoders, decoder_factory)
            if isinstance(msg, _Bad):
                raise _Damage(
                    f"/steps message {len(rows)}: {msg.why}", offset, chunk, content=True
                )
            if msg is not None:
                rows.append(msg)

    end = scan_mcap(path, visit, skip_indexes=True)  # it uses none of their entries
    size, truncated = end.size, end.truncated
    if end.corrupted:
        where, why = end.where_why()
        full = (
            "the file has its full length (it ends with the MCAP magic bytes), so bytes inside "
            "it were changed"
            if end.ends_with_magic
            else "its records are intact (CRCs match) but a message is wrong"
        )
        raise LogFormatError(
            path,
            f"corrupted at {where}: {why}; {full}; {len(rows)} /steps messages read before "
            "the damage; restore the file from a copy",
        )
    if meta_raw is None:
        if truncated:
            raise LogFormatError(
                path,
                f"truncated before the {METADATA_NAME!r} metadata record (no step messages "
                f"read); expected an MCAP footer (the file ends early, at byte {size})",
            )
        raise LogFormatError(
            path, f"an MCAP file but not a modfit log: no {METADATA_NAME!r} metadata record; "
            "a recording of another program is read through a map: --map MAP.toml "
            "(docs/log-format.md, 'Foreign recordings')"
        )
    meta, columns, n_steps = _meta_fields(meta_raw, path)
    if truncated:
        total = f"{n_steps}" if isinstance(n_steps, int) else "an unknown number"
        last = f"after message {len(rows) - 1}" if rows else "before the first message"
        detail = f"; the last chunk read is cut ({end.damage.what})" if end.damage else ""
        cut = (
            f"truncated {last} of {total} /steps messages; expected an MCAP footer (the file "
            f"ends early, at byte {size}){detail}"
        )
        if not rows:
            raise LogFormatError(path, cut + "; no complete step to keep")
        if not allow_truncated:
            raise LogFormatError(
                path, cut + f"; to keep the {len(rows)} complete steps: modfit convert "
                "--allow-truncated (or read_mcap_log(..., allow_truncated=True))"
            )
        meta = dataclasses.replace(
            meta, notes=(*meta.notes, f"read from a damaged file: {cut}; {len(rows)} steps kept")
        )
    elif isinstance(n_steps, int) and n_steps != len(rows):
        raise LogFormatError(
            path, f"the metadata says {n_steps} /steps messages, the file holds {len(rows)}"
        )
    if not rows:
        raise LogFormatError(path, "no /steps messages; expected at least one step")
    _check_json_types(rows, meta, path)
    return BehaviourLog(_columns(rows, columns), meta, path=path, _unit=STEP_UNIT)


_JSON_KINDS = {"str": (str,), "int": (int,), "float": (int, float)}
_JSON_NAMES = {"str": "a string", "int": "an integer", "float": "a number"}


def _check_json_types(rows: list[dict], meta: LogMeta, path: str) -> None:
    """Each step field has the JSON type of the ``modfit.Step`` schema (no ``"1.0"`` rewards)."""
    kinds = {c.name: c.kind for c in canonical_columns(meta)}
    for i, row in enumerate(rows):
        for key, value in row.items():
            if key in kinds:
                kind = kinds[key]
                ok = isinstance(value, _JSON_KINDS[kind]) and not isinstance(value, bool)
                expected = _JSON_NAMES[kind]
            else:  # info_ fields (and unknown ones, refused later by name)
                ok = isinstance(value, (str, int, float))  # booleans too (int)
                expected = "a number, a boolean or a string"
            if not ok:
                raise LogFormatError(
                    path, f"expected {expected}, found {json.dumps(value)[:60]}",
                    row=i, field=key, unit=STEP_UNIT,
                )


@dataclasses.dataclass(frozen=True)
class _Bad:
    why: str


def _step_message(record, channels, schemas, decoders, factory) -> dict | _Bad | None:
    """The decoded ``/steps`` message, None for another channel, _Bad if it does not decode."""
    channel = channels.get(record.channel_id)
    if channel is None:
        return _Bad(f"on channel {record.channel_id}, which was never declared")
    if channel.topic != STEPS_TOPIC:
        return None
    decoder = decoders.get(channel.id)
    if decoder is None:
        decoder = factory.decoder_for(channel.message_encoding, schemas.get(channel.schema_id))
        if decoder is None:
            return _Bad(f"message encoding {channel.message_encoding!r}, expected 'json'")
        decoders[channel.id] = decoder
    try:
        msg = decoder(record.data)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        return _Bad(f"not JSON ({exc})")
    if not isinstance(msg, dict):
        return _Bad(f"expected a JSON object, found {type(msg).__name__}")
    return msg


def _columns(rows: list[dict], columns: Any) -> dict[str, np.ndarray]:
    """The steps' fields as columns: JSON values as objects, ``info_`` ones typed."""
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
        data[c] = infer_json(values) if is_info(c) else np.fromiter(values, object, len(values))
    return data
