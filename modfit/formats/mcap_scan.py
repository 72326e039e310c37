"""The damage-aware scan of an MCAP file: every record in order, with its chunk and offset.

:func:`scan_mcap` reads the file sequentially with the mcap library's
``StreamReader`` (every chunk's CRC, the data section's CRC and the summary
section's CRC checked) and tells damage (a record that does not parse, a CRC
that does not match) from a file that ends early. modfit's own logs
(:mod:`modfit.formats.mcap_log`) and foreign recordings
(:mod:`modfit.formats.foreign_mcap`) are read through it.
"""

from __future__ import annotations

import dataclasses
import os
import struct
import zlib
from collections.abc import Callable
from typing import Any

from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import Chunk, DataEnd, Footer
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk

from modfit.errors import LogFormatError

MAGIC = b"\x89MCAP0\r\n"


class _Damage(Exception):
    """The file stops parsing at ``offset``: ``what`` says how (raised inside the reader only)."""

    def __init__(self, what: str, offset: int, chunk: int | None = None, content: bool = False):
        super().__init__(what)
        self.what = what
        self.offset = offset
        self.chunk = chunk
        self.content = content  # the records parse (CRCs match) but a message is wrong

    def where(self) -> str:
        chunk = "" if self.chunk is None else f"chunk {self.chunk}, "
        return f"{chunk}byte offset {self.offset}"


def _describe(exc: BaseException) -> str:
    if isinstance(exc, CRCValidationError):
        crc = f"CRC mismatch (expected {exc.expected:#010x}, computed {exc.actual:#010x})"
        if isinstance(exc.record, DataEnd):
            return f"data section {crc}: a byte before this offset was changed"
        return crc
    if isinstance(exc, (EndOfFile, struct.error)):
        return "a record runs past the end of the file"
    text = " ".join(str(exc).split())[:160]
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class SkippedIndex:
    """A message index record whose entries were not parsed (``skip_indexes``)."""


