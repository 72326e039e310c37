"""Whole walkway VR trials with their scenes: what the walker model and route prediction read.

:func:`~modfit.formats.walkway_vr.read_walkway_vr` turns the recordings into
a step log of per-step features (nearest object, angles). The walker model
(:mod:`modfit.models.walker`) and route prediction need more: every object
present at every sample, the path oriented the way it is walked, and the
file's own line numbers (route queries name lines). :func:`read_walkway_trials`
reads them with the same parser, so every malformed line is refused with its
file, line and field exactly as the log reader refuses it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from modfit.errors import LogFormatError

__all__ = ["PER_SAMPLE_FIELDS", "PER_TRIAL_FIELDS", "WalkwayTrial", "read_walkway_trials",
           "trial_files", "trial_from_samples", "trial_up_to"]



@dataclass(frozen=True, eq=False)
class WalkwayTrial:
    """One recorded trial: the walker's samples and the scene at each of them.

    Attributes
    ----------
    subject, trial, task : str, int, int
        From the file name ``SS_TRIAL_TASK.data``.
    condition : str
        ``none``, ``obst``, ``targ`` or ``both`` (the TASK code).
    file : Path
    lines : ndarray [N] of int64
        0-based line number in the file of each sample (blank lines are no sample).
    xy : ndarray [N, 2]
        Positions (m), the file's ``x, z``.
    heading : ndarray [N]
        The file's heading in modfit's convention (degrees counter-clockwise
        from ``+x``; ``90 - file heading``).
    targets, obstacles : tuple of ndarray [K_t, 2]
        The objects present at each sample.
    waypoints : ndarray [W, 2]
        The path, oriented the way the trial is walked (start nearer the
        files' last waypoint: reversed, as :func:`read_walkway_vr` does).
    reversed : bool
    """

    subject: str
    trial: int
    task: int
    condition: str
    file: Path
    lines: np.ndarray
    xy: np.ndarray
    heading: np.ndarray
    targets: tuple
    obstacles: tuple
    waypoints: np.ndarray
    reversed: bool

    @property
    def n_samples(self) -> int:
        return int(self.xy.shape[0])

    def sample_of_line(self, line: int) -> int:
        """The sample index of 0-based file line ``line``; -1 if no sample is on it."""
        k = int(np.searchsorted(self.lines, int(line)))
        return k if k < len(self.lines) and int(self.lines[k]) == int(line) else -1


def trial_files(path: str | Path) -> dict[tuple[str, int], Path]:
    """``{(subject, trial): file}`` of a walkway-vr folder, subject folder or one file.

    Raises
    ------
    modfit.errors.LogFormatError
        No such file or folder, no ``.data`` files, a file name not of the
        form ``SS_TRIAL_TASK.data``, or a trial found twice.
    """
    from modfit.formats.walkway_vr import _NAME, _find_files

    out: dict[tuple[str, int], Path] = {}
    for f in _find_files(Path(path)):
        m = _NAME.match(f.name)
        if not m:
            raise LogFormatError(
                f, "file name does not match SS_TRIAL_TASK.data (subject, trial and task as "
                "integers, e.g. 31_5_1.data)")
        key = (m.group(1), int(m.group(2)))
        if key in out:
            raise LogFormatError(f, f"trial {key[1]} of subject {key[0]} also in {out[key]}")
        out[key] = f
    return out


def read_walkway_trial(file: str | Path) -> WalkwayTrial:
    """One ``SS_TRIAL_TASK.data`` file as a :class:`WalkwayTrial` (every line checked)."""
    from modfit.formats.walkway_vr import _NAME, CONDITIONS, read_trial_samples

    f = Path(file)
    m = _NAME.match(f.name)
    if not m:
        raise LogFormatError(f, "file name does not match SS_TRIAL_TASK.data")
    task = int(m.group(3))
    if task not in CONDITIONS:
        raise LogFormatError(f, f"TASK {task} in the file name: expected 1, 2, 3 or 4")
    return trial_from_samples(read_trial_samples(f), m.group(1), int(m.group(2)), task, f)


def trial_from_samples(samples: list[tuple], subject: str, trial: int, task: int,
                       file: Path) -> WalkwayTrial:
    """A :class:`WalkwayTrial` of samples as :func:`~modfit.formats.walkway_vr.read_trial_samples`
    gives them (``(line, t, x, z, heading_vr, targets, obstacles, waypoints)``, ``line``
    1-based): the one place where the ``.data`` files and foreign recordings become trials."""
    from modfit.formats.walkway_vr import CONDITIONS

    xy = np.array([[s[2], s[3]] for s in samples], dtype=float)
    heading = np.array([(90.0 - s[4] + 180.0) % 360.0 - 180.0 for s in samples])
    wp = np.ascontiguousarray(samples[0][7], dtype=float)
    rev = bool(math.hypot(*(xy[0] - wp[-1])) < math.hypot(*(xy[0] - wp[0])))
    if rev:
        wp = np.ascontiguousarray(wp[::-1])
    return WalkwayTrial(
        subject=str(subject), trial=int(trial), task=task, condition=CONDITIONS[task][0],
        file=Path(file), lines=np.array([s[0] - 1 for s in samples], dtype=np.int64), xy=xy,
        heading=heading,
        targets=tuple(np.ascontiguousarray(s[5], dtype=float).reshape(-1, 2) for s in samples),
        obstacles=tuple(np.ascontiguousarray(s[6], dtype=float).reshape(-1, 2)
                        for s in samples),
        waypoints=wp, reversed=rev)


_CACHE: dict[tuple[str, int, int], WalkwayTrial] = {}


def read_walkway_trials(path: str | Path, subjects=None) -> dict[tuple[str, int], WalkwayTrial]:
    """Every trial of a walkway-vr folder (``subjSS/`` subfolders), subject folder or file.

    Parameters
    ----------
    path : str or Path
    subjects : iterable of str or int, optional
        Keep only these subjects.

    Returns
    -------
    dict
        ``{(subject, trial): WalkwayTrial}`` in subject and trial order.
        Files already read in this process (same path, size and modification
        time) are not parsed again.

    Raises
    ------
    modfit.errors.LogFormatError
        As :func:`trial_files`, or a malformed line (named by line and field).
    """
    files = trial_files(path)
    if subjects is not None:
        wanted = {str(s).removeprefix("subj") for s in subjects}
        files = {k: v for k, v in files.items() if k[0] in wanted}
    out = {}
    for key in sorted(files, key=lambda k: (int(k[0]), k[1])):
        f = files[key]
        st = f.stat()
        ck = (str(f.resolve()), st.st_size, st.st_mtime_ns)
        if ck not in _CACHE:
            _CACHE[ck] = read_walkway_trial(f)
        out[key] = _CACHE[ck]
    return out


#: The fields of :class:`WalkwayTrial` with one entry per sample (cut after the origin).
PER_SAMPLE_FIELDS = ("lines", "xy", "heading", "targets", "obstacles")
#: The fields of :class:`WalkwayTrial` that describe the whole trial (kept as they are).
PER_TRIAL_FIELDS = ("subject", "trial", "task", "condition", "file", "waypoints", "reversed")


def trial_up_to(trial: WalkwayTrial, sample: int) -> WalkwayTrial:
    """``trial`` up to and including ``sample``: what a route prediction from there may use.

    The per-sample fields (:data:`PER_SAMPLE_FIELDS`) are cut after
    ``sample`` (copies, not views); the whole-trial fields are kept.
    """
    end = int(sample) + 1
    if not 0 < end <= trial.n_samples:
        raise IndexError(f"sample {sample} of a trial of {trial.n_samples} samples")
    cut: dict[str, Any] = {}
    for name in PER_SAMPLE_FIELDS:
        value = getattr(trial, name)
        cut[name] = value[:end].copy() if isinstance(value, np.ndarray) else tuple(value[:end])
    return dataclasses.replace(trial, **cut)
