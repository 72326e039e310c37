"""The expert modular model on the real human walkway trials (Zhang et al. 2018 data).

Run::

    python -m analyses.walkway_human --data ../shared/data/walkway-vr --out OUT [--quick]
        [--doc docs/walkway-human.md] [--jobs 2]

Steps (every number lands in ``OUT/walkway_human.json``; tables as CSV,
figures as PNG):

0. Read the trials with :func:`modfit.formats.walkway_vr.read_walkway_vr`. The
   files list the waypoints in one order, but in every other trial the walker
   goes the other way (starts at the elevator end); the reader orients the
   path the way each trial is walked (``info_path_reversed``). For comparison
   this script also computes the path angle with the files' own order, under
   which the look-ahead point would lie behind the walker in those trials.
1. Per subject and condition, the expert modular fit (``walkway-expert``:
   weights, discounts, kappa; SEs from the Laplace approximation), the
   normalised weights ``w_m / sum w`` (SEs by sampling the Laplace posterior),
   and the same with every discount fixed at a common value (weights then
   comparable across modules); the test of the key claim (obstacle weight
   higher in obst/both than none/targ, target weight higher in targ/both than
   none/obst) per subject and on the mean over subjects.
2. ``walkway-expert-latent`` per subject over all trials: the most probable
   active set per trial against the instructed one.
3. Leave-one-trial-out prediction of the next heading (:mod:`analyses.walkway_cv`).
4. Figures.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

# one BLAS thread: the fits are many small problems (L-BFGS-B is 3x slower with threads)
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from analyses import walkway_cv as cv  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO.parent / "shared" / "data" / "walkway-vr"

#: Version of ``walkway_human.json``'s layout: a saved result of another
#: version is not reused (the paper build runs the analysis again).
RESULT_VERSION = 2
CONDITIONS = ("none", "obst", "targ", "both")
MODULES = ("target", "obstacle", "path")
FIXED_GAMMA = 0.5
"""Common discount of the fixed-discount fit (distances in metres)."""
QUICK_SUBJECTS = ("31", "32")


# -----------------------------------------------------------------------------
# data
# -----------------------------------------------------------------------------
def _trial_file(data_dir: Path, subject: str, trial: int) -> Path:
    hits = sorted((data_dir / f"subj{subject}").glob(f"{subject}_{trial}_*.data"))
    if not hits:
        raise FileNotFoundError(f"no file for subject {subject} trial {trial} in {data_dir}")
    return hits[0]


def _pairs(text: str) -> np.ndarray:
    pts = [[float(v) for v in q.split(",")] for q in text.split(";") if q.strip()]
    return np.array(pts, dtype=float).reshape(-1, 2)


def trial_scene(data_dir: Path, subject: str, trial: int) -> dict:
    """Waypoints, targets, obstacles and elevator of a trial's first line."""
    with open(_trial_file(data_dir, subject, trial), encoding="utf-8") as fh:
        fields = fh.readline().rstrip("\r\n").split("#")
    return {
        "targets": _pairs(fields[2]),
        "obstacles": _pairs(fields[3]),
        "waypoints": _pairs(fields[4]),
        "elevator": _pairs(fields[5])[0],
    }


def load_walkway(data_dir: Path, subjects=None):
    """The VR log (path oriented the way each trial is walked) and the file-order angle.

    The reader orients the path per trial (``info_path_reversed``). For the
    comparison of the analysis, the angle the path would have with the files'
    own waypoint order is recomputed into ``info_angle_path_file_order``.

    Returns
    -------
    log : BehaviourLog
        As read, plus ``info_angle_path_file_order``.
    directions : DataFrame
        One row per trial: ``subject, trial, condition, reversed`` and the share
        of moving steps whose look-ahead point is in front (|angle| < 90 deg),
        with the file-order and the oriented angle.
    """
    from modfit.formats import BehaviourLog
    from modfit.formats.walkway_vr import read_walkway_vr
    from modfit.tasks.walkway_geometry import nearest_path_kernel

    log = read_walkway_vr(data_dir, subjects=subjects)
    f = log.steps.copy()
    s = log.meta.settings
    half, look = float(s["path_width"]) / 2, float(s["path_lookahead"])
    oriented = f["info_angle_path"].to_numpy(float)
    file_order = oriented.copy()
    rows = []
    for (subj, trial), idx in f.groupby(["subject", "info_trial"], sort=False).groups.items():
        e = f.loc[idx]
        rev = bool(e["info_path_reversed"].iloc[0])
        if rev:
            W = np.ascontiguousarray(trial_scene(data_dir, str(subj), int(trial))["waypoints"])
            for i, x, z, r in zip(idx, e["info_x"], e["info_z"], e["info_ref_dir"], strict=True):
                file_order[i] = nearest_path_kernel(float(x), float(z), float(r), W, half, look)[3]
        mov = (e["info_step_len"] >= cv.MOVING_MIN_M).to_numpy()
        pos = np.asarray(idx)
        rows.append({
            "subject": str(subj), "trial": int(trial), "condition": str(e["condition"].iloc[0]),
            "reversed": rev,
            "ahead_file_order": float((np.abs(file_order[pos][mov]) < 90).mean()),
            "ahead_fixed": float((np.abs(oriented[pos][mov]) < 90).mean()),
        })
    f["info_angle_path_file_order"] = file_order
    return BehaviourLog(f, log.meta, path=log.path, validate=False), pd.DataFrame(rows)


