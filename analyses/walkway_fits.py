"""Fits per subject and condition, normalised weights, the key claim and latent active sets.

Steps 1 and 2 of :mod:`analyses.walkway_human`: the expert modular fit per
subject and condition (weights, discounts, persistence; SEs from the Laplace
approximation), the normalised weights ``w_m / sum w`` (SEs by sampling the
Laplace posterior), the test of the key claim (the obstacle weight higher when
obstacles are instructed, the target weight higher when targets are), and
``walkway-expert-latent``'s most probable active set per trial.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

CONDITIONS = ("none", "obst", "targ", "both")
MODULES = ("target", "obstacle", "path")


def condition_datasets(log, subjects=None) -> dict:
    """``{"<subject>@<condition>": ExpertData}`` (the expert model's features)."""
    from modfit.fit import prepare_datasets
    from modfit.models.registry import get_model

    datasets, _, failed = prepare_datasets(get_model("walkway-expert"), log, subjects, True)
    if failed:
        raise RuntimeError(f"could not prepare {failed}")
    return datasets


# 1. fits, normalised weights, the key claim
def _normalised_draws(fit, spec, n=2000, seed=0) -> dict:
    """Mean and SD of ``w_m / sum w`` under the Laplace posterior of ``fit``."""
    from modfit.fitting.transforms import Transform

    names = [f"w_{m}" for m in MODULES]
    w = np.array([fit.params[n] for n in names])
    est = w / w.sum() if w.sum() > 0 else np.full(len(w), np.nan)
    se = np.full(len(w), np.nan)
    if fit.z is not None and fit.cov_z is not None and fit.hessian_pd:
        params = [spec.parameter(n) for n in fit.free]
        tr = Transform.for_params(params)
        rng = np.random.default_rng(seed)
        try:
            Z = rng.multivariate_normal(fit.z, fit.cov_z, size=n)
            X = tr.to_natural(Z)
            W = np.tile(w, (n, 1))
            for j, nm in enumerate(names):
                if nm in fit.free:
                    W[:, j] = X[:, list(fit.free).index(nm)]
            se = (W / W.sum(axis=1, keepdims=True)).std(axis=0)
        except (np.linalg.LinAlgError, ValueError):
            pass
    return {"est": est, "se": se}


def fit_conditions(log, model: str, *, starts: int, fixed=None, free=None, seed=0) -> pd.DataFrame:
    """Per subject and condition fit of ``model``; adds normalised weights and their SEs."""
    from modfit.fit import fit
    from modfit.models.registry import get_model

    res = fit(log, model, starts=starts, fixed=fixed, free=free, seed=seed,
              by_condition=True, progress=False)
    spec = get_model(model).spec(log.meta)
    table = res.subjects_.copy()
    norm = {}
    for f in res.fits:
        norm[(str(f.subject), str(f.condition))] = _normalised_draws(f, spec)
    for j, m in enumerate(MODULES):
        table[f"wn_{m}"] = [norm[(str(s), str(c))]["est"][j]
                            for s, c in zip(table["subject"], table["condition"], strict=True)]
        table[f"se_wn_{m}"] = [norm[(str(s), str(c))]["se"][j]
                               for s, c in zip(table["subject"], table["condition"], strict=True)]
    table["loglik_per_step"] = table["loglik"] / table["n_obs"]
    table["subject"] = table["subject"].astype(str)
    return table.sort_values(["subject", "condition"]).reset_index(drop=True)


def claim_test(table: pd.DataFrame) -> dict:
    """Does the normalised obstacle (target) weight rise when obstacles (targets) matter?

    Per subject: ``mean(obst, both) - mean(none, targ)`` of ``wn_obstacle`` and
    ``mean(targ, both) - mean(none, obst)`` of ``wn_target``; the number of
    subjects with a positive difference and a one-sided sign-test p-value.
    """
    from scipy.stats import binomtest

    out = {}
    tests = {"obstacle": (("obst", "both"), ("none", "targ")),
             "target": (("targ", "both"), ("none", "obst"))}
    for m, (hi, lo) in tests.items():
        col = f"wn_{m}"
        piv = table.pivot_table(index="subject", columns="condition", values=col).reindex(
            columns=list(CONDITIONS))
        diff = piv[list(hi)].mean(axis=1) - piv[list(lo)].mean(axis=1)
        diff = diff.dropna()
        n_pos = int((diff > 0).sum())
        n = int(len(diff))
        means = piv.mean(axis=0)
        out[m] = {
            "weight": col,
            "instructed": list(hi),
            "not_instructed": list(lo),
            "per_subject_diff": {str(k): float(v) for k, v in diff.items()},
            "mean_diff": float(diff.mean()) if n else math.nan,
            "n_positive": n_pos,
            "n_subjects": n,
            "sign_test_p_one_sided": float(binomtest(n_pos, n, 0.5, alternative="greater").pvalue)
            if n else math.nan,
            "mean_over_subjects": {str(c): float(means.get(c, math.nan)) for c in CONDITIONS},
            "holds_on_mean": bool(means[list(hi)].min() > means[list(lo)].max())
            if means.notna().all() else False,
        }
    return out


def weight_means(table: pd.DataFrame, cols) -> dict:
    """Mean and SD over subjects per condition of the columns ``cols``."""
    out = {}
    for c in CONDITIONS:
        sub = table[table["condition"] == c]
        if sub.empty:
            continue
        out[c] = {col: {"mean": float(sub[col].mean()), "sd": float(sub[col].std(ddof=1))
                        if len(sub) > 1 else math.nan} for col in cols}
    return out


# 2. latent activation
def latent_agreement(log, *, starts: int, seed=0) -> tuple[dict, pd.DataFrame]:
    """Fit ``walkway-expert-latent`` per subject; the MAP active set per trial."""
    from modfit.fit import fit, prepare_datasets
    from modfit.models.expert import latent_posteriors, set_label
    from modfit.models.registry import get_model

    model = get_model("walkway-expert-latent")
    res = fit(log, model.name, starts=starts, seed=seed, progress=False)
    datasets, _, _ = prepare_datasets(model, log, None, False)
    rows = []
    for f in res.fits:
        data = datasets[str(f.subject)]
        post = latent_posteriors(model, f.params, data)
        sets = model.candidate_sets(data.modules)
        labels = [set_label(s, data.modules) for s in sets]
        fr = data.frame
        for e in range(post.shape[0]):
            first = np.flatnonzero(data.episode == e)[0]
            instructed = set_label(data.instructed[first], data.modules)
            rows.append({
                "subject": str(f.subject), "trial": int(fr["info_trial"].iloc[first]),
                "condition": str(fr["condition"].iloc[first]), "instructed": instructed,
                "inferred": labels[int(post[e].argmax())],
                "p_inferred": float(post[e].max()),
                "p_instructed": float(post[e, labels.index(instructed)]),
                **{f"post_{lab}": float(p) for lab, p in zip(labels, post[e], strict=True)},
            })
    trials = pd.DataFrame(rows)
    trials["agree"] = trials["instructed"] == trials["inferred"]
    params = res.subjects_.copy()
    order = [set_label(s, MODULES) for s in model.candidate_sets(MODULES)]
    conf = pd.crosstab(trials["instructed"], trials["inferred"]).reindex(
        index=order, columns=order, fill_value=0)
    by_cond = trials.groupby("condition")["agree"].mean()
    summary = {
        "agreement": {**{c: float(by_cond.get(c, math.nan)) for c in CONDITIONS},
                      "overall": float(trials["agree"].mean())},
        "chance": 1.0 / len(order),
        "n_trials": int(len(trials)),
        "confusion": {"rows_instructed_cols_inferred": order,
                      "counts": conf.to_numpy().tolist()},
        "mean_p_instructed": float(trials["p_instructed"].mean()),
        "params": table_records(params, ["subject"] + [c for c in params.columns
                                                  if c.startswith(("w_", "gamma_", "kappa",
                                                                   "se_"))]
                           + ["loglik", "n_obs"]),
    }
    return summary, trials


def table_records(df: pd.DataFrame, cols) -> list[dict]:
    """The rows of ``df`` as dicts, with the columns of ``cols`` that it has."""
    cols = [c for c in cols if c in df.columns]
    return df[cols].to_dict(orient="records")
