"""The analyses' outputs as template values: JSON trees and CSV cells, with errors that say where.

:class:`Values` loads each stage's main JSON (``findings.json``, ...) as a
:class:`Node`. In the manuscript a node's keys are read as attributes or
subscripts (``fig3_4.settings.n_episodes``, ``fig3_4.accumulated_reward_per_agent["beta0.1"]``,
``fig3_4.settings.betas[3]``); one cell of an output CSV is
``cell("fig3_4/summary.csv", "late_reward_per_step_mean", condition="beta0.1")``.

A key that does not exist does not stop the fill at once: it is recorded in
:attr:`Values.errors` (naming the key, the file and the keys that do exist)
and stands for a :class:`Missing` value, so that one build reports every
problem. Numbers come out as :class:`Number` (a ``float`` that remembers its
key), so the record of filled values can name where each came from.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import pandas as pd


class Number(float):
    """A number read from an output, with the key it was read from (``.key``)."""

    key: str
    integer: bool

    def __new__(cls, value: float, key: str) -> Number:
        obj = super().__new__(cls, value)
        obj.key = key
        obj.integer = isinstance(value, int)
        return obj

    def __format__(self, spec: str) -> str:
        if self.integer and (not spec or spec[-1:] in "dnxXob" or spec[-1:].isdigit()):
            return format(int(self), spec)
        return format(float(self), spec)

    def __str__(self) -> str:
        return str(int(self)) if self.integer else format(float(self), ".3g")


class Missing:
    """Stands for a value that could not be read; its error is already recorded.

    It is falsy, absorbs arithmetic, comparisons and lookups, and renders as
    ``??``, so that the rest of the manuscript can still be filled and checked.
    """

    def __init__(self, what: str) -> None:
        self.what = what

    def __bool__(self) -> bool:
        return False

    def __str__(self) -> str:
        return "??"

    def _absorb(self, *_: Any) -> Missing:
        return self

    __add__ = __radd__ = __sub__ = __rsub__ = __mul__ = __rmul__ = _absorb
    __truediv__ = __rtruediv__ = __neg__ = __abs__ = _absorb

    def _false(self, _: Any) -> bool:
        return False

    __lt__ = __le__ = __gt__ = __ge__ = _false

    def __getattr__(self, name: str) -> Missing:
        if name.startswith("__"):
            raise AttributeError(name)
        return self

    def __getitem__(self, _: Any) -> Missing:
        return self


class Node:
    """A JSON object or list from an output file, read by key with errors that say where."""

    def __init__(self, value: Any, path: str, source: str, errors: list[str]) -> None:
        self._value = value
        self._path = path
        self._source = source
        self._errors = errors

    def _child(self, key: Any) -> Any:
        v = self._value
        if isinstance(v, dict):
            if key in v:
                return self._wrap(v[key], f"{self._path}.{key}")
            keys = ", ".join(list(map(str, v))[:25])
            return self._missing(f"no key {key!r} under {self._path} in {self._source} "
                                 f"(keys: {keys})")
        try:
            return self._wrap(v[int(key)], f"{self._path}[{int(key)}]")
        except (ValueError, IndexError, TypeError):
            return self._missing(f"{self._path} in {self._source} is a list of {len(v)}; "
                                 f"{key!r} is not an index")

    def _missing(self, message: str) -> Missing:
        self._errors.append(message)
        return Missing(message)

    def _wrap(self, value: Any, path: str) -> Any:
        if isinstance(value, dict | list):
            return Node(value, path, self._source, self._errors)
        if isinstance(value, int | float) and not isinstance(value, bool):
            return Number(value, path)
        return value

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        return self._child(name)

    def __getitem__(self, key: Any) -> Any:
        return self._child(key)

    def __len__(self) -> int:
        return len(self._value)

    def __iter__(self):
        if isinstance(self._value, dict):
            return iter(self._value)
        return (self._child(i) for i in range(len(self._value)))

    def __repr__(self) -> str:
        return f"Node({self._path})"


class Values:
    """Every stage's main JSON as a :class:`Node`, and the CSV cells of its outputs.

    Parameters
    ----------
    outputs : Path
        The ``OUT/outputs`` folder.
    mains : dict
        Namespace -> (stage folder, main JSON file name).
    extra : dict, optional
        More namespaces as plain values (``build``: the build's own settings).
    """

    def __init__(self, outputs: Path, mains: dict[str, tuple[str, str]],
                 extra: dict | None = None) -> None:
        self.outputs = Path(outputs)
        self.errors: list[str] = []
        self.namespaces: dict[str, Any] = {}
        for namespace, (folder, main) in mains.items():
            path = self.outputs / folder / main
            # the analyses write NaN into their JSON; Python's json reads it
            data = json.loads(path.read_text(encoding="utf-8"))
            self.namespaces[namespace] = Node(data, namespace, str(path), self.errors)
        for name, value in (extra or {}).items():
            self.namespaces[name] = Node(value, name, "the build's settings", self.errors)
        self._csv: dict[Path, pd.DataFrame] = {}

    def cell(self, file: str, column: str, **where: Any) -> Any:
        """The one cell of column ``column`` in ``outputs/file`` whose row matches ``where``."""
        path = self.outputs / file
        what = f"{file}[{', '.join(f'{k}={v}' for k, v in where.items())}].{column}"
        if not path.exists():
            self.errors.append(f"{what}: missing output file {path}")
            return Missing(what)
        if path not in self._csv:
            self._csv[path] = pd.read_csv(path, dtype=str, keep_default_na=False)
        df = self._csv[path]
        for col in [*where, column]:
            if col not in df.columns:
                self.errors.append(f"{what}: {path.name} has no column {col!r} "
                                   f"(columns: {', '.join(df.columns)})")
                return Missing(what)
        mask = pd.Series(True, index=df.index)
        for col, val in where.items():
            mask &= df[col].map(lambda x, v=str(val): _same(x, v))
        rows = df.loc[mask, column]
        if len(rows) != 1:
            self.errors.append(f"{what}: matches {len(rows)} rows of {path.name}, expected 1")
            return Missing(what)
        return _parse_cell(rows.iloc[0], what)


def _same(cell: str, value: str) -> bool:
    if cell == value:
        return True
    try:
        return float(cell) == float(value)
    except ValueError:
        return False


def _parse_cell(text: str, key: str) -> Any:
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    try:
        v = float(text)
    except ValueError:
        return text
    return Number(int(v) if re.fullmatch(r"-?\d+", text) else v, key)


def is_finite_number(x: Any) -> bool:
    """True for a finite int or float (not a bool, not a missing value)."""
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
