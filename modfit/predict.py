"""Per-step predictions of a fitted model on a log."""

from __future__ import annotations

import numpy as np
import pandas as pd

from modfit.agent.spec import index_within_runs
from modfit.errors import UserError
from modfit.fit import prepare_datasets
from modfit.formats.log import BehaviourLog
from modfit.models.registry import get_model


def predict(log: BehaviourLog, fits: pd.DataFrame, model: str | None = None) -> pd.DataFrame:
    """Log-probability of each observed step under each subject's fitted parameters.

    Parameters
    ----------
    log : BehaviourLog
    fits : DataFrame
        A FITS table (``FitResult.subjects_`` or a FITS.csv read back).
    model : str, optional
        Which model's rows to use (default: the only model in ``fits``).

    Returns
    -------
    DataFrame
        ``subject, condition, episode, step, logp`` and ``p``, the
        probability of the observed action(s).
    """
    names = sorted(fits["model"].unique())
    if model is None:
        if len(names) != 1:
            raise UserError(f"the fits hold several models {names}; choose one with --model")
        model = names[0]
    rows = fits[(fits["model"] == model) & fits["error"].isna()] if "error" in fits else fits
    m = get_model(model)
    by_condition = "condition" in rows and rows["condition"].notna().any()
    datasets, keys, failed = prepare_datasets(m, log, None, by_condition)
    names_p = m.spec(log.meta).names
    out = []
    for key, data in datasets.items():
        subject, cond = keys[key]
        sel = rows["subject"].astype(str) == str(subject)
        if cond is not None:
            sel &= rows["condition"].astype(str) == str(cond)
        if not sel.any():
            continue
        row = rows[sel].iloc[0]
        params = {n: float(row[n]) for n in names_p if n in row and not pd.isna(row[n])}
        logp = m.step_logprobs(params, data)
        episode = np.asarray(data.episode_index())
        step = index_within_runs(np.r_[True, episode[1:] != episode[:-1]])
        frame = pd.DataFrame(
            {"subject": subject, "condition": cond, "episode": episode, "step": step, "logp": logp}
        )
        out.append(frame)
    if not out:
        raise UserError(f"no subject of {log.path} has a fit of model {model!r}")
    table = pd.concat(out, ignore_index=True)
    table["p"] = np.exp(table["logp"])
    return table
