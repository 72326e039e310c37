"""A choice log (bandit, bimanual) as JSON messages that Foxglove's plot panel draws.

:func:`write_foxglove_choices` writes one MCAP file (``mcap``'s writer, JSON
messages with a JSON schema, which Foxglove reads without a plugin): one
topic per subject, ``/choices/SUBJECT``, one message per trial (step of the
log), schema ``modfit.Choice`` (encoding ``jsonschema``; the schema lists
the fields below and requires the ones every message has):

- ``subject`` (text), ``episode`` and ``step`` (the log's), ``trial`` (the
  trial's number within the subject, 0, 1, ... across episodes),
  ``condition`` (text, when the log has one);
- ``choice`` (the choice code, a log with one action for every module) or
  ``choice_<module>`` (one per module: ``choice_left``, ``choice_right``);
- ``reward`` (the summed reward) and ``reward_<module>`` where it is known;
- every numeric ``info_<key>`` column as it is (``info_rt_ms``, ...);
- with fitted parameters (``modfit convert LOG --foxglove OUT.mcap --fits
  FITS.csv``): ``p`` and ``logp``, the fitted probability of the observed
  choice(s) and its logarithm (:func:`modfit.predict.predict`), and, for a
  log of one module with two choices, ``p_1``, the fitted probability of
  choice code 1 (``p`` when the choice was 1, ``1 - p`` when it was 0).

Time base. Choice logs have no clock: trial ``k`` of a subject is at ``k /
rate`` seconds (``--rate``, default :data:`CHOICE_RATE`, one trial a second),
every subject's topic starting at 0 s, so that the plot panel lays subjects
over each other. Log time, publish time and sequence are set; the messages
carry no time field of their own.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any

import numpy as np

from modfit.errors import UserError
from modfit.formats.atomic import atomic_path

__all__ = ["CHOICE_RATE", "CHOICE_SCHEMA_NAME", "CHOICE_TASKS", "choice_schema",
           "write_foxglove_choices"]

CHOICE_RATE = 1.0
"""Trials per second of the time base (a display convention: the logs have no clock)."""
CHOICE_SCHEMA_NAME = "modfit.Choice"
CHOICE_TASKS = ("bandit", "bimanual")


def _fields(log) -> list[tuple[str, str, str]]:
    """``(field, column, JSON type)`` of every message field taken from the log's columns."""
    names = log.column_names
    out = [("subject", "subject", "string"), ("episode", "episode", "integer"),
           ("step", "step", "integer")]
    if "condition" in names:
        out.append(("condition", "condition", "string"))
    if log.meta.shared_actions:
        out.append(("choice", "action", "integer"))
    else:
        out += [(f"choice_{m.name}", f"action_{m.name}", "integer") for m in log.meta.modules]
    out.append(("reward", "reward", "number"))
    out += [(c, c, "number") for c in names if c.startswith("reward_")]
    from pandas.api.types import is_bool_dtype, is_integer_dtype, is_numeric_dtype

    steps = log.steps
    for c in names:
        kind = steps[c].dtype
        if c.startswith("info_") and is_numeric_dtype(kind) and not is_bool_dtype(kind):
            out.append((c, c, "integer" if is_integer_dtype(kind) else "number"))
    return out


def choice_schema(log, with_fits: bool) -> dict:
    """The JSON schema of the messages :func:`write_foxglove_choices` writes for ``log``."""
    props: dict[str, dict[str, Any]] = {name: {"type": kind} for name, _, kind in _fields(log)}
    props["trial"] = {"type": "integer"}
    optional = {n for n in props if n.startswith(("reward_", "info_"))} | {"condition"}
    if with_fits:
        props["p"] = {"type": "number", "minimum": 0, "maximum": 1}
        props["logp"] = {"type": "number"}
        optional |= {"p", "logp"}  # a subject without a usable fit has none
        if _binary(log):
            props["p_1"] = {"type": "number", "minimum": 0, "maximum": 1}
            optional.add("p_1")
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": CHOICE_SCHEMA_NAME, "type": "object", "properties": props,
            "required": sorted(n for n in props if n not in optional),
            "additionalProperties": False}


