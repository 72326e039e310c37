"""Held-out prediction of the next walking direction on the human walkway trials.

Leave one trial out within subject and condition: every model variant is
fitted (maximum likelihood, :func:`modfit.fitting.optimize.fit_subject`) on the
other trials of that subject and condition and predicts the held-out trial.

Scores per held-out step ``t`` (all relative to the reader's reference
direction ``info_ref_dir``, the previous displacement direction):

- ``err_argmax``: ``|wrap(move_dir - (ref_dir + turn[argmax P]))|`` in degrees,
  with ``move_dir`` the direction of the walker's actual next displacement;
- ``err_circmean``: the same with the circular mean of the candidate turns
  weighted by ``P`` as the predicted turn;
- ``logp``: ``log P[t, action_t]`` of the observed candidate-turn index.

Where ``P`` is flat (uniform choice) no direction is predicted; both errors
are then the expected error of a candidate turn drawn at random.

Errors are averaged over the steps of a trial, then over trials; the
log-likelihood per step is pooled (sum over steps / number of steps). The
``*_moving`` errors use only steps whose displacement is at least
``MOVING_MIN_M`` long (shorter displacements have a noise-dominated direction).

Variants (:data:`VARIANTS`): uniform choice; keep going (predicted direction =
previous displacement direction; probabilistically the model with only the
persistence term); path only; equal weights; the Zhang et al. model without
persistence; the model with persistence; the model with a von Mises turning
cost.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from modfit.fitting.optimize import fit_subject
from modfit.models.expert import ExpertData
from modfit.models.parameters import Parameter
from modfit.models.registry import get_model
from modfit.models.spec import ModelSpec
from modfit.tasks.walkway_geometry import wrap_deg

MOVING_MIN_M = 0.05
"""Steps with a displacement at least this long (m) count as moving."""


@dataclass(frozen=True)
class Variant:
    """One model (or baseline) of the held-out comparison.

    Attributes
    ----------
    name : str
        Key in tables and JSON.
    label : str
        Text for plots and docs.
    model : str or None
        Registry name of the expert model; ``None`` for uniform choice.
    fixed : dict
        Parameters held at given values.
    free : tuple of str
        Parameters estimated (after tying, see ``tie_weights``).
    tie_weights : bool
        One common weight ``w`` for every module (``w_m = w``).
    """

    name: str
    label: str
    model: str | None
    fixed: dict = field(default_factory=dict)
    free: tuple[str, ...] = ()
    tie_weights: bool = False


def make_variants(modules: Sequence[str]) -> list[Variant]:
    """The variants compared on held-out trials, for the log's ``modules``."""
    mods = list(modules)
    w = tuple(f"w_{m}" for m in mods)
    g = tuple(f"gamma_{m}" for m in mods)
    zero_w = {f"w_{m}": 0.0 for m in mods}
    half_g = {f"gamma_{m}": 0.5 for m in mods}
    others = [m for m in mods if m != "path"]
    return [
        Variant("uniform", "uniform choice", None),
        Variant("keep_going", "keep going (persistence only, kappa cos)", "walkway-expert",
                {**zero_w, **half_g}, ("kappa",)),
        Variant("keep_going_vm", "keep going (von Mises turning cost only)", "walkway-expert-vm",
                {**zero_w, **half_g}, ("kappa", "nu")),
        Variant("path_only", "path only (no persistence)", "walkway-expert-zhang",
                {**{f"w_{m}": 0.0 for m in others}, **{f"gamma_{m}": 0.5 for m in others}},
                ("w_path", "gamma_path")),
        Variant("equal_weights", "equal weights (no persistence)", "walkway-expert-zhang",
                {}, ("w",) + g, tie_weights=True),
        Variant("zhang", "modular, Zhang et al. (no persistence)", "walkway-expert-zhang",
                {}, w + g),
        Variant("path_persist", "path only + persistence", "walkway-expert",
                {**{f"w_{m}": 0.0 for m in others}, **{f"gamma_{m}": 0.5 for m in others}},
                ("w_path", "gamma_path", "kappa")),
        Variant("expert", "modular + persistence (kappa cos)", "walkway-expert", {},
                w + g + ("kappa",)),
        Variant("expert_vm", "modular + von Mises turning cost", "walkway-expert-vm", {},
                w + g + ("kappa", "nu")),
    ]