class _IndexSkippingReader(StreamReader):
    """A ``StreamReader`` that consumes each message index record without parsing its entries.

    It reads exactly the bytes ``MessageIndex.read`` reads (the channel id, the
    entries' length, then whole 16-byte entries until that length is covered),
    so the data section's CRC and every later record are the same, and gives a
    :class:`SkippedIndex` in its place (a record, so that the scan names the byte
    offset of each record as before). ``StreamReader`` parses an index entry by
    entry in Python: 0.1 s of CPU per 1e5 steps, four times the rest of the scan.
    """

    def _read_record(self, opcode: int, length: int):
        if opcode != Opcode.MESSAGE_INDEX:
            return super()._read_record(opcode, length)
        head = self._stream.read(6)
        _, entries = struct.unpack("<HI", head)
        size = -(-entries // 16) * 16
        if size and len(self._stream.read(size)) != size:
            raise EndOfFile()
        return SkippedIndex()


class _McapScan:
    """The records of an MCAP file in order, with the chunk and byte offset of each."""

    def __init__(self, f, size: int, raw_chunks: bool = False, skip_indexes: bool = False):
        self.f = f
        self.raw_chunks = raw_chunks
        reader = _IndexSkippingReader if skip_indexes else StreamReader
        self.reader = reader(
            f, emit_chunks=True, validate_crcs=True, record_size_limit=max(size, 1)
        )
        self.chunk = -1

    def __iter__(self):
        records = iter(self.reader.records)
        while True:
            offset = max(self.f.tell(), len(MAGIC))
            try:
                record = next(records)
            except StopIteration:
                return
            except Exception as exc:  # any parse failure is damage at this offset
                raise _Damage(_describe(exc), offset) from exc
            if isinstance(record, Chunk):
                self.chunk += 1
                if self.raw_chunks:
                    yield record, offset, self.chunk
                    continue
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception as exc:
                    raise _Damage(_describe(exc), offset, self.chunk) from exc
                for r in inner:
                    yield r, offset, self.chunk
            else:
                yield record, offset, None


@dataclasses.dataclass(frozen=True)
class ScanEnd:
    """How a scan of an MCAP file (:func:`scan_mcap`) ended."""

    size: int
    ends_with_magic: bool  # the file has its full length
    footer: bool  # the footer record was reached
    damage: _Damage | None  # where the records stopped parsing, or a message was wrong

    @property
    def truncated(self) -> bool:
        return self.damage is not None or not self.footer

    @property
    def corrupted(self) -> bool:
        """Cut short although the file has its full length, or a message is wrong: damage that
        ``allow_truncated`` does not excuse."""
        return self.truncated and (self.ends_with_magic
                                   or (self.damage is not None and self.damage.content))

    def where_why(self) -> tuple[str, str]:
        """Where the records stop and why (``(byte offset, "no footer record")`` if nothing
        was damaged)."""
        if self.damage is None:
            return f"byte offset {self.size}", "no footer record"
        return self.damage.where(), self.damage.what


def scan_mcap(path: str, visit: Callable[[Any, int, int | None], None], *,
              raw_chunks: bool = False, skip_indexes: bool = False) -> ScanEnd:
    """Hand every record of the MCAP file ``path`` but the footer to ``visit(record, offset,
    chunk)`` in file order, until the file ends, is cut or stops parsing.

    The magic bytes are checked first (not MCAP: :class:`~modfit.errors.LogFormatError`), and
    the summary against the footer where the file has its full length. ``visit`` may raise
    :class:`_Damage` (a message that is wrong) to end the scan there.

    Parameters
    ----------
    path : str
        The file.
    visit : callable
        Called with each record, its byte offset and its chunk's number (None outside chunks).
    raw_chunks : bool, default False
        Hand each chunk record to ``visit`` as it is (neither decompressed nor CRC-checked)
        instead of the records inside it: the bulk reader, :mod:`modfit.formats.mcap_bulk`,
        splits chunks itself.
    skip_indexes : bool, default False
        Hand on a :class:`SkippedIndex` for each message index record: its bytes are read
        (and counted in the data section's CRC) exactly as the mcap library reads them,
        its entries not parsed.

    Returns
    -------
    ScanEnd
        How the scan ended: the footer reached, the file cut, or damage.
    """
    size = os.path.getsize(path)
    footer = False
    damage: _Damage | None = None
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
        if head != MAGIC:
            raise LogFormatError(
                path, f"not an MCAP file: expected the MCAP magic bytes, found {head[:8]!r}"
            )
        f.seek(max(size - len(MAGIC), 0))
        ends_with_magic = size >= 2 * len(MAGIC) and f.read(len(MAGIC)) == MAGIC
        f.seek(0)
        try:
            for record, offset, chunk in _McapScan(f, size, raw_chunks, skip_indexes):
                if isinstance(record, Footer):
                    footer = True
                    if ends_with_magic:
                        _check_summary(f, record, offset, size)
                else:
                    visit(record, offset, chunk)
        except _Damage as exc:
            damage = exc
    return ScanEnd(size, ends_with_magic, footer, damage)


def _check_summary(f, footer: Footer, footer_offset: int, size: int) -> None:
    """Raise _Damage if the summary section (indexes, statistics) fails the footer's CRC."""
    if footer.summary_crc == 0:
        return
    start = footer.summary_start or footer_offset
    end = size - len(MAGIC) - 4  # the CRC covers the footer up to its own crc field
    if not 0 < start <= end:
        raise _Damage(f"the footer's summary start {start} lies outside the file", footer_offset)
    here = f.tell()
    f.seek(start)
    crc = zlib.crc32(f.read(end - start))
    f.seek(here)
    if crc != footer.summary_crc:
        raise _Damage(
            f"summary section (indexes and statistics, from byte {start}): CRC mismatch "
            f"(expected {footer.summary_crc:#010x}, computed {crc:#010x})",
            start,
        )
