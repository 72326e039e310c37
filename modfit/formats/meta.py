"""The metadata of a behaviour log (:class:`LogMeta`): the bottom of ``modfit.formats``.

Both the log (``modfit.formats.log``) and its checks (``modfit.formats.validate``)
use it, so it imports neither: only the standard library, numpy, the error types
and the module specification.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any

from modfit.agent.spec import ModuleSpec
from modfit.common import did_you_mean, jsonable, modfit_version
from modfit.errors import LogFormatError

SCHEMA_VERSION = 1

def _jsonable(value: Any) -> Any:
    """``value`` as plain JSON data (numpy scalars and arrays become lists and numbers)."""
    return jsonable(value, other="error")


def _is_int(value: Any) -> bool:
    """A JSON whole number (not a boolean, not 2.0)."""
    return isinstance(value, int) and not isinstance(value, bool)


@dataclass(frozen=True)
class LogMeta:
    """What a behaviour log holds and where it came from.

    Parameters
    ----------
    task : str
        Task name: ``"gridworld"``, ``"foraging"``, ``"walkway"``,
        ``"bimanual"``, ``"bandit"``, ...
    modules : tuple of ModuleSpec
        The modules, in the order of the ``[T, M]`` arrays of ReplayData.
        Dicts ``{name, n_states, n_actions}`` are accepted.
    shared_actions : bool
        True: one ``action`` column; False: one ``action_<module>`` column
        per module.
    settings : dict
        The task's settings (JSON data).
    source : str
        What produced the log, e.g. ``"modfit simulate"``,
        ``"bimanual-csv:data.csv"``.
    generator : dict or None
        For simulated data: ``{"model", "variant", "seed", "params"}``.
    subjects : dict
        Per-subject facts, e.g. ``{"s01": {"params": {...}}}``.
    notes : tuple of str
        Free-form remarks, e.g. how choice labels were mapped.
    schema_version : int
        Version of the log schema (currently 1).
    modfit_version : str
        The modfit version that wrote the log.

    Notes
    -----
    ``settings``, ``generator`` and ``subjects`` are stored as plain JSON
    data (numpy values become numbers and lists, tuples become lists), so a
    LogMeta compares equal to itself after a round trip through a file.
    """

    task: str
    modules: tuple[ModuleSpec, ...]
    shared_actions: bool
    settings: dict = field(default_factory=dict)
    source: str = ""
    generator: dict | None = None
    subjects: dict = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    schema_version: int = SCHEMA_VERSION
    modfit_version: str = field(default_factory=modfit_version)

    def __post_init__(self) -> None:
        mods = []
        for m in self.modules:
            if isinstance(m, ModuleSpec):
                mods.append(m)
            elif isinstance(m, dict):
                mods.append(ModuleSpec(str(m["name"]), int(m["n_states"]), int(m["n_actions"])))
            else:
                raise TypeError(f"LogMeta.modules: expected ModuleSpec or dict, got {m!r}")
        if not mods:
            raise ValueError("LogMeta.modules: a log needs at least one module")
        names = [m.name for m in mods]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"LogMeta.modules: duplicated module names {dup}")
        if self.shared_actions and len({m.n_actions for m in mods}) > 1:
            raise ValueError(
                "LogMeta.modules: with shared actions every module has the same n_actions, got "
                + ", ".join(f"{m.name}={m.n_actions}" for m in mods)
            )
        if not isinstance(self.settings, dict) or not isinstance(self.subjects, dict):
            raise TypeError("LogMeta.settings and LogMeta.subjects must be dicts")
        if self.generator is not None and not isinstance(self.generator, dict):
            raise TypeError("LogMeta.generator must be a dict or None")
        if isinstance(self.notes, str):
            raise TypeError("LogMeta.notes must be a sequence of strings, not one string")
        set_ = object.__setattr__
        set_(self, "modules", tuple(mods))
        set_(self, "task", str(self.task))
        set_(self, "shared_actions", bool(self.shared_actions))
        set_(self, "settings", _jsonable(self.settings))
        set_(self, "generator", None if self.generator is None else _jsonable(self.generator))
        set_(self, "subjects", _jsonable(self.subjects))
        set_(self, "notes", tuple(str(n) for n in self.notes))
        set_(self, "source", str(self.source))
        set_(self, "schema_version", int(self.schema_version))
        set_(self, "modfit_version", str(self.modfit_version))

    @property
    def module_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.modules)

    def to_json_dict(self) -> dict:
        """The fields as JSON data (modules as ``{name, n_states, n_actions}`` dicts)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["modules"] = [dataclasses.asdict(m) for m in self.modules]
        out["notes"] = list(self.notes)
        return out

    @classmethod
    def from_json_dict(cls, data: Any, path: str = "<memory>", row: int | None = None) -> LogMeta:
        """Build a LogMeta from :meth:`to_json_dict` output, with errors naming ``path``.

        Parameters
        ----------
        data : dict
            The decoded JSON.
        path : str
            File named in errors.
        row : int, optional
            Line of the file holding the JSON, named in errors.
        """

        def fail(msg: str, fld: str | None = None) -> LogFormatError:
            return LogFormatError(path, msg, row=row, field=fld)

        if not isinstance(data, dict):
            raise fail(f"log metadata: expected a JSON object, found {type(data).__name__}")
        known = [f.name for f in dataclasses.fields(cls)]
        for key in data:
            if key not in known:
                raise fail(f"unknown log metadata field {key!r}{did_you_mean(key, known)}", key)
        for key in ("task", "modules", "shared_actions"):
            if key not in data:
                raise fail(f"log metadata has no {key!r}", key)
        version = data.get("schema_version", SCHEMA_VERSION)
        if not _is_int(version) or not 1 <= version <= SCHEMA_VERSION:
            newer = _is_int(version) and version > SCHEMA_VERSION
            raise fail(
                f"schema_version {version!r}: this modfit reads schema versions 1 to "
                f"{SCHEMA_VERSION}" + ("; upgrade modfit" if newer else ""),
                "schema_version",
            )
        mods = data["modules"]
        if not isinstance(mods, list) or not all(
            isinstance(m, dict) and set(m) == {"name", "n_states", "n_actions"} for m in mods
        ):
            raise fail(
                "expected a list of {name, n_states, n_actions} objects, found "
                f"{json.dumps(mods)[:80]}",
                "modules",
            )
        for m in mods:
            if not isinstance(m["name"], str):
                raise fail(f"expected a module name as text, found {m['name']!r}", "modules")
            for key in ("n_states", "n_actions"):
                if not _is_int(m[key]):
                    raise fail(
                        f"module {m['name']!r}: expected {key} as a whole number, found "
                        f"{m[key]!r}",
                        "modules",
                    )
        if not isinstance(data["shared_actions"], bool):
            raise fail(
                f"expected true or false, found {data['shared_actions']!r}", "shared_actions"
            )
        if not isinstance(data["task"], str) or not data["task"].strip():
            raise fail(f"expected the task's name as text, found {data['task']!r}", "task")
        for key in ("source", "modfit_version"):
            if key in data and not isinstance(data[key], str):
                raise fail(f"expected text, found {data[key]!r}", key)
        notes = data.get("notes", [])
        if not isinstance(notes, list) or not all(isinstance(n, str) for n in notes):
            raise fail(f"expected a list of text, found {json.dumps(notes)[:80]}", "notes")
        kwargs = dict(data)
        kwargs["notes"] = tuple(data.get("notes", ()))
        try:
            return cls(**kwargs)
        except (TypeError, ValueError, KeyError) as exc:
            raise fail(f"log metadata: {exc}") from None