def tied_spec(spec: ModelSpec, modules: Sequence[str]) -> ModelSpec:
    """``spec`` with one common weight ``w`` in place of the module weights ``w_<m>``."""
    wnames = [f"w_{m}" for m in modules]
    widx = np.array([spec.index(n) for n in wnames])
    rest = [p for p in spec.parameters if p.name not in wnames]
    params = (Parameter("w", 0.0, 50.0, 1.0, "gamma(2, 2)", "common module weight"),) + tuple(rest)
    ridx = np.array([spec.index(p.name) for p in rest])
    base = spec.defaults

    def expand(theta):
        theta = np.asarray(theta, dtype=float)
        full = base.copy()
        full[widx] = theta[0]
        full[ridx] = theta[1:]
        return full

    return ModelSpec(
        name=spec.name + "-tied",
        parameters=params,
        loglik=lambda theta, data: spec.loglik(expand(theta), data),
        description="module weights tied: " + spec.description,
        n_obs=spec.n_obs,
    )


def expand_params(params: dict, variant: Variant, modules: Sequence[str]) -> dict:
    """Model parameters with the tied weight spread to every module."""
    out = dict(params)
    if variant.tie_weights:
        for m in modules:
            out[f"w_{m}"] = out["w"]
    return out


def subset_data(data: ExpertData, mask: np.ndarray) -> ExpertData:
    """The steps of ``data`` selected by ``mask``; episodes renumbered 0.."""
    mask = np.asarray(mask, dtype=bool)
    _, ep = np.unique(data.episode[mask], return_inverse=True)
    frame = None if data.frame is None else data.frame[mask].reset_index(drop=True)
    return dataclasses.replace(
        data,
        D=np.ascontiguousarray(data.D[mask]),
        active=np.ascontiguousarray(data.active[mask]),
        actions=data.actions[mask],
        episode=ep.astype(np.int64),
        instructed=data.instructed[mask],
        frame=frame,
    )


def fit_variant(variant: Variant, data: ExpertData, meta, *, starts: int, seed) -> dict:
    """Maximum-likelihood parameters of ``variant`` on ``data`` (``{}`` for uniform).

    Returns
    -------
    dict
        ``params`` (every model parameter, weights expanded), ``loglik``,
        ``n_obs``, ``converged`` and ``at_bound``.
    """
    if variant.model is None:
        return {"params": {}, "loglik": float(-data.n_obs * np.log(len(data.turns))),
                "n_obs": data.n_obs, "converged": True, "at_bound": False}
    model = get_model(variant.model)
    spec = model.spec(meta)
    if variant.tie_weights:
        spec = tied_spec(spec, data.modules)
    f = fit_subject(spec, data, free=list(variant.free), fixed=variant.fixed, starts=starts,
                    seed=seed, subject=data.subject)
    return {
        "params": expand_params(f.params, variant, data.modules),
        "loglik": float(f.loglik),
        "n_obs": int(f.n_obs),
        "converged": bool(f.converged),
        "at_bound": bool(f.at_bound),
    }


def predict(variant: Variant, params: dict, data: ExpertData) -> np.ndarray:
    """``P[T, A]`` of ``variant`` at ``params`` on ``data``."""
    if variant.model is None:
        return np.full((data.n_obs, len(data.turns)), 1.0 / len(data.turns))
    return get_model(variant.model).step_probabilities(params, data)


