"""Certify the expert walkway fits: with the discounts at their fitted values, the
maximum-likelihood weights solve a convex program (log-sum-exp); the fit reports
how far its own optimum lies below the certified one."""

from __future__ import annotations

import numpy as np

from modfit.errors import UserError
from modfit.models.expert import ExpertData, ExpertModel, module_sign


def expert_design(params: dict, data: ExpertData) -> np.ndarray:
    """``X[t, a, k]``: utilities per unit weight (modules, then ``kappa``), discounts fixed."""
    T, M, A = data.D.shape
    X = np.zeros((T, A, M + 1))
    for j, m in enumerate(data.modules):
        unit = module_sign(m) * np.power(float(params[f"gamma_{m}"]), data.D[:, j, :])
        X[:, :, j] = np.where(np.isnan(unit) | ~data.active[:, j : j + 1], 0.0, unit)
    X[:, :, M] = np.cos(np.radians(data.turns))[None, :]
    return X


def certify_result(result, log, model: ExpertModel) -> None:
    """Add ``cert_loglik``, ``cert_gap`` and ``cert_status`` to ``result.subjects_``."""
    from modfit.checks.softmax_certify import certification_gap
    from modfit.fit import prepare_datasets

    if getattr(model, "kind", "") != "expert" or model.latent:
        raise UserError("--certify is for the expert walkway models with given active sets")
    spec = model.spec(log.meta)
    table = result.subjects_
    datasets, keys, _ = prepare_datasets(model, log, None, model.fit_by_condition)
    free = set(result.free)
    names = [f"w_{m}" for m in model.module_names(log.meta)] + ["kappa"]
    lower = np.array([spec.parameter(n).lower for n in names])
    upper = np.array([spec.parameter(n).upper for n in names])
    cols = {"cert_loglik": [], "cert_gap": [], "cert_status": []}
    for _, row in table.iterrows():
        key = row["subject"] if not isinstance(row["condition"], str) else (
            f"{row['subject']}@{row['condition']}"
        )
        if key not in datasets or isinstance(row.get("error"), str):
            for c in cols:
                cols[c].append(np.nan if c != "cert_status" else "not fitted")
            continue
        data = datasets[key]
        params = {n: float(row[n]) for n in spec.names}
        theta = np.array([params[n] for n in names])
        lo = np.where([n in free for n in names], lower, theta)
        hi = np.where([n in free for n in names], upper, theta)
        gap = certification_gap(
            theta, expert_design(params, data), data.actions, lower=lo, upper=hi
        )
        cols["cert_loglik"].append(gap["loglik_certified"])
        cols["cert_gap"].append(gap["gap"])
        cols["cert_status"].append(gap["status"])
    for c, values in cols.items():
        table[c] = values
