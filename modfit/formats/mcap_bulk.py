"""The bulk reader of a modfit MCAP log: chunks split in one pass, ``/steps`` decoded in batches.

The checked reader (:func:`modfit.formats.mcap_log.read_mcap_log`) has the
mcap library parse every record of every chunk into a Python object and
decodes each step message with ``json.loads`` into a dict. For a file that is
whole and plain, :func:`read_steps` gets the same steps faster:

- the file's records are read by the same damage-aware scan
  (:func:`modfit.formats.mcap_scan.scan_mcap`, the mcap library's
  ``StreamReader`` with the data section's and the summary's CRCs checked, the
  message indexes read but not parsed, as the checked reader does), but each
  chunk is handed over whole;
- a chunk is decompressed and its CRC checked as the mcap library does, and
  its message records are split here with one ``struct`` call each (a chunk
  holding any other record, such as the schemas and channels at the start of
  a file, is split by the mcap library's ``breakup_chunk``);
- the ``/steps`` payloads are decoded a few MiB at a time into typed columns
  (:class:`modfit.formats.json_columns.JsonColumns`), so no dict per step is
  kept and memory stays bounded.

Anything unusual (a damaged or cut file, another profile, a message on an
undeclared channel or in another encoding, a payload pyarrow might read
otherwise than Python) raises :class:`~modfit.formats.json_columns.NotBulk`
inside the scan, and :func:`read_steps` returns None: the caller then reads
the file with the checked reader, which names the message, chunk and offset of
any problem exactly as before.
"""

from __future__ import annotations

import dataclasses
import struct
import zlib
from collections.abc import Callable

from mcap.records import Channel, Chunk, Header, Message, Metadata
from mcap.stream_reader import breakup_chunk

from modfit.errors import LogFormatError
from modfit.formats.json_columns import JsonColumns, NotBulk
from modfit.formats.mcap_scan import scan_mcap

#: Payload bytes decoded at a time (about 2,500 bimanual steps).
BATCH_BYTES = 1 << 20

_MESSAGE = 0x05
_HEAD = struct.Struct("<BQH")  # a record's opcode and length, a message's channel id
_HEAD_SIZE = 1 + 8
_MESSAGE_HEAD = 2 + 4 + 8 + 8  # channel id, sequence, log time, publish time
_OPEN, _CLOSE = ord("{"), ord("}")


@dataclasses.dataclass
class BulkSteps:
    """What :func:`read_steps` found: the metadata record and the steps' columns."""

    meta_raw: dict[str, str] | None
    steps: JsonColumns


class _Visitor:
    """Gathers the metadata record and the ``/steps`` payloads of a scan, in batches."""

    def __init__(self, profile: str, metadata_name: str, steps_topic: str,
                 kinds: Callable[[dict[str, str]], dict[str, str]]):
        self.profile = profile
        self.kinds = kinds
        self.metadata_name = metadata_name
        self.steps_topic = steps_topic
        self.meta_raw: dict[str, str] | None = None
        self.channels: dict[int, int] = {}  # id -> 1: /steps as JSON, 0: another topic
        self.pending = bytearray()  # the payloads to decode, each followed by a newline
        self.count = 0  # how many
        self.steps = JsonColumns()

    def visit(self, record, offset: int, chunk: int | None) -> None:
        if isinstance(record, Chunk):
            self._chunk(record)
        elif isinstance(record, Message):
            self._message(record.channel_id, record.data)
        elif isinstance(record, Channel):
            self._channel(record)
        elif isinstance(record, Header):
            if record.profile != self.profile:
                raise NotBulk
        elif isinstance(record, Metadata) and record.name == self.metadata_name:
            self.meta_raw = dict(record.metadata)
            try:
                kinds = self.kinds(self.meta_raw)
            except Exception:  # the checked reader says what is wrong, in its own order
                raise NotBulk from None
            self.steps.expect(kinds)

    def _channel(self, record: Channel) -> None:
        if record.topic != self.steps_topic:
            self.channels[record.id] = 0
        elif record.message_encoding == "json":
            self.channels[record.id] = 1
        else:
            self.channels.pop(record.id, None)  # its messages are refused by the checked reader

    def _message(self, channel: int, data: bytes) -> None:
        kind = self.channels.get(channel)
        if kind is None:
            raise NotBulk
        if kind:
            if not data or data[0] != _OPEN or data[-1] != _CLOSE:
                raise NotBulk
            self.pending += data
            self.pending += b"\n"
            self.count += 1

    def _chunk(self, record: Chunk) -> None:
        if record.compression == "zstd":
            import zstandard

            try:
                data = zstandard.decompress(record.data, record.uncompressed_size)
            except Exception:
                raise NotBulk from None
        elif record.compression == "":
            data = record.data
        else:
            raise NotBulk
        if record.uncompressed_crc != 0 and zlib.crc32(data) != record.uncompressed_crc:
            raise NotBulk
        if not self._split(data):  # another record than messages: the mcap library splits it
            try:
                inner = breakup_chunk(record, validate_crc=True)
            except Exception:
                raise NotBulk from None
            for r in inner:
                if isinstance(r, Message):
                    self._message(r.channel_id, r.data)
                elif isinstance(r, Channel):
                    self._channel(r)
        if len(self.pending) >= BATCH_BYTES:
            self.flush()

    def _split(self, data: bytes) -> bool:
        """Append the chunk's step payloads; False (and nothing appended) if it holds a record
        that is not a message."""
        pending, channels, unpack = self.pending, self.channels, _HEAD.unpack_from
        view = memoryview(data)
        before, count = len(pending), 0
        pos, end = 0, len(data)
        while pos < end:
            if end - pos < _HEAD_SIZE + 2 or data[pos] != _MESSAGE:
                del pending[before:]
                return False
            _, length, channel = unpack(data, pos)
            start, stop = pos + _HEAD_SIZE + _MESSAGE_HEAD, pos + _HEAD_SIZE + length
            if length <= _MESSAGE_HEAD or stop > end:
                raise NotBulk
            kind = channels.get(channel)
            if kind:
                if data[start] != _OPEN or data[stop - 1] != _CLOSE:
                    raise NotBulk
                pending += view[start:stop]
                pending += b"\n"
                count += 1
            elif kind is None:
                raise NotBulk
            pos = stop
        self.count += count
        return True

    def flush(self) -> None:
        self.steps.add(self.pending, self.count)
        self.pending = bytearray()
        self.count = 0


def read_steps(path: str, *, profile: str, metadata_name: str, steps_topic: str,
               kinds: Callable[[dict[str, str]], dict[str, str]]) -> BulkSteps | None:
    """The metadata record and the ``/steps`` columns of a whole, plain modfit MCAP file.

    Parameters
    ----------
    path : str
        The file.
    profile, metadata_name, steps_topic : str
        The header's profile, the name of the metadata record and the topic of the steps.
    kinds : callable
        The canonical columns' kinds ("int", "float", "str") by name, from the metadata
        record's values; may raise :class:`~modfit.errors.LogFormatError`.

    Returns
    -------
    BulkSteps or None
        None where the file is not read in bulk (see the module's text): the
        checked reader reads it, or refuses it.
    """
    try:
        visitor = _Visitor(profile, metadata_name, steps_topic, kinds)
        end = scan_mcap(path, visitor.visit, raw_chunks=True, skip_indexes=True)
        if end.truncated:
            return None
        visitor.flush()
    except (NotBulk, LogFormatError):
        return None
    return BulkSteps(visitor.meta_raw, visitor.steps)