def step_scores(P: np.ndarray, data: ExpertData) -> pd.DataFrame:
    """Per-step predicted headings, angular errors and log-probabilities."""
    fr = data.frame
    turns = np.asarray(data.turns, dtype=float)
    ref = fr["info_ref_dir"].to_numpy(float)
    move = fr["info_move_dir"].to_numpy(float)
    rad = np.radians(turns)
    t_arg = turns[np.argmax(P, axis=1)]
    t_circ = np.degrees(np.arctan2(P @ np.sin(rad), P @ np.cos(rad)))
    pred_arg = wrap_deg(ref + t_arg)
    pred_circ = wrap_deg(ref + t_circ)
    err_arg = np.abs(wrap_deg(move - pred_arg))
    err_circ = np.abs(wrap_deg(move - pred_circ))
    # a flat P predicts no direction: score the expected error of a random candidate turn
    flat = np.ptp(P, axis=1) < 1e-12
    if flat.any():
        rand = np.abs(wrap_deg(move[flat, None] - (ref[flat, None] + turns[None, :]))).mean(axis=1)
        err_arg[flat] = err_circ[flat] = rand
        pred_arg[flat] = pred_circ[flat] = np.nan
    return pd.DataFrame({
        "subject": fr["subject"].astype(str).to_numpy(),
        "condition": fr["condition"].astype(str).to_numpy(),
        "episode": fr["episode"].to_numpy(),
        "trial": fr["info_trial"].to_numpy(),
        "step": fr["step"].to_numpy(),
        "pred_dir_argmax": pred_arg,
        "pred_dir_circmean": pred_circ,
        "err_argmax": err_arg,
        "err_circmean": err_circ,
        "logp": np.log(np.maximum(P[np.arange(data.n_obs), data.actions], 1e-300)),
        "moving": fr["info_step_len"].to_numpy(float) >= MOVING_MIN_M,
        "argmax_turns": (t_arg != 0) & ~flat,
    })


def _fold(args) -> list[pd.DataFrame]:
    key, data, held, meta, variants, starts, seed = args
    test = data.episode == held
    train, hold = subset_data(data, ~test), subset_data(data, test)
    out = []
    for i, v in enumerate(variants):
        fitted = fit_variant(v, train, meta, starts=starts, seed=[seed, int(held), i])
        s = step_scores(predict(v, fitted["params"], hold), hold)
        s.insert(0, "variant", v.name)
        s["fold_converged"] = fitted["converged"]
        s["fold_at_bound"] = fitted["at_bound"]
        for k, val in fitted["params"].items():
            s[f"par_{k}"] = val
        out.append(s)
    return out


def leave_one_trial_out(
    datasets: dict,
    meta,
    variants: Sequence[Variant],
    *,
    starts: int = 3,
    seed: int = 0,
    max_folds: int | None = None,
    map_fn: Callable = map,
) -> pd.DataFrame:
    """Held-out step scores of every variant, one fold per trial.

    Parameters
    ----------
    datasets : dict
        ``{key: ExpertData}``, one per subject and condition.
    meta : LogMeta
        The log's metadata (declares the models).
    variants : sequence of Variant
    starts : int
        Optimiser starts per fit.
    seed : int
        Root of the start seeds (each fold and variant its own).
    max_folds : int, optional
        Hold out only the first ``max_folds`` trials of each key (quick runs).
    map_fn : callable
        ``map`` or an executor's ``map``.

    Returns
    -------
    DataFrame
        One row per variant and held-out step (:func:`step_scores` columns plus
        ``variant``, ``fold_converged``, ``fold_at_bound`` and the fitted
        ``par_<name>``).
    """
    tasks = []
    for key, data in datasets.items():
        eps = np.unique(data.episode)
        if len(eps) < 2:  # nothing left to fit on
            continue
        if max_folds is not None:
            eps = eps[:max_folds]
        for held in eps:
            tasks.append((key, data, int(held), meta, list(variants), starts, seed))
    parts = [df for res in map_fn(_fold, tasks) for df in res]
    return pd.concat(parts, ignore_index=True)