def _binary(log) -> bool:
    return len(log.meta.modules) == 1 and log.meta.modules[0].n_actions == 2


def _value(v, kind: str):
    import pandas as pd

    if pd.isna(v):
        return None
    if kind == "integer":
        return int(v)
    if kind == "number":
        v = float(v)
        return v if math.isfinite(v) else None
    return str(v)


def write_foxglove_choices(log, path: str | os.PathLike, *, predictions=None,
                           rate: float = CHOICE_RATE) -> dict:
    """Write a choice log as one JSON message per trial, atomically.

    Parameters
    ----------
    log : BehaviourLog
        Of task ``bandit`` or ``bimanual``.
    path : str or PathLike
        The MCAP file; it appears only complete.
    predictions : DataFrame, optional
        :func:`modfit.predict.predict`'s table (``subject, episode, step, logp,
        p``) for ``log``: adds ``p`` and ``logp`` (and ``p_1``) to the
        trials it covers.
    rate : float
        Trials per second of the time base.

    Returns
    -------
    dict
        The number of messages on each topic.

    Raises
    ------
    modfit.errors.UserError
        For a log of another task, or a rate that is not a positive number.
    """
    import pandas as pd
    from mcap.writer import CompressionType, Writer

    if log.meta.task not in CHOICE_TASKS:
        raise UserError(f"{log.path}: a {log.meta.task!r} log; --foxglove writes walkway-vr logs "
                        f"and choice logs ({', '.join(CHOICE_TASKS)})")
    if not (rate > 0 and math.isfinite(rate)):
        raise UserError(f"--rate {rate}: expected a positive number of trials per second")
    fields = _fields(log)
    steps = log.steps
    cols = {c: steps[c].tolist() for _, c, _ in fields}
    p = logp = None
    if predictions is not None:
        index = pd.MultiIndex.from_frame(steps[["subject", "episode", "step"]].astype(
            {"subject": str, "episode": np.int64, "step": np.int64}))
        pred = predictions.astype({"subject": str, "episode": np.int64, "step": np.int64})
        pred = pred.set_index(["subject", "episode", "step"])
        p = pred["p"].reindex(index).to_numpy(float)
        logp = pred["logp"].reindex(index).to_numpy(float)
    binary = _binary(log)
    counts: dict[str, int] = {}
    schema = choice_schema(log, predictions is not None)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library="modfit")
        w.add_metadata("modfit", {
            "task": log.meta.task, "source": str(log.meta.source or log.path),
            "rate_hz": repr(float(rate)),
            "time_base": "trial k of a subject at k / rate_hz s; every subject from 0 s"})
        sid = w.register_schema(CHOICE_SCHEMA_NAME, "jsonschema", json.dumps(schema).encode())
        channels: dict[str, int] = {}
        trial_of: dict[str, int] = {}
        messages = []
        for i in range(len(steps)):
            msg: dict[str, Any] = {}
            for name, col, kind in fields:
                v = _value(cols[col][i], kind)
                if v is not None:
                    msg[name] = v
            subject = msg["subject"]
            k = trial_of.get(subject, 0)
            trial_of[subject] = k + 1
            msg["trial"] = k
            if p is not None and logp is not None and not math.isnan(p[i]):
                msg["p"], msg["logp"] = float(p[i]), float(logp[i])
                if binary:
                    msg["p_1"] = float(p[i]) if msg["choice"] == 1 else 1.0 - float(p[i])
            topic = f"/choices/{subject}"
            if topic not in channels:
                channels[topic] = w.register_channel(topic, "json", sid)
            messages.append((k, channels[topic], msg))
            counts[topic] = counts.get(topic, 0) + 1
        messages.sort(key=lambda m: m[0])  # in time order (stable: subjects as in the log)
        for k, channel, msg in messages:
            t = round(k * 1e9 / rate)
            w.add_message(channel, log_time=t, data=json.dumps(msg).encode(), publish_time=t,
                          sequence=k)
        w.finish()
    return counts
