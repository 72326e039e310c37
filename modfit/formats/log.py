"""The canonical behaviour log: one row per step, plus what produced it.

Schema: ``docs/log-format.md``. A :class:`BehaviourLog` is always valid: it
is checked (``modfit.formats.validate``) when built, and its columns carry
canonical dtypes, so two logs with the same content compare equal however
they were read.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from modfit.agent.spec import ModuleSpec, ReplayData
from modfit.common import did_you_mean, jsonable, modfit_version
from modfit.errors import LogFormatError, UserError

SCHEMA_VERSION = 1


def _jsonable(value: Any) -> Any:
    """``value`` as plain JSON data (numpy scalars and arrays become lists and numbers)."""
    return jsonable(value, other="error")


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
    modfit_version: str = modfit_version()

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
        if not isinstance(version, int) or version > SCHEMA_VERSION:
            raise fail(
                f"schema_version {version!r}: this modfit reads schema versions up to "
                f"{SCHEMA_VERSION}; upgrade modfit",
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
        if not isinstance(data["shared_actions"], bool):
            raise fail(
                f"expected true or false, found {data['shared_actions']!r}", "shared_actions"
            )
        kwargs = dict(data)
        kwargs["notes"] = tuple(data.get("notes", ()))
        try:
            return cls(**kwargs)
        except (TypeError, ValueError, KeyError) as exc:
            raise fail(f"log metadata: {exc}") from None


class BehaviourLog:
    """Behaviour as one row per step, checked against the canonical schema.

    Parameters
    ----------
    steps : pandas.DataFrame
        One row per step, columns as in ``docs/log-format.md``.
    meta : LogMeta
        Task, modules and provenance.
    path : str, default "<memory>"
        Where the log came from; named in errors.
    validate : bool, default True
        Check the steps and give the columns their canonical dtypes. Only
        pass False for a frame that already came out of a BehaviourLog.

    Raises
    ------
    modfit.errors.LogFormatError
        If a step does not follow the schema (the first offending row is
        named).

    Attributes
    ----------
    steps : pandas.DataFrame
        The steps, with canonical column order and dtypes.
    meta : LogMeta
    path : str
    """

    def __init__(
        self,
        steps: pd.DataFrame,
        meta: LogMeta,
        *,
        path: str = "<memory>",
        validate: bool = True,
        _row_offset: int = 0,
        _unit: str = "row",
        _header_row: int | None = None,
    ) -> None:
        from modfit.formats.validate import validate_steps

        if not isinstance(meta, LogMeta):
            raise TypeError(f"BehaviourLog: meta must be a LogMeta, got {type(meta).__name__}")
        self.meta = meta
        self.path = str(path)
        if validate:
            steps = validate_steps(
                steps,
                meta,
                path=self.path,
                row_offset=_row_offset,
                unit=_unit,
                header_row=_header_row,
            )
        self.steps = steps
        self._arrays: dict[str, np.ndarray] | None = None
        self._ranges: dict[str, tuple[int, int]] | None = None

    # ------------------------------------------------------------------ basics
    def __repr__(self) -> str:
        return (
            f"BehaviourLog(task={self.meta.task!r}, subjects={len(self.subjects)}, "
            f"steps={len(self.steps)}, path={self.path!r})"
        )

    def __len__(self) -> int:
        return len(self.steps)

    @property
    def module_names(self) -> tuple[str, ...]:
        """Names of the modules, in the order of the ReplayData columns."""
        return self.meta.module_names

    @property
    def subjects(self) -> list[str]:
        """Subject identifiers, in order of first appearance."""
        return list(self._subject_ranges())

    def _subject_ranges(self) -> dict[str, tuple[int, int]]:
        if self._ranges is None:
            subj = self.steps["subject"].to_numpy(dtype=object)
            if len(subj) == 0:
                self._ranges = {}
            else:
                starts = np.flatnonzero(np.r_[True, subj[1:] != subj[:-1]])
                stops = np.r_[starts[1:], len(subj)]
                self._ranges = {
                    str(subj[a]): (int(a), int(b)) for a, b in zip(starts, stops, strict=True)
                }
        return self._ranges

    # ------------------------------------------------------------------ arrays
    def _all_arrays(self) -> dict[str, np.ndarray]:
        if self._arrays is None:
            df = self.steps
            names = self.module_names
            n, m = len(df), len(names)
            codes, uniques = pd.factorize(df["active"])
            table = np.zeros((len(uniques), m), dtype=bool)
            index = {name: j for j, name in enumerate(names)}
            for u, text in enumerate(uniques):
                for name in str(text).split("|"):
                    table[u, index[name]] = True
            active = table[codes] if n else np.zeros((0, m), dtype=bool)
            states = np.full((n, m), -1, dtype=np.int64)
            actions = np.full((n, m), -1, dtype=np.int64)
            module_rewards = np.full((n, m), np.nan, dtype=np.float64)
            for j, name in enumerate(names):
                states[:, j] = df[f"state_{name}"].to_numpy(dtype=np.int64, na_value=-1)
                if not self.meta.shared_actions:
                    actions[:, j] = df[f"action_{name}"].to_numpy(dtype=np.int64, na_value=-1)
                col = f"reward_{name}"
                if col in df.columns:
                    module_rewards[:, j] = df[col].to_numpy(dtype=np.float64, na_value=np.nan)
            if self.meta.shared_actions:
                shared = df["action"].to_numpy(dtype=np.int64)
                actions = np.where(active, shared[:, None], -1)
            self._arrays = {
                "episode": df["episode"].to_numpy(dtype=np.int64),
                "active": active,
                "states": states,
                "actions": actions,
                "reward": df["reward"].to_numpy(dtype=np.float64),
                "module_rewards": module_rewards,
            }
        return self._arrays

    def replay_data(self, subject: str) -> ReplayData:
        """One subject's steps as the arrays the kernels read.

        Parameters
        ----------
        subject : str
            A subject of :attr:`subjects`.

        Returns
        -------
        ReplayData
            ``episode [T]``, ``active [T, M]``, ``states [T, M]`` and
            ``actions [T, M]`` (``-1`` where inactive), ``reward [T]``,
            ``module_rewards [T, M]`` (NaN where unknown). Fresh arrays: the
            caller may modify them.
        """
        ranges = self._subject_ranges()
        key = str(subject)
        if key not in ranges:
            raise UserError(
                f"{self.path}: no subject {subject!r}; the log has {_short_list(list(ranges))}"
            )
        a, b = ranges[key]
        arr = self._all_arrays()
        return ReplayData(**{k: v[a:b].copy() for k, v in arr.items()})

    # ------------------------------------------------------------------ subsets
    def subset(self, subjects: str | Iterable[str]) -> BehaviourLog:
        """A log of some subjects only (in the order given).

        Parameters
        ----------
        subjects : str or iterable of str
            Subjects to keep.
        """
        if isinstance(subjects, str):
            subjects = [subjects]
        chosen = [str(s) for s in subjects]
        ranges = self._subject_ranges()
        missing = [s for s in chosen if s not in ranges]
        if missing:
            raise UserError(
                f"{self.path}: no subject {_short_list(missing)}; the log has "
                f"{_short_list(list(ranges))}"
            )
        if len(set(chosen)) != len(chosen):
            raise UserError(f"subset: subjects repeated in {chosen}")
        idx = np.concatenate(
            [np.arange(*ranges[s]) for s in chosen] or [np.zeros(0, dtype=np.int64)]
        )
        steps = self.steps.iloc[idx].reset_index(drop=True)
        meta = dataclasses.replace(
            self.meta, subjects={k: v for k, v in self.meta.subjects.items() if k in chosen}
        )
        return BehaviourLog(steps, meta, path=self.path, validate=False)

    @classmethod
    def concat(cls, logs: Sequence[BehaviourLog]) -> BehaviourLog:
        """Join logs of different subjects of the same task.

        Parameters
        ----------
        logs : sequence of BehaviourLog
            Logs with the same task, modules and action space; no subject
            may appear in two of them.

        Notes
        -----
        The first log's settings are kept (a note says so if they differ);
        sources and notes are joined; the generator is kept if all agree.
        """
        logs = list(logs)
        if not logs:
            raise ValueError("concat: no logs given")
        first = logs[0].meta
        seen: dict[str, str] = {}
        for log in logs:
            m = log.meta
            if (m.task, m.modules, m.shared_actions) != (
                first.task,
                first.modules,
                first.shared_actions,
            ):
                raise UserError(
                    f"concat: {log.path} is task {m.task!r} with modules {list(m.module_names)} "
                    f"(shared_actions={m.shared_actions}); {logs[0].path} is task {first.task!r} "
                    f"with modules {list(first.module_names)} "
                    f"(shared_actions={first.shared_actions})"
                )
            for s in log.subjects:
                if s in seen:
                    raise UserError(f"concat: subject {s!r} is in both {seen[s]} and {log.path}")
                seen[s] = log.path
        notes: list[str] = []
        for log in logs:
            notes.extend(n for n in log.meta.notes if n not in notes)
        if any(log.meta.settings != first.settings for log in logs):
            notes.append("concat: task settings differ between the joined logs; the first's kept")
        sources = []
        for log in logs:
            if log.meta.source not in sources:
                sources.append(log.meta.source)
        generators = [log.meta.generator for log in logs]
        subjects: dict = {}
        for log in logs:
            subjects.update(log.meta.subjects)
        meta = dataclasses.replace(
            first,
            source=" + ".join(sources),
            generator=first.generator if all(g == generators[0] for g in generators) else None,
            subjects=subjects,
            notes=tuple(notes),
        )
        steps = pd.concat([log.steps for log in logs], ignore_index=True)
        return cls(steps, meta, path=" + ".join(log.path for log in logs))

    # ------------------------------------------------------------------ equality
    def equals(self, other: BehaviourLog) -> bool:
        """True if both logs hold the same steps and metadata."""
        return (
            isinstance(other, BehaviourLog)
            and self.meta == other.meta
            and self.steps.shape == other.steps.shape
            and self.steps.equals(other.steps)
            and list(self.steps.dtypes) == list(other.steps.dtypes)
        )


def _short_list(items: list[str], n: int = 8) -> str:
    shown = ", ".join(repr(x) for x in items[:n])
    return shown + (f", ... ({len(items)} in all)" if len(items) > n else "")