def condition_datasets(log, subjects=None) -> dict:
    """``{"<subject>@<condition>": ExpertData}`` (the expert model's features)."""
    from modfit.fit import prepare_datasets
    from modfit.models.registry import get_model

    datasets, _, failed = prepare_datasets(get_model("walkway-expert"), log, subjects, True)
    if failed:
        raise RuntimeError(f"could not prepare {failed}")
    return datasets


# -----------------------------------------------------------------------------
# 1. fits, normalised weights, the key claim
# -----------------------------------------------------------------------------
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
        piv = table.pivot_table(index="subject", columns="condition", values=col)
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
            if all(c in means for c in CONDITIONS) else False,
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


# -----------------------------------------------------------------------------
# 2. latent activation
# -----------------------------------------------------------------------------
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
        "params": _records(params, ["subject"] + [c for c in params.columns
                                                  if c.startswith(("w_", "gamma_", "kappa",
                                                                   "se_"))]
                           + ["loglik", "n_obs"]),
    }
    return summary, trials


# -----------------------------------------------------------------------------
# helpers
# -----------------------------------------------------------------------------
def _clean(x):
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    return x


def _records(df: pd.DataFrame, cols) -> list[dict]:
    cols = [c for c in cols if c in df.columns]
    return df[cols].to_dict(orient="records")


