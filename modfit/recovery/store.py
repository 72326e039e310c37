"""A study's folder: its settings, one small JSON file per finished work item, resume.

Layout of ``DIR``::

    DIR/study.json          settings (what must match to resume), seeds, versions, status
    DIR/subjects/<key>.json one finished work item (a simulated subject and its fits)

Each item file is written with :func:`modfit.formats.atomic.atomic_write`
(temporary file, fsync, rename) the moment its result arrives, so a study
killed at any point keeps every item it finished and never a half-written one.
Rerunning the same command opens the same folder, reads the finished items and
runs only the rest. A folder holding a study with different settings is
refused (:class:`modfit.errors.UserError`) rather than mixed.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from modfit.common import jsonable, versions
from modfit.errors import UserError
from modfit.formats.atomic import atomic_write

__all__ = ["StudyStore", "jsonable", "versions"]

FORMAT = "modfit.recovery/1"
_SAFE = re.compile(r"[^A-Za-z0-9_.@-]+")


def _canonical(obj: Any) -> str:
    return json.dumps(jsonable(obj), sort_keys=True)


def _diff(a: Mapping, b: Mapping, prefix: str = "") -> list[str]:
    out = []
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k, "<missing>"), b.get(k, "<missing>")
        if isinstance(va, Mapping) and isinstance(vb, Mapping):
            out += _diff(va, vb, f"{prefix}{k}.")
        elif _canonical(va) != _canonical(vb):
            out.append(f"{prefix}{k}: {va!r} there, {vb!r} now")
    return out


class StudyStore:
    """The folder of one study: settings, finished items, resume.

    Parameters
    ----------
    out : str or Path
        The study folder (created if missing).
    settings : dict
        Everything that determines the study's numbers (task, models,
        subjects, trials, distributions, seeds, fit settings). A folder
        written with other settings is refused.
    kind : str
        ``"parameter-recovery"`` or ``"model-recovery"``.

    Raises
    ------
    modfit.errors.UserError
        When ``out`` is a file, or holds a study of another kind or with
        other settings (the message lists the differences).
    """

    def __init__(self, out, settings: dict, kind: str) -> None:
        self.dir = Path(out)
        self.settings = jsonable(settings)
        self.kind = kind
        if self.dir.exists() and not self.dir.is_dir():
            raise UserError(f"--out {self.dir}: is a file; expected a folder for the study")
        self.items_dir = self.dir / "subjects"
        self.study_path = self.dir / "study.json"
        if self.study_path.exists():
            try:
                old = json.loads(self.study_path.read_text(encoding="utf-8"))
            except (OSError, json.JSONDecodeError) as exc:
                raise UserError(f"{self.study_path}: not a modfit study file ({exc})") from exc
            if old.get("kind") != kind:
                raise UserError(
                    f"--out {self.dir} holds a {old.get('kind')!r} study; this is a {kind!r} "
                    "study: choose another folder"
                )
            diffs = _diff(old.get("settings", {}), self.settings)
            if diffs:
                raise UserError(
                    f"--out {self.dir} holds a study with other settings ("
                    + "; ".join(diffs[:6])
                    + (" ..." if len(diffs) > 6 else "")
                    + "); rerun with the same settings to resume it, or choose another folder"
                )
            self.record = old
        else:
            if self.dir.exists() and any(self.dir.iterdir()):
                raise UserError(
                    f"--out {self.dir} exists and is not a modfit study folder (no study.json); "
                    "choose a new or empty folder"
                )
            self.record = {"format": FORMAT, "kind": kind, "settings": self.settings}
        self.items_dir.mkdir(parents=True, exist_ok=True)

    # -- items -----------------------------------------------------------------
    def _path(self, key: str) -> Path:
        return self.items_dir / f"{_SAFE.sub('_', str(key))}.json"

    def load(self) -> dict[str, dict]:
        """Finished items, ``{key: record}`` (unreadable files are ignored and redone)."""
        out = {}
        for p in sorted(self.items_dir.glob("*.json")):
            try:
                rec = json.loads(p.read_text(encoding="utf-8"))
            except (OSError, json.JSONDecodeError):
                continue
            if isinstance(rec, dict) and "key" in rec:
                out[str(rec["key"])] = rec
        return out

    def done(self) -> dict[str, dict]:
        """Finished items without an error (items that raised are run again)."""
        return {k: r for k, r in self.load().items() if not r.get("error")}

    def save(self, record: dict) -> Path:
        """Write one finished item atomically (``record["key"]`` names it)."""
        path = self._path(record["key"])
        text = json.dumps(jsonable(record), indent=1, allow_nan=True)
        with atomic_write(path, "w") as fh:
            fh.write(text + "\n")
        return path

    # -- the study file --------------------------------------------------------
    def write_study(self, **extra: Any) -> Path:
        """(Re)write ``study.json``: format, kind, settings, versions and ``extra``."""
        rec = dict(self.record)
        rec.update(format=FORMAT, kind=self.kind, settings=self.settings, versions=versions())
        rec.update(jsonable(extra))
        self.record = rec
        with atomic_write(self.study_path, "w") as fh:
            fh.write(json.dumps(rec, indent=2, allow_nan=True) + "\n")
        return self.study_path


def nan_to_none(v: Any) -> Any:
    """NaN as ``None`` (for tables read back from JSON)."""
    return None if isinstance(v, float) and math.isnan(v) else v
