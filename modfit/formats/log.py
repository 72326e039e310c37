"""The canonical behaviour log: one row per step, plus what produced it.

Schema: ``docs/log-format.md``. A :class:`BehaviourLog` is always valid: it
is checked (``modfit.formats.validate``) when built, and its columns carry
canonical dtypes, so two logs with the same content compare equal however
they were read. The checked steps are held as numpy columns; the DataFrame
``steps`` is built from them the first time it is asked for, so that
reading and fitting a log never import pandas.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from modfit.agent.spec import ReplayData
from modfit.errors import UserError
from modfit.formats.meta import SCHEMA_VERSION, LogMeta
from modfit.formats.validate import canonical_columns, check_names, factorize, validate_columns

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["SCHEMA_VERSION", "BehaviourLog", "LogMeta"]


class BehaviourLog:
    """Behaviour as one row per step, checked against the canonical schema.

    Parameters
    ----------
    steps : pandas.DataFrame or mapping of arrays
        One row per step, columns as in ``docs/log-format.md``; or the
        same as column name -> numpy array (as the readers build it, see
        :func:`modfit.formats.validate.validate_columns`).
    meta : LogMeta
        Task, modules and provenance.
    path : str, default "<memory>"
        Where the log came from; named in errors.
    validate : bool, default True
        Check the steps and give the columns their canonical dtypes. Only
        pass False for steps that already came out of a BehaviourLog.

    Raises
    ------
    modfit.errors.LogFormatError
        If a step does not follow the schema (the first offending row is
        named).

    Attributes
    ----------
    steps : pandas.DataFrame
        The steps, with canonical column order and dtypes, built on first
        use. Treat it as read-only: the log replays the checked columns it
        was built from, so to change steps, edit a copy and build a new
        BehaviourLog from it (which checks it again).
    meta : LogMeta
    path : str
    """

    def __init__(
        self,
        steps: pd.DataFrame | Mapping[str, Any],
        meta: LogMeta,
        *,
        path: str = "<memory>",
        validate: bool = True,
        _row_offset: int = 0,
        _row_lines: np.ndarray | None = None,
        _unit: str = "row",
        _header_row: int | None = None,
    ) -> None:
        if not isinstance(meta, LogMeta):
            raise TypeError(f"BehaviourLog: meta must be a LogMeta, got {type(meta).__name__}")
        self.meta = meta
        self.path = str(path)
        self._steps: pd.DataFrame | None = None
        self._columns: dict[str, Any] | None = None
        if isinstance(steps, Mapping):
            columns = dict(steps)
        else:
            import pandas as pd

            if not isinstance(steps, pd.DataFrame):
                raise TypeError(
                    "steps must be a pandas DataFrame or a mapping of column name -> array, "
                    f"got {type(steps).__name__}"
                )
            if not validate:
                self._steps = steps
            else:
                from modfit.formats.frames import columns_from_frame

                check_names([str(c) for c in steps.columns], meta, path=self.path,
                            header_row=_header_row)
                columns = columns_from_frame(steps)
        if validate:
            self._columns = validate_columns(
                columns, meta, path=self.path, row_offset=_row_offset, row_lines=_row_lines,
                unit=_unit, header_row=_header_row,
            )
        elif self._steps is None:
            self._columns = columns
        self._arrays: dict[str, np.ndarray] | None = None
        self._ranges: dict[str, tuple[int, int]] | None = None

    # ------------------------------------------------------------------ columns
    @property
    def steps(self) -> pd.DataFrame:
        """The steps as a DataFrame (built on first use)."""
        if self._steps is None:
            from modfit.formats.frames import frame_from_columns

            assert self._columns is not None
            self._steps = frame_from_columns(self._columns, self._canonical())
        return self._steps

    def _canonical(self) -> dict:
        return {c.name: c for c in canonical_columns(self.meta)}

    def _cols(self) -> dict[str, Any]:
        if self._columns is None:
            from modfit.formats.frames import columns_from_canonical_frame

            assert self._steps is not None
            self._columns = columns_from_canonical_frame(self._steps, self._canonical())
        return self._columns

    @property
    def column_names(self) -> list[str]:
        """The names of the step table's columns, in order."""
        if self._steps is not None:
            return [str(c) for c in self._steps.columns]
        return list(self._cols())

    # ------------------------------------------------------------------ basics
    def __repr__(self) -> str:
        return (
            f"BehaviourLog(task={self.meta.task!r}, subjects={len(self.subjects)}, "
            f"steps={len(self)}, path={self.path!r})"
        )

    def __len__(self) -> int:
        if self._steps is not None:
            return len(self._steps)
        return len(self._cols()["subject"])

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
            subj = self._cols()["subject"]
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
            cols = self._cols()
            names = self.module_names
            n, m = len(self), len(names)
            codes, uniques = factorize(cols["active"])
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
                states[:, j] = cols[f"state_{name}"]
                if not self.meta.shared_actions:
                    actions[:, j] = cols[f"action_{name}"]
                if f"reward_{name}" in cols:
                    module_rewards[:, j] = cols[f"reward_{name}"]
            if self.meta.shared_actions:
                actions = np.where(active, cols["action"][:, None], -1)
            self._arrays = {
                "episode": np.asarray(cols["episode"], dtype=np.int64),
                "active": active,
                "states": states,
                "actions": actions,
                "reward": np.asarray(cols["reward"], dtype=np.float64),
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
        meta = dataclasses.replace(
            self.meta, subjects={k: v for k, v in self.meta.subjects.items() if k in chosen}
        )
        columns = {name: _take(v, idx) for name, v in self._cols().items()}
        return BehaviourLog(columns, meta, path=self.path, validate=False)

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
        import pandas as pd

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


def _take(values: Any, idx: np.ndarray) -> Any:
    if isinstance(values, np.ndarray):  # masked arrays keep their mask
        return values[idx]
    if hasattr(values, "iloc"):
        return values.iloc[idx].reset_index(drop=True)
    return np.asarray(values)[idx]


def _short_list(items: list[str], n: int = 8) -> str:
    shown = ", ".join(repr(x) for x in items[:n])
    return shown + (f", ... ({len(items)} in all)" if len(items) > n else "")
