"""JSON objects decoded in bulk into typed columns, exactly as ``json.loads`` would read them.

The checked MCAP reader decodes each ``/steps`` message with ``json.loads``
into a dict, and types the columns from the dicts. :class:`JsonColumns` gets
the same columns without a dict per step: a batch of messages (one JSON object
each) is joined by newlines and read by pyarrow's JSON reader (C++) into typed
columns, which are kept as compact numpy parts and joined at the end by
:func:`JsonColumns.columns`.

pyarrow's JSON grammar is not Python's in a few corners, so a batch is only
read this way when the two cannot differ. Anything else raises
:class:`NotBulk` (the caller then reads the file with the checked reader,
which refuses or reads it as it always did):

- every message starts with ``{`` and ends with ``}`` (the caller checks it).
  After a ``}`` JSON never allows a ``{`` but at the top level, so an object
  that opens in a message closes in it, and each message gives at least one
  row: a row count equal to the number of messages means one object per message;
- no ``null`` (pyarrow cannot tell it from a missing field, which the checked
  reader treats differently), no backslash (escapes, lone surrogates), no
  ``-NaN`` and no ``Inf`` other than ``Infinity`` (pyarrow reads them, Python
  does not), and valid UTF-8;
- pyarrow refuses repeated keys, numbers past the double range and a number
  column that turns into text, which Python reads: those batches are not bulk-read;
- the canonical columns are read as their kinds (:meth:`JsonColumns.expect`:
  int64, float64 or text), so pyarrow refuses a value of another JSON type, as
  the checked reader does; other columns are read as the batch before typed
  them, else as pyarrow infers them;
- a column read as numbers is int64 (every value an integer that fits) or
  float64. Python reads ``-0`` as the integer 0, pyarrow as -0.0 in a column of
  floats, and integers past 2**53 as ints: a float column with -0.0 or a finite
  magnitude past 2**53 is not bulk-read;
- columns of other types (lists, objects) are not bulk-read; text that pyarrow
  would read as a date is read again as text.

:func:`JsonColumns.columns` then types each column as
:func:`modfit.formats.info_columns.infer_json` would (``info_`` columns) or as
the checks of :mod:`modfit.formats.validate` receive them from the checked
reader (canonical columns), and raises :class:`NotBulk` where a value has a
JSON type the checked reader refuses.
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from modfit.formats.validate import Column, is_info

_EXACT = 2.0**53


class NotBulk(Exception):
    """This input is not read in bulk; the checked reader reads it (or refuses it)."""


def arrow_json():
    """pyarrow's JSON module, or None if pyarrow is not installed."""
    try:
        import pyarrow.json as pj
    except ImportError:
        return None
    return pj


def _screen(joined: bytes | bytearray) -> None:
    """Raise NotBulk unless pyarrow reads the newline-joined objects as Python would."""
    if b"\\" in joined or b"null" in joined:
        raise NotBulk
    if b"N" in joined and b"-NaN" in joined:  # a byte is found faster than a word
        raise NotBulk
    if b"I" in joined and joined.count(b"Inf") != joined.count(b"Infinity"):
        raise NotBulk
    if not joined.isascii():
        try:
            joined.decode("utf-8")
        except UnicodeDecodeError:
            raise NotBulk from None


def _buffer(arr, dtype) -> tuple[np.ndarray, np.ndarray | None]:
    """A pyarrow array of fixed-width numbers as a numpy view of its buffer, and which values
    are missing (None if none is); what lies under a missing value is undefined.

    pyarrow's own ``to_numpy`` and ``fill_null`` import pandas, which a fit of an MCAP
    log does not otherwise load.
    """
    n = len(arr)
    validity, data = arr.buffers()[:2]
    values = np.frombuffer(data, dtype=dtype, count=n, offset=arr.offset * np.dtype(dtype).itemsize)
    if not arr.null_count:
        return values, None
    bits = np.unpackbits(np.frombuffer(validity, dtype=np.uint8), bitorder="little")
    return values, bits[arr.offset:arr.offset + n] == 0


def _narrow(values: np.ndarray) -> np.ndarray:
    """Integers in the narrowest signed dtype that holds them (to keep memory small)."""
    if values.size:
        lo, hi = values.min(), values.max()
        for dtype in (np.int8, np.int16, np.int32):
            if np.iinfo(dtype).min <= lo and hi <= np.iinfo(dtype).max:
                return values.astype(dtype)
    return values