# -----------------------------------------------------------------------------
# 4. figures
# -----------------------------------------------------------------------------
def plot_trajectories(path: Path, log, steps: pd.DataFrame, data_dir: Path, subject: str,
                      variant: str = "expert_vm", every: int = 3) -> None:
    """One trial per condition: path, objects, walk and held-out predicted headings."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f = log.steps[log.steps["subject"].astype(str) == subject]
    fig, axes = plt.subplots(2, 2, figsize=(13, 11))
    axes = axes.ravel()
    for ax, cond in zip(axes, CONDITIONS, strict=True):
        sub = f[f["condition"] == cond]
        if sub.empty:
            ax.set_visible(False)
            continue
        trial = int(sub["info_trial"].iloc[0])
        tr = sub[sub["info_trial"] == trial]
        scene = trial_scene(data_dir, subject, trial)
        W = scene["waypoints"]
        ax.plot(W[:, 0], W[:, 1], "-", color="0.8", lw=18, solid_capstyle="round", zorder=0)
        ax.plot(W[:, 0], W[:, 1], "--", color="0.5", lw=0.8)
        for xy in scene["obstacles"]:
            ax.add_patch(plt.Circle(xy, 0.1753, color="tab:red", alpha=0.6))
        for xy in scene["targets"]:
            ax.add_patch(plt.Circle(xy, 0.2134, color="tab:blue", alpha=0.5))
        ax.plot(tr["info_x"], tr["info_z"], "k.-", ms=2, lw=0.7, label="walker")
        pr = steps[(steps["variant"] == variant) & (steps["subject"] == subject)
                   & (steps["trial"] == trial)].sort_values("step")
        if not pr.empty:
            m = tr.set_index("step").loc[pr["step"]]
            sel = slice(None, None, every)
            for col, colour, lab in (("pred_dir_circmean", "tab:green", f"{variant} (held out)"),):
                d = np.radians(pr[col].to_numpy()[sel])
                ax.quiver(m["info_x"].to_numpy()[sel], m["info_z"].to_numpy()[sel],
                          np.cos(d), np.sin(d), color=colour, scale=14, width=0.005, label=lab)
            d = np.radians(m["info_move_dir"].to_numpy()[sel])
            ax.quiver(m["info_x"].to_numpy()[sel], m["info_z"].to_numpy()[sel], np.cos(d),
                      np.sin(d), color="0.3", scale=14, width=0.004, alpha=0.6,
                      label="actual next step")
        ax.set_aspect("equal")
        ax.set_title(f"subject {subject}, trial {trial} ({cond})")
        ax.set_xlim(-4.3, 4.3)
        ax.set_ylim(-3.7, 3.7)
    axes[0].legend(loc="lower left", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_weights(path: Path, tables: dict) -> None:
    """Normalised weights per condition: subjects as points, means as bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(tables), figsize=(6 * len(tables), 4), squeeze=False)
    colours = {"target": "tab:blue", "obstacle": "tab:red", "path": "0.4"}
    for ax, (title, t) in zip(axes[0], tables.items(), strict=True):
        x = np.arange(len(CONDITIONS))
        for j, m in enumerate(MODULES):
            means = [t[t["condition"] == c][f"wn_{m}"].mean() for c in CONDITIONS]
            ax.bar(x + (j - 1) * 0.27, means, 0.25, color=colours[m], alpha=0.5, label=m)
            for i, c in enumerate(CONDITIONS):
                v = t[t["condition"] == c][f"wn_{m}"].to_numpy()
                ax.plot(np.full(len(v), i + (j - 1) * 0.27), v, "o", color=colours[m], ms=3)
        ax.set_xticks(x, CONDITIONS)
        ax.set_ylabel("normalised weight w_m / sum w")
        ax.set_title(title)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_heldout(path: Path, summary: pd.DataFrame, variants) -> None:
    """Held-out angular error and log-likelihood per step, per variant and condition."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [v.name for v in variants]
    fig, axes = plt.subplots(1, 3, figsize=(18, 4.5))
    conds = [c for c in CONDITIONS if c in set(summary["condition"])] + ["all"]
    width = 0.8 / len(names)
    x = np.arange(len(conds))
    cmap = plt.get_cmap("tab10")
    for ax, col, lab in ((axes[0], "err_argmax", "mean angular error, argmax (deg)"),
                         (axes[1], "err_circmean", "mean angular error, circular mean (deg)"),
                         (axes[2], "loglik_per_step", "log-likelihood per step")):
        for i, n in enumerate(names):
            s = summary[summary["variant"] == n].set_index("condition")
            vals = [s[col].get(c, np.nan) for c in conds]
            ax.bar(x + (i - len(names) / 2 + 0.5) * width, vals, width, color=cmap(i), label=n)
        ax.set_xticks(x, conds)
        ax.set_ylabel(lab)
        ax.set_title(f"held out (leave one trial out): {col}")
    lo = summary[summary["variant"] != "uniform"]["loglik_per_step"].min()
    axes[2].set_ylim(min(lo, -math.log(16)) - 0.1, 0)
    axes[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# -----------------------------------------------------------------------------
# the run
# -----------------------------------------------------------------------------
def run(data_dir: Path, out_dir: Path, *, quick: bool = False, jobs: int = 1, seed: int = 0,
        compare_reader: bool = True, command: str = "") -> dict:
    """Run every step; write CSV, PNG and ``walkway_human.json`` into ``out_dir``."""
    t0 = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    subjects = list(QUICK_SUBJECTS) if quick else None
    starts_fit, starts_cv = (1, 1) if quick else (6, 3)
    max_folds = 1 if quick else None
    timings = {}

    log, directions = load_walkway(data_dir, subjects)
    directions.to_csv(out_dir / "path_direction.csv", index=False)
    meta = log.meta
    variants = cv.make_variants(meta.module_names)
    if quick:
        keep = {"uniform", "keep_going", "path_only", "zhang", "expert", "expert_vm"}
        variants = [v for v in variants if v.name in keep]

    # 1. fits per subject and condition
    t = time.perf_counter()
    fits = {
        "expert": fit_conditions(log, "walkway-expert", starts=starts_fit, seed=seed),
        "zhang": fit_conditions(log, "walkway-expert-zhang", starts=starts_fit, seed=seed),
        "expert_fixed_gamma": fit_conditions(
            log, "walkway-expert", starts=starts_fit, seed=seed,
            fixed={f"gamma_{m}": FIXED_GAMMA for m in MODULES}),
        "expert_vm": fit_conditions(log, "walkway-expert-vm", starts=starts_fit, seed=seed),
    }
    for name, table in fits.items():
        table.to_csv(out_dir / f"fits_{name}.csv", index=False)
    timings["fits_s"] = time.perf_counter() - t

    # 2. latent activation
    t = time.perf_counter()
    latent, latent_trials = latent_agreement(log, starts=starts_fit, seed=seed)
    latent_trials.to_csv(out_dir / "latent_trials.csv", index=False)
    timings["latent_s"] = time.perf_counter() - t

    # 3. held-out prediction
    t = time.perf_counter()
    datasets = condition_datasets(log)
    if jobs > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(jobs) as ex:
            steps = cv.leave_one_trial_out(datasets, meta, variants, starts=starts_cv, seed=seed,
                                           max_folds=max_folds, map_fn=ex.map)
    else:
        steps = cv.leave_one_trial_out(datasets, meta, variants, starts=starts_cv, seed=seed,
                                       max_folds=max_folds)
    steps.to_csv(out_dir / "heldout_steps.csv.gz", index=False)
    summary = cv.summarise(steps)
    summary.to_csv(out_dir / "heldout_summary.csv", index=False)
    trials = cv.trial_table(steps)
    comps = pd.concat([cv.versus(trials, v.name) for v in variants if v.name != "keep_going"],
                      ignore_index=True)
    comps.to_csv(out_dir / "heldout_vs_keep_going.csv", index=False)
    comps_vm = None
    if "keep_going_vm" in {v.name for v in variants}:
        comps_vm = pd.concat(
            [cv.versus(trials, v, "keep_going_vm") for v in ("path_persist", "expert", "expert_vm")
             if v in {x.name for x in variants}], ignore_index=True)
        comps_vm.to_csv(out_dir / "heldout_vs_keep_going_vm.csv", index=False)
    timings["heldout_s"] = time.perf_counter() - t

    # the path angle with the files' waypoint order (the models with persistence)
    reader = None
    if compare_reader:
        t = time.perf_counter()
        raw = log.steps.copy()
        raw["info_angle_path"] = raw["info_angle_path_file_order"]
        from modfit.formats import BehaviourLog

        raw_log = BehaviourLog(raw, meta, path=log.path, validate=False)
        chosen = [v for v in variants if v.name in ("expert", "expert_vm")]
        raw_steps = cv.leave_one_trial_out(condition_datasets(raw_log), meta, chosen,
                                           starts=starts_cv, seed=seed, max_folds=max_folds)
        reader = cv.summarise(raw_steps)
        reader.to_csv(out_dir / "heldout_summary_file_order_path_angle.csv", index=False)
        timings["reader_compare_s"] = time.perf_counter() - t

    # in-sample (fitted trials) errors, as the original study reports them
    in_sample = []
    for name, table in (("zhang", fits["zhang"]), ("expert", fits["expert"]),
                        ("expert_vm", fits["expert_vm"])):
        v = next(x for x in cv.make_variants(MODULES) if x.name == name)
        for key, data in datasets.items():
            s, c = key.split("@")
            row = table[(table["subject"] == s) & (table["condition"] == c)].iloc[0]
            params = {p: row[p] for p in row.index if p.startswith(("w_", "gamma_"))
                      or p in ("kappa", "nu")}
            sc = cv.step_scores(cv.predict(v, params, data), data)
            sc.insert(0, "variant", name)
            in_sample.append(sc)
    in_sample = cv.summarise(pd.concat(in_sample, ignore_index=True))
    in_sample.to_csv(out_dir / "in_sample_summary.csv", index=False)

    # 4. figures
    t = time.perf_counter()
    plot_subject = "31" if "31" in log.subjects else log.subjects[0]
    plot_trajectories(out_dir / "trajectories.png", log, steps, data_dir, plot_subject)
    plot_weights(out_dir / "normalised_weights.png",
                 {"free discounts (walkway-expert)": fits["expert"],
                  "no persistence (walkway-expert-zhang)": fits["zhang"],
                  f"discounts fixed at {FIXED_GAMMA}": fits["expert_fixed_gamma"]})
    plot_heldout(out_dir / "heldout_errors.png", summary, variants)
    timings["figures_s"] = time.perf_counter() - t

    param_cols = ([f"w_{m}" for m in MODULES] + [f"gamma_{m}" for m in MODULES]
                  + ["kappa", "nu"])
    fit_cols = (["subject", "condition"] + param_cols + [f"se_{p}" for p in param_cols]
                + [f"wn_{m}" for m in MODULES] + [f"se_wn_{m}" for m in MODULES]
                + ["loglik", "n_obs", "loglik_per_step", "converged", "at_bound", "bound_params",
                   "hessian_pd", "n_starts_at_best"])

    def by_cond(df):
        out = {}
        for c, sub in df.groupby("condition", sort=False):
            out[c] = {r["variant"]: {k: r[k] for k in r.index if k not in ("variant", "condition")}
                      for _, r in sub.iterrows()}
        return out

    beats = {}
    kg = summary[summary["variant"] == "keep_going"].set_index("condition")
    for v in variants:
        if v.name == "keep_going":
            continue
        s = summary[summary["variant"] == v.name].set_index("condition")
        beats[v.name] = {c: {col: bool(s.loc[c, col] < kg.loc[c, col]) if "err" in col
                             else bool(s.loc[c, col] > kg.loc[c, col])
                             for col in ("err_argmax", "err_circmean", "err_argmax_moving",
                                         "err_circmean_moving", "loglik_per_step")}
                         for c in s.index}
    result = {
        "format": "modfit.walkway_human/1",
        "settings": {
            "data": str(data_dir), "quick": quick, "command": command,
            "subjects": list(log.subjects),
            "n_steps": int(len(log.steps)), "n_trials": int(log.steps.groupby(
                ["subject", "episode"]).ngroups),
            "starts_fit": starts_fit, "starts_heldout": starts_cv, "seed": seed,
            "max_folds": max_folds, "fixed_gamma": FIXED_GAMMA,
            "moving_min_m": cv.MOVING_MIN_M, "jobs": jobs,
            "variants": {v.name: {"label": v.label, "model": v.model, "free": list(v.free),
                                  "fixed": v.fixed, "tie_weights": v.tie_weights}
                         for v in variants},
            "error_definition": "mean over steps within a trial, then over trials, of "
                                "|wrap(info_move_dir - predicted direction)|; predicted "
                                "direction = info_ref_dir + argmax turn (or the circular mean "
                                "of the turns weighted by P)",
            "loglik_definition": "sum over held-out steps of log P(observed action) / steps",
        },
        "path_direction": {
            "n_trials": int(len(directions)),
            "n_reversed": int(directions["reversed"].sum()),
            "ahead_share_file_order": float(directions["ahead_file_order"].mean()),
            "ahead_share_fixed": float(directions["ahead_fixed"].mean()),
            "note": "share of moving steps with the path look-ahead point in front of the "
                    "walker (|angle| < 90 deg), mean over trials",
        },
        "fits": {name: _records(t, fit_cols) for name, t in fits.items()},
        "normalised_weights": {
            name: weight_means(t, [f"wn_{m}" for m in MODULES]) for name, t in fits.items()},
        "claims": {name: claim_test(t) for name, t in fits.items()},
        "latent": latent,
        "heldout": {
            "by_condition": by_cond(summary),
            "vs_keep_going": _records(comps, list(comps.columns)),
            "vs_keep_going_vm": None if comps_vm is None else _records(
                comps_vm, list(comps_vm.columns)),
            "beats_keep_going": beats,
        },
        "in_sample": {"by_condition": by_cond(in_sample)},
        "file_order_path_angle_heldout": (
            None if reader is None else {"by_condition": by_cond(reader)}
        ),
        "timings_s": timings,
        "result_version": RESULT_VERSION,
    }
    result["run_time_s"] = time.perf_counter() - t0
    result = _clean(result)
    text = json.dumps(result, indent=1, allow_nan=False)
    from modfit.formats.atomic import atomic_write

    with atomic_write(out_dir / "walkway_human.json") as f:
        f.write(text + "\n")
    return result


# -----------------------------------------------------------------------------
# the docs page, from the JSON
# -----------------------------------------------------------------------------
def _f(x, nd=2):
    return "NA" if x is None else f"{x:.{nd}f}"


def _pm(v, se, nd=2):
    return _f(v, nd) if se is None else f"{_f(v, nd)} ± {_f(se, nd)}"


def _table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def render(res: dict, command: str) -> str:
    """The results page (markdown) from the JSON ``res``; every number comes from it."""
    st = res["settings"]
    conds = [c for c in CONDITIONS if c in res["heldout"]["by_condition"]]
    ho = res["heldout"]["by_condition"]
    variants = st["variants"]
    L = []
    L.append("# Walkway: the expert modular model on the human VR trials\n")
    L.append(
        "Generated by `analyses/walkway_human.py` from `walkway_human.json` "
        "(do not edit by hand). Command:\n\n"
        f"    {command}\n\n"
        f"Run time {res['run_time_s'] / 60:.1f} min on this machine "
        f"({st['jobs']} process(es); fits {res['timings_s'].get('fits_s', 0):.0f} s, latent "
        f"{res['timings_s'].get('latent_s', 0):.0f} s, held out "
        f"{res['timings_s'].get('heldout_s', 0):.0f} s). Data: {len(st['subjects'])} subjects "
        f"({', '.join(st['subjects'])}), {st['n_trials']} trials, {st['n_steps']} steps"
        + (" (QUICK RUN: not the full numbers)" if st["quick"] else "") + ".\n"
    )
    pdir = res["path_direction"]
    L.append("## Data and one correction\n")
    L.append(
        "Read with `read_walkway_vr` (`docs/walkway.md`). The files list the waypoints in one "
        "order, but the walker goes the other way in every other trial (starting at the elevator "
        f"end): {pdir['n_reversed']} of {pdir['n_trials']} trials. With the files' order the "
        "path look-ahead point (0.5 m further along the waypoints) would lie behind the walker: "
        f"over moving steps it would be in front (|angle| < 90 deg) on "
        f"{100 * pdir['ahead_share_file_order']:.0f} % (mean over trials). The reader orients "
        "the path the way each trial is walked (start nearer the last waypoint: reversed; "
        f"`info_path_reversed`): then {100 * pdir['ahead_share_fixed']:.0f} %. Every number "
        "below uses the oriented path angle unless it says otherwise.\n"
    )
    L.append("## Methods\n")
    L.append(
        "Models (`modfit/models/expert.py`, temperature fixed at 1): utility of candidate turn "
        "`a` = `sum_m w_m u_m gamma_m^d_m(a)` (+ persistence), 16 candidate turns of 22.5 deg "
        "relative to the previous displacement direction, every module with an object in the "
        "scene active in every condition (as Zhang et al.), one fit per subject and condition. "
        "`walkway-expert-zhang`: no persistence (the original model); `walkway-expert`: "
        "`+ kappa cos(turn)`; `walkway-expert-vm` (added for this analysis): "
        "`+ kappa exp(nu (cos(turn) - 1))`, a von Mises turning cost with its own concentration "
        "`nu`. SEs: Laplace approximation at the maximum-likelihood estimate (NaN where the "
        "Hessian is not positive definite, typically a parameter at a bound); SEs of the "
        "normalised weights `w_m / sum w` by sampling the Laplace posterior. Because weights and "
        "discounts trade off, the weights are also fitted with every discount fixed at "
        f"{st['fixed_gamma']} (`expert_fixed_gamma`).\n"
    )
    L.append(
        "Held-out prediction: leave one trial out within subject and condition (fit on the "
        "other 3 trials, "
        f"{st['starts_heldout']} optimiser starts per fit; {st['starts_fit']} for the full fits). "
        f"Angular error: {st['error_definition']}. Log-likelihood per step: "
        f"{st['loglik_definition']}. `moving` errors: only steps whose displacement is at least "
        f"{st['moving_min_m']} m (shorter ones have a noise-dominated direction). Variants:\n"
    )
    L.append(_table(["name", "what", "model", "free"], [
        (k, v["label"], v["model"] or "-", ", ".join(v["free"]) or "-")
        for k, v in variants.items()]) + "\n")
    L.append("Keep going predicts the previous displacement direction (turn 0) for the angular "
             "error; its probabilistic version is the model with only the persistence term.\n")

    # held-out table
    L.append("## Held-out prediction of the next heading\n")
    rows = []
    for c in conds + ["all"]:
        for k in variants:
            r = ho.get(c, {}).get(k)
            if r is None:
                continue
            rows.append((c, k, _f(r["err_argmax"], 1), _f(r["err_circmean"], 1),
                         _f(r["err_argmax_moving"], 1), _f(r["err_circmean_moving"], 1),
                         _f(r["loglik_per_step"], 3), _f(r["share_argmax_turns"], 2),
                         int(r["n_trials"]), int(r["n_steps"])))
    L.append(_table(["condition", "variant", "err argmax", "err circ. mean", "err argmax, moving",
                     "err circ. mean, moving", "loglik/step", "argmax turns", "trials", "steps"],
                    rows) + "\n")
    L.append(f"Uniform choice has log-likelihood per step -ln 16 = {-math.log(16):.3f}.\n")
    L.append("### Against keep going, trial by trial\n")
    rows = []
    for r in res["heldout"]["vs_keep_going"]:
        if r["variant"] == "uniform":
            continue
        rows.append((r["condition"], r["variant"], _f(r["d_err_argmax"], 2),
                     _f(r["better_err_argmax"], 2), _f(r["p_err_argmax"], 3),
                     _f(r["d_err_circmean"], 2), _f(r["better_err_circmean"], 2),
                     _f(r["p_err_circmean"], 3), _f(r["d_loglik_per_step"], 3),
                     _f(r["better_loglik"], 2), _f(r["p_loglik"], 3)))
    L.append("Differences are variant minus keep going (negative error / positive loglik = "
             "variant better); `share` = share of held-out trials where the variant is better; "
             "p = two-sided Wilcoxon signed-rank test over trials.\n")
    L.append(_table(["condition", "variant", "d err argmax", "share", "p", "d err circ.",
                     "share", "p", "d loglik/step", "share", "p"], rows) + "\n")
    vm = res["heldout"].get("vs_keep_going_vm")
    if vm:
        L.append("### Against the persistence-only model with the same turning cost\n")
        L.append("`keep_going_vm` (von Mises turning cost, no module) predicts the same direction "
                 "as keep going but is the fair probabilistic baseline of `expert_vm`: the "
                 "difference in log-likelihood is what the modules add.\n")
        L.append(_table(["condition", "variant", "d err argmax", "p", "d err circ.", "p",
                         "d loglik/step", "share", "p"],
                        [(r["condition"], r["variant"], _f(r["d_err_argmax"], 2),
                          _f(r["p_err_argmax"], 3), _f(r["d_err_circmean"], 2),
                          _f(r["p_err_circmean"], 3), _f(r["d_loglik_per_step"], 3),
                          _f(r["better_loglik"], 2), _f(r["p_loglik"], 3)) for r in vm]) + "\n")
    beats = res["heldout"]["beats_keep_going"]
    L.append("Where the modular model beats keep going (held-out condition means):\n")
    for k in ("expert", "expert_vm", "zhang"):
        if k not in beats:
            continue
        for col in ("err_argmax", "err_circmean", "loglik_per_step"):
            yes = [c for c in conds + ["all"] if beats[k].get(c, {}).get(col)]
            no = [c for c in conds + ["all"] if c in beats[k] and not beats[k][c].get(col)]
            L.append(f"- `{k}`, {col}: better in {', '.join(yes) or 'no condition'}; "
                     f"not better in {', '.join(no) or 'no condition'}.")
    L.append("")
    ins = res["in_sample"]["by_condition"]
    rows = []
    for c in conds + ["all"]:
        for k in ("zhang", "expert", "expert_vm"):
            r = ins.get(c, {}).get(k)
            if r:
                rows.append((c, k, _f(r["err_argmax"], 1), _f(r["err_circmean"], 1),
                             _f(r["loglik_per_step"], 3)))
    L.append("### On the fitted trials (in sample, as the original study reported)\n")
    L.append("Zhang et al. report about 17 / 26 / 25 / 27 deg in conditions none / obst / targ / "
             "both on the fitted trials.\n")
    L.append(_table(["condition", "model", "err argmax", "err circ. mean", "loglik/step"], rows)
             + "\n")
    rd = res.get("file_order_path_angle_heldout")
    if rd:
        rows = []
        for c in conds + ["all"]:
            for k in ("expert", "expert_vm"):
                r, r2 = rd["by_condition"].get(c, {}).get(k), ho.get(c, {}).get(k)
                if r and r2:
                    rows.append((c, k, _f(r["err_argmax"], 1), _f(r2["err_argmax"], 1),
                                 _f(r["loglik_per_step"], 3), _f(r2["loglik_per_step"], 3)))
        L.append("### The path-direction correction, held out\n")
        L.append(_table(["condition", "model", "err argmax, file-order angle", "err argmax, fixed",
                         "loglik/step, file order", "loglik/step, fixed"], rows) + "\n")

    # weights
    L.append("## Normalised weights per condition (mean ± SD over subjects)\n")
    rows = []
    for name, nw in res["normalised_weights"].items():
        for c in CONDITIONS:
            if c in nw:
                rows.append((name, c) + tuple(
                    _pm(nw[c][f"wn_{m}"]["mean"], nw[c][f"wn_{m}"]["sd"]) for m in MODULES))
    L.append(_table(["fit", "condition"] + [f"w_{m} / sum w" for m in MODULES], rows) + "\n")
    L.append("### The key claim\n")
    L.append("Obstacle: mean of the normalised obstacle weight in obst and both minus its mean in "
             "none and targ, per subject; target: targ and both minus none and obst. `n>0` counts "
             "subjects with a positive difference (one-sided sign test); `on mean` = both "
             "instructed conditions' subject means exceed both others'.\n")
    rows = []
    for name, cl in res["claims"].items():
        for m in ("obstacle", "target"):
            r = cl[m]
            per = ", ".join(f"{s}: {_f(v, 3)}" for s, v in r["per_subject_diff"].items())
            rows.append((name, m, _f(r["mean_diff"], 3), f"{r['n_positive']}/{r['n_subjects']}",
                         _f(r["sign_test_p_one_sided"], 3), "yes" if r["holds_on_mean"] else "no",
                         per))
    L.append(_table(["fit", "module", "mean diff", "n>0", "p", "on mean", "per subject"], rows)
             + "\n")
    L.append("## Per subject and condition: `walkway-expert` (± Laplace SE)\n")
    rows = []
    for r in res["fits"]["expert"]:
        rows.append((r["subject"], r["condition"])
                    + tuple(_pm(r.get(f"w_{m}"), r.get(f"se_w_{m}")) for m in MODULES)
                    + tuple(_pm(r.get(f"gamma_{m}"), r.get(f"se_gamma_{m}"), 3) for m in MODULES)
                    + (_pm(r.get("kappa"), r.get("se_kappa")),)
                    + tuple(_pm(r.get(f"wn_{m}"), r.get(f"se_wn_{m}"), 3) for m in MODULES)
                    + (_f(r["loglik_per_step"], 3), r.get("bound_params") or ""))
    L.append(_table(["subj", "cond"] + [f"w_{m}" for m in MODULES]
                    + [f"gamma_{m}" for m in MODULES] + ["kappa"]
                    + [f"wn_{m}" for m in MODULES] + ["loglik/step", "at bound"], rows) + "\n")
    L.append("The other fits (`zhang`, `expert_fixed_gamma`, `expert_vm`) are in the JSON "
             "(`fits`) and in `fits_<name>.csv`.\n")

    lat = res["latent"]
    L.append("## Latent activation (`walkway-expert-latent`, one fit per subject)\n")
    a = lat["agreement"]
    L.append(f"Most probable active set = instructed set: overall {100 * a['overall']:.0f} % of "
             f"{lat['n_trials']} trials (chance {100 * lat['chance']:.0f} %); "
             + ", ".join(f"{c} {100 * a[c]:.0f} %" for c in CONDITIONS if a.get(c) is not None)
             + f". Mean posterior of the instructed set {lat['mean_p_instructed']:.2f}.\n")
    order = [o.replace("|", "+") for o in lat["confusion"]["rows_instructed_cols_inferred"]]
    L.append("Rows: instructed set; columns: most probable set (trials).\n")
    L.append(_table(["instructed"] + order,
                    [(o,) + tuple(row) for o, row in zip(order, lat["confusion"]["counts"],
                                                         strict=True)]) + "\n")
    L.append("## What was tried, and what changed\n")
    kg, ex, vmr = (ho["all"].get(k, {}) for k in ("keep_going", "expert", "expert_vm"))
    zh = ho["all"].get("zhang", {})
    L.append(
        "- The Zhang et al. model without persistence is far from keep going out of sample "
        f"(all conditions: {_f(zh.get('err_argmax'), 1)} vs {_f(kg.get('err_argmax'), 1)} deg), "
        "and also on its own fitted trials (table above), so the original study's 17-27 deg are "
        "not reproduced with these features; its fits are also ill-conditioned (many discounts at "
        "a bound, weight and discount trading off).\n"
        "- Adding `kappa cos(turn)` (`walkway-expert`) brings the model to keep going but not "
        f"past it ({_f(ex.get('err_argmax'), 1)} / {_f(ex.get('err_circmean'), 1)} deg argmax / "
        "circular mean): `cos` is too flat near 0, so its most probable candidate is a turn on "
        f"{_f(100 * ex.get('share_argmax_turns', math.nan), 0)} % of held-out steps, mostly "
        "wrongly; people's turns are a sharp peak at 0 with heavy tails.\n"
        "- A turning cost with its own concentration, `kappa exp(nu (cos(turn) - 1))`, fitted "
        f"with the rest (`walkway-expert-vm`): {_f(vmr.get('err_argmax'), 1)} / "
        f"{_f(vmr.get('err_circmean'), 1)} deg, log-likelihood per step "
        f"{_f(vmr.get('loglik_per_step'), 3)} vs keep going's "
        f"{_f(kg.get('loglik_per_step'), 3)} (cos) and "
        f"{_f(ho['all'].get('keep_going_vm', {}).get('loglik_per_step'), 3)} (von Mises). "
        "In angle it ties with keep going (see the paired tests); in likelihood it is clearly "
        "better, i.e. the modules do carry information about the next step, but not enough to "
        "move the single best guess of a 22.5-deg grid away from 'straight on' often and "
        f"correctly (its argmax turns on {_f(100 * vmr.get('share_argmax_turns', math.nan), 0)} "
        "% of steps).\n"
        "- With free discounts the normalised weights are not interpretable (target weights at "
        "the upper bound of 50 with discounts near 1: an almost flat target value); with the "
        f"discounts fixed at {st['fixed_gamma']} they are, and that is the fit the key claim "
        "should be read from.\n"
        "- Half the trials are walked against the waypoint order (section 'Data'); before the "
        "fix the path module pointed backwards there.\n")
    L.append("## Figures\n")
    L.append("`trajectories.png` (one trial per condition of subject 31 with the held-out "
             "`expert_vm` headings), `normalised_weights.png`, `heldout_errors.png` in the "
             "output folder.\n")
    return "\n".join(L) + "\n"


def write_doc(res: dict, path: Path, command: str) -> None:
    """Write the results page rendered from ``res`` (the JSON) to ``path``."""
    path.write_text(render(res, command), encoding="utf-8")


def main(argv=None) -> int:
    """Command line entry point."""
    ap = argparse.ArgumentParser(prog="python -m analyses.walkway_human", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA,
                    help=f"walkway-vr folder (default {DEFAULT_DATA})")
    ap.add_argument("--out", type=Path, required=True, help="output folder")
    ap.add_argument("--quick", action="store_true", help="2 subjects, 1 start, 1 fold per key")
    ap.add_argument("--jobs", type=int, default=1, help="processes for the held-out fits")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--doc", type=Path, default=None,
                    help="also write the results page (e.g. docs/walkway-human.md)")
    ap.add_argument("--no-reader-compare", action="store_true",
                    help="skip the held-out run with the path angle of the files' waypoint order")
    ap.add_argument("--doc-only", action="store_true",
                    help="only write --doc from an existing OUT/walkway_human.json")
    a = ap.parse_args(argv)
    if a.doc_only:
        if a.doc is None:
            ap.error("--doc-only needs --doc")
        res = json.loads((a.out / "walkway_human.json").read_text(encoding="utf-8"))
        write_doc(res, a.doc, res["settings"].get("command", "python -m analyses.walkway_human"))
        return 0
    data = a.data.expanduser().resolve()
    if not data.is_dir() or not any(data.glob("subj*/*.data")):
        print(f"walkway VR data not found: looked in {data} (expected subjSS/SS_TRIAL_TASK.data "
              "files); pass --data DIR", file=sys.stderr)
        return 2
    command = "python -m analyses.walkway_human " + " ".join(
        argv if argv is not None else sys.argv[1:])
    res = run(data, a.out, quick=a.quick, jobs=a.jobs, seed=a.seed,
              compare_reader=not a.no_reader_compare, command=command)
    if a.doc is not None:
        write_doc(res, a.doc, command)
    print(f"wrote {a.out / 'walkway_human.json'} in {res['run_time_s']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