def summarise(steps: pd.DataFrame) -> pd.DataFrame:
    """Per variant and condition: trial-mean errors, pooled log-likelihood per step.

    Errors are averaged over the steps of each trial, then over trials; the
    ``*_moving`` errors over moving steps only. ``loglik_per_step`` is the sum
    of ``logp`` over steps divided by their number. Rows for ``condition ==
    "all"`` pool every condition.
    """
    def one(df: pd.DataFrame) -> pd.Series:
        by_trial = df.groupby(["subject", "trial"])
        mov = df[df["moving"]].groupby(["subject", "trial"])
        return pd.Series({
            "err_argmax": by_trial["err_argmax"].mean().mean(),
            "err_circmean": by_trial["err_circmean"].mean().mean(),
            "err_argmax_moving": mov["err_argmax"].mean().mean(),
            "err_circmean_moving": mov["err_circmean"].mean().mean(),
            "loglik_per_step": df["logp"].sum() / len(df),
            "share_argmax_turns": df["argmax_turns"].mean(),
            "n_trials": by_trial.ngroups,
            "n_steps": len(df),
        })

    rows = []
    for (v, c), df in steps.groupby(["variant", "condition"], sort=False):
        rows.append({"variant": v, "condition": c, **one(df)})
    for v, df in steps.groupby("variant", sort=False):
        rows.append({"variant": v, "condition": "all", **one(df)})
    return pd.DataFrame(rows)


def trial_table(steps: pd.DataFrame) -> pd.DataFrame:
    """Per variant and trial: mean errors and summed log-probability."""
    g = steps.groupby(["variant", "subject", "condition", "trial"], sort=False)
    return g.agg(
        err_argmax=("err_argmax", "mean"),
        err_circmean=("err_circmean", "mean"),
        logp_sum=("logp", "sum"),
        n_steps=("logp", "size"),
    ).reset_index()


def versus(trials: pd.DataFrame, variant: str, baseline: str = "keep_going") -> pd.DataFrame:
    """Paired per-trial comparison of ``variant`` with ``baseline`` per condition.

    Returns
    -------
    DataFrame
        Per condition (and ``all``): mean difference (variant - baseline) of
        the argmax and circular-mean errors and of the log-likelihood per step,
        the share of trials where the variant is better, and Wilcoxon
        signed-rank p-values (two-sided) over trials.
    """
    from scipy.stats import wilcoxon

    a = trials[trials["variant"] == variant].set_index(["subject", "condition", "trial"])
    b = trials[trials["variant"] == baseline].set_index(["subject", "condition", "trial"])
    a, b = a.align(b, join="inner")
    rows = []
    conds = list(dict.fromkeys(a.index.get_level_values("condition"))) + ["all"]
    for c in conds:
        sel = slice(None) if c == "all" else (a.index.get_level_values("condition") == c)
        aa, bb = a[sel], b[sel]
        row = {"variant": variant, "baseline": baseline, "condition": c, "n_trials": len(aa)}
        for col in ("err_argmax", "err_circmean"):
            d = (aa[col] - bb[col]).to_numpy()
            row[f"d_{col}"] = float(d.mean())
            row[f"better_{col}"] = float((d < 0).mean())
            row[f"p_{col}"] = _wilcoxon_p(d, wilcoxon)
        d = (aa["logp_sum"] / aa["n_steps"] - bb["logp_sum"] / bb["n_steps"]).to_numpy()
        row["d_loglik_per_step"] = float(
            aa["logp_sum"].sum() / aa["n_steps"].sum() - bb["logp_sum"].sum() / bb["n_steps"].sum()
        )
        row["better_loglik"] = float((d > 0).mean())
        row["p_loglik"] = _wilcoxon_p(d, wilcoxon)
        rows.append(row)
    return pd.DataFrame(rows)


def _wilcoxon_p(d, wilcoxon) -> float:
    d = np.asarray(d, dtype=float)
    if len(d) < 2 or np.allclose(d, 0):
        return float("nan")
    return float(wilcoxon(d).pvalue)