class _Part:
    """One batch's values of one column: ``kind`` is int, float, str, bool or null."""

    __slots__ = ("kind", "values", "missing", "n")

    def __init__(self, kind: str, n: int, values: Any = None, missing: Any = None):
        self.kind, self.n, self.values, self.missing = kind, n, values, missing


class JsonColumns:
    """Typed columns of JSON objects, added a batch at a time (see the module's text)."""

    def __init__(self) -> None:
        self.pj = arrow_json()
        if self.pj is None:
            raise NotBulk
        #: name -> "int", "float" or "str": the canonical columns (:meth:`expect`)
        self.kinds: dict[str, str] = {}
        #: name -> the kind a batch read another column as (tried first on the next batch)
        self.learned: dict[str, str] = {}
        self.n = 0
        self.parts: dict[str, list[_Part]] = {}
        self.texts: dict[str, dict[str, int]] = {}  # per text column: value -> code

    def expect(self, kinds: dict[str, str]) -> None:
        """Read the columns named as these kinds ("int", "float", "str") from the next batch on.

        A value of another JSON type makes pyarrow refuse the batch (NotBulk), as the
        checked reader refuses it; integers in a float column are read as floats.
        """
        self.kinds = dict(kinds)

    def add(self, joined: bytes | bytearray, n: int) -> None:
        """Decode a batch of ``n`` messages (JSON objects, each followed by a newline) and keep
        its columns."""
        if not n:
            return
        _screen(joined)
        table = self._read(joined)
        if table.num_rows != n:
            raise NotBulk
        for name in table.column_names:
            part = self._part(name, table.column(name).combine_chunks(), n)
            if name not in self.parts:
                self.parts[name] = [_Part("null", self.n)] if self.n else []
            self.parts[name].append(part)
            if name not in self.kinds and part.kind != "null":
                self.learned[name] = part.kind
        for name, parts in self.parts.items():
            if name not in table.column_names:
                parts.append(_Part("null", n))
        self.n += n

    def _read(self, joined: bytes | bytearray):
        """The batch as a pyarrow table: the canonical columns read as their kinds, the others
        as the batch before typed them (or as pyarrow infers them, if that fails)."""
        import pyarrow as pa

        read = self.pj.ReadOptions(use_threads=False, block_size=len(joined) + 1)
        tried = [{**self.learned, **self.kinds}, self.kinds]
        for types in tried if self.learned else tried[1:]:
            try:
                table = self._parse(joined, read, types)
            except Exception:  # pyarrow refuses the batch read this way
                continue
            dates = [f.name for f in table.schema if pa.types.is_timestamp(f.type)]
            if dates:  # text that looks like a date: read it as text
                try:
                    table = self._parse(joined, read, {**types, **dict.fromkeys(dates, "str")})
                except Exception:
                    continue
            return table
        raise NotBulk  # the checked reader says why

    def _parse(self, joined: bytes | bytearray, read, types: dict[str, str]):
        import pyarrow as pa

        arrow = {"int": pa.int64(), "float": pa.float64(), "str": pa.string(), "bool": pa.bool_()}
        schema = pa.schema([(name, arrow[kind]) for name, kind in types.items()])
        parse = self.pj.ParseOptions(explicit_schema=schema, unexpected_field_behavior="infer")
        return self.pj.read_json(io.BytesIO(joined), read_options=read, parse_options=parse)

    def _part(self, name: str, arr, n: int) -> _Part:
        import pyarrow.types as pt

        t = arr.type
        if arr.null_count == n:  # no message holds it (a column of the explicit schema)
            return _Part("null", n)
        if pt.is_int64(t):
            values, missing = _buffer(arr, np.int64)
            if missing is not None:
                values = np.where(missing, 0, values)
            return _Part("int", n, _narrow(values), missing)
        if pt.is_float64(t):
            values, missing = _buffer(arr, np.float64)
            if missing is not None:
                values = np.where(missing, np.nan, values)
            with np.errstate(invalid="ignore"):
                big = (np.abs(values) >= _EXACT) & ~np.isinf(values)
                if big.any() or ((values == 0) & np.signbit(values)).any():
                    raise NotBulk  # "-0" or a big integer would be an int in Python
            return _Part("float", n, values)
        if pt.is_string(t):
            enc = arr.dictionary_encode()
            memo = self.texts.setdefault(name, {})
            lookup = np.array([memo.setdefault(s, len(memo)) for s in enc.dictionary.to_pylist()]
                              + [-1], dtype=np.int32)
            index, missing = _buffer(enc.indices, np.int32)
            if missing is not None:
                index = np.where(missing, -1, index)
            return _Part("str", n, lookup[index])  # -1 picks the last entry: missing
        if pt.is_boolean(t):
            return _Part("bool", n, np.array(arr.to_pylist(), dtype=object))
        if pt.is_null(t):
            return _Part("null", n)
        raise NotBulk

    # ------------------------------------------------------------------ joining
    def columns(self, order: list[str], kinds: dict[str, Column]) -> dict[str, np.ndarray]:
        """The columns in ``order`` (names the messages do not hold are all missing), typed
        as the checked reader gives them to the checks, or NotBulk.

        Parameters
        ----------
        order : list of str
            The column names in order; a name the messages hold must be in it.
        kinds : dict
            The log's canonical columns by name; other names must be ``info_`` columns.
        """
        held = {name for name, parts in self.parts.items()
                if any(p.kind != "null" for p in parts)}
        if held - set(order):
            raise NotBulk
        out = {}
        for name in order:  # each column's parts are let go once it is joined
            parts = self.parts.pop(name, None) or [_Part("null", self.n)]
            if name in kinds:
                out[name] = self._canonical(name, parts, kinds[name].kind)
            elif is_info(name):
                out[name] = self._info(name, parts)
            else:
                raise NotBulk
        return out

    def _texts(self, name: str, parts: list[_Part]) -> np.ndarray:
        uniques = np.array([*self.texts.get(name, {}), None], dtype=object)
        codes = np.concatenate([p.values if p.kind == "str" else np.full(p.n, -1, np.int32)
                                for p in parts])
        return uniques[codes]

    def _canonical(self, name: str, parts: list[_Part], kind: str) -> np.ndarray:
        kinds = {p.kind for p in parts} - {"null"}
        if kind == "str":
            if not kinds <= {"str"}:
                raise NotBulk
            return self._texts(name, parts)
        allowed = {"int"} if kind == "int" else {"int", "float"}
        if not kinds <= allowed:
            raise NotBulk
        if kind == "int" and all(p.kind == "int" and p.missing is None for p in parts):
            return np.concatenate([p.values for p in parts])  # the checks make them int64
        if kind == "int":  # some missing: NaN there; float32 holds integers below 2**24
            small = all(p.kind == "null" or np.abs(p.values).max(initial=0) < 2**24
                        for p in parts)
            return self._floats(parts, np.float32 if small else np.float64)
        return self._floats(parts)

    def _floats(self, parts: list[_Part], dtype=np.float64) -> np.ndarray:
        """Floats, NaN where missing (integers past 2**53 are not bulk-read)."""
        out = []
        for p in parts:
            if p.kind == "null":
                out.append(np.full(p.n, np.nan, dtype))
            elif p.kind == "int":
                if (np.abs(p.values.astype(np.int64)) >= _EXACT).any():
                    raise NotBulk
                values = p.values.astype(dtype)
                if p.missing is not None:
                    values[p.missing] = np.nan
                out.append(values)
            else:
                out.append(p.values)
        return np.concatenate(out, dtype=dtype)

    def _info(self, name: str, parts: list[_Part]) -> np.ndarray:
        """As :func:`modfit.formats.info_columns.infer_json` types the column."""
        kinds = {p.kind for p in parts} - {"null"}
        if not kinds:
            return np.full(self.n, np.nan)
        if kinds == {"str"}:
            return self._texts(name, parts)
        if kinds == {"int"}:
            values = np.concatenate([p.values if p.kind == "int" else np.zeros(p.n, np.int64)
                                     for p in parts], dtype=np.int64)
            missing = np.concatenate([
                np.ones(p.n, bool) if p.kind == "null"
                else np.zeros(p.n, bool) if p.missing is None else p.missing
                for p in parts])
            return np.ma.MaskedArray(values, mask=missing) if missing.any() else values
        if kinds <= {"int", "float"}:
            return self._floats(parts)
        if kinds == {"bool"}:
            return np.concatenate([p.values if p.kind == "bool" else np.full(p.n, None)
                                   for p in parts])
        raise NotBulk  # numbers mixed with text or booleans: the checked reader types them
