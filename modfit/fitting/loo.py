"""PSIS-LOO model comparison from posterior files (ArviZ ``loo``; Vehtari et al. 2017).

Each posterior file (``FITS.nc`` written by ``modfit fit --sampler nuts``)
holds a ``log_likelihood`` group; :func:`loo_table` gives each model's
expected log predictive density ``elpd_loo``, its standard error, the
effective number of parameters ``p_loo``, and how many observations have a
Pareto ``k`` above 0.7 (where the importance-sampling estimate is unreliable;
ArviZ's threshold for ``S`` draws is ``min(1 - 1/log10(S), 0.7)``).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from modfit.errors import UserError

__all__ = ["read_posterior", "loo_table", "PARETO_K_BAD"]

PARETO_K_BAD = 0.7


def read_posterior(path: str | os.PathLike):
    """An ``InferenceData`` with a ``log_likelihood`` group, or a one-line UserError."""
    import arviz as az

    path = Path(path)
    if not path.exists():
        raise UserError(f"{path}: no such posterior file")
    try:
        idata = az.from_netcdf(path)
    except Exception as exc:  # h5netcdf / xarray raise several types for a bad file
        raise UserError(f"{path}: not a readable netCDF posterior ({exc})") from None
    if "log_likelihood" not in idata.groups():
        raise UserError(f"{path}: the posterior has no log_likelihood group; refit with "
                        "'modfit fit --sampler nuts'")
    return idata


def _constant(idata) -> np.ndarray:
    """Observations whose log-likelihood is the same at every draw: their LOO term is exact.

    ArviZ reports ``k = inf`` for them (nothing to smooth); they are not counted as bad.
    """
    ll = idata.log_likelihood[list(idata.log_likelihood.data_vars)[0]]
    v = ll.stack(sample=("chain", "draw")).values
    v = v.reshape(-1, v.shape[-1])
    return (v.max(axis=1) - v.min(axis=1)) <= 1e-12 * np.maximum(1.0, np.abs(v[:, 0]))


def model_name(idata, path: str | os.PathLike) -> str:
    """The model a posterior file belongs to (its ``modfit_model`` attribute, else the name)."""
    return str(idata.posterior.attrs.get("modfit_model", Path(path).stem))


def loo_table(paths: Sequence[str | os.PathLike], names: Sequence[str] | None = None
              ) -> pd.DataFrame:
    """PSIS-LOO of each posterior file, best model first.

    Parameters
    ----------
    paths : list of path
        Posterior netCDF files, one model each.
    names : list of str, optional
        Model names (default: the files' ``modfit_model`` attribute).

    Returns
    -------
    DataFrame
        Index ``model``; columns ``elpd_loo, se_loo, p_loo, elpd_diff, se_diff,
        n_obs_loo, pareto_k_bad`` (observations with ``k > 0.7``, leaving out those
        whose log-likelihood is the same at every draw, whose LOO term is exact). ``attrs``
        ``warnings``: one line per model with bad Pareto ``k`` values.

    Warns
    -----
    UserWarning
        When a model has observations with Pareto ``k > 0.7``.
    """
    import arviz as az

    loos, notes = {}, []
    n_obs, bad_k = {}, {}
    for i, p in enumerate(paths):
        idata = read_posterior(p)
        name = names[i] if names is not None else model_name(idata, p)
        if name in loos:
            raise UserError(f"{p}: model {name!r} appears twice; compare different models")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            loos[name] = az.loo(idata, pointwise=True)
        k = np.asarray(loos[name].pareto_k).ravel()
        n_obs[name] = int(k.size)
        bad = int(np.sum((k > PARETO_K_BAD) & ~_constant(idata)))
        bad_k[name] = bad
        if bad:
            notes.append(f"{name}: {bad} of {k.size} observations have Pareto k > "
                         f"{PARETO_K_BAD} (PSIS-LOO unreliable for them)")
    sizes = set(n_obs.values())
    if len(loos) > 1 and len(sizes) > 1:
        raise UserError(
            "the posteriors hold different numbers of observations "
            f"({', '.join(f'{m}: {n}' for m, n in n_obs.items())}); PSIS-LOO compares "
            "models fitted to the same data"
        )
    rows = []
    for name, lo in loos.items():
        rows.append({"model": name, "elpd_loo": float(lo.elpd_loo), "se_loo": float(lo.se),
                     "p_loo": float(lo.p_loo), "n_obs_loo": n_obs[name],
                     "pareto_k_bad": bad_k[name]})
    table = pd.DataFrame(rows).set_index("model")
    best = table["elpd_loo"].idxmax()
    ref = np.asarray(loos[best].loo_i).ravel()
    diffs, ses = [], []
    for name in table.index:
        d = ref - np.asarray(loos[name].loo_i).ravel()
        diffs.append(float(d.sum()))
        ses.append(float(np.sqrt(d.size * np.var(d))) if name != best else 0.0)
    table["elpd_diff"], table["se_diff"] = diffs, ses
    table = table.sort_values("elpd_loo", ascending=False)[
        ["elpd_loo", "se_loo", "p_loo", "elpd_diff", "se_diff", "n_obs_loo", "pareto_k_bad"]]
    table.attrs["warnings"] = notes
    for n in notes:
        warnings.warn(n, UserWarning, stacklevel=2)
    return table
