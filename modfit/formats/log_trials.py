"""The recorded walkway trials behind a walkway-vr log, with their scenes.

A walkway-vr log (read from a folder of ``.data`` files, from a foreign
recording through a map, or a canonical CSV or MCAP written from either)
holds per-step features, not every object at every sample. The trials
themselves are read again from where ``meta.source`` says the log came
from: ``walkway-vr:FOLDER`` or ``recording:REC`` (with the map named in
``meta.settings.recording.map``), the way the walker model finds them.
"""

from __future__ import annotations

from pathlib import Path

from modfit.errors import UserError
from modfit.formats.walkway_trials import WalkwayTrial

__all__ = ["trial_name", "walkway_trials_of"]


def trial_name(trial: WalkwayTrial) -> str:
    """``SUBJECT_TRIAL_TASK``: the ``.data`` file's stem, as route queries name a trial."""
    return f"{trial.subject}_{trial.trial}_{trial.task}"


def walkway_trials_of(log) -> list[WalkwayTrial]:
    """The trials of ``log`` in the log's order (subject by subject, episode by episode).

    Parameters
    ----------
    log : BehaviourLog
        A log of task ``walkway-vr`` whose ``meta.source`` is
        ``walkway-vr:FOLDER`` or ``recording:REC``.

    Returns
    -------
    list of WalkwayTrial

    Raises
    ------
    modfit.errors.UserError
        For a log of another task, a source that names no recordings, or
        recordings no longer holding a trial of the log.
    """
    import numpy as np

    where = log.path or "the log"
    if log.meta.task != "walkway-vr":
        raise UserError(f"{where}: a {log.meta.task!r} log; expected a walkway-vr log")
    source = str(log.meta.source or "")
    kind, _, root = source.partition(":")
    if kind not in ("walkway-vr", "recording") or not root:
        raise UserError(
            f"{where}: the log's source is {source!r}; the scenes (every object at every sample) "
            "are read from the recordings a walkway-vr log names as its source "
            "(walkway-vr:FOLDER or recording:REC)")
    steps = log.steps
    if "info_trial" not in steps.columns:
        raise UserError(f"{where}: no column info_trial; expected a walkway-vr log")
    subjects = steps["subject"].astype(str).to_numpy()
    numbers = steps["info_trial"].to_numpy(dtype=np.int64)
    wanted: list[tuple[str, int]] = []
    for key in zip(subjects.tolist(), numbers.tolist(), strict=True):
        if not wanted or wanted[-1] != key:
            wanted.append(key)
    if not Path(root).exists():
        raise UserError(f"{where}: the log was read from {root}, which is no longer there; "
                        "the scenes are read from it")
    if kind == "walkway-vr":
        from modfit.formats.walkway_trials import read_walkway_trials

        trials = read_walkway_trials(root, subjects=sorted({s for s, _ in wanted}))
    else:
        from modfit.formats.recording_log import read_recording_trials

        rec = (log.meta.settings or {}).get("recording") or {}
        if not isinstance(rec, dict) or not rec.get("map"):
            raise UserError(f"{where}: the log says it was read from the recording {root} but "
                            "not through which map (settings.recording.map)")
        trials = read_recording_trials(root, rec["map"],
                                       allow_truncated=bool(rec.get("allow_truncated")),
                                       subjects=sorted({s for s, _ in wanted}))
    missing = [f"{s}/{t}" for s, t in wanted if (s, t) not in trials]
    if missing:
        raise UserError(f"{root}: trial(s) {', '.join(missing[:10])} of {where} are no longer "
                        "there")
    return [trials[key] for key in wanted]
