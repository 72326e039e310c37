"""Recovery figures for the paper: what the bimanual and walkway designs can identify.

``python -m analyses.recovery_figures --out DIR [--quick] [--seed S] [--workers W]``
runs small-to-moderate studies with :mod:`modfit.recovery` (it calls the
recovery API; every study folder is the API's own, so an interrupted run
resumes) and writes

- ``<study>/``: each study's folder as :func:`modfit.recovery.parameter_recovery`
  and :func:`modfit.recovery.model_recovery` write it (``recovery.csv``,
  ``parameters.csv``, ``scatter.png``, ``confusion_bic.csv``, ...);
- ``recovery_parameters.png``: true against recovered value of every free
  parameter of every parameter-recovery study (one row per study);
- ``recovery_confusion.png``: the bimanual model-recovery confusion matrices
  ``p(fitted | simulated)`` by BIC and by Laplace log model evidence;
- ``recovery_parameters.csv``: every study's ``parameters.csv`` with a
  ``study`` column; ``recovery_confusion.csv``: both confusion matrices in
  long form;
- ``recovery.json``: settings, per-parameter recovery statistics, the
  identifiability flags, the confusion matrices, their diagonals and timings.

Studies (:data:`STUDIES`; full size / ``--quick`` size):

- ``bimanual_decomposed``: one delta rule per hand (``alpha``, ``tau``);
- ``bimanual_credit``: credit assignment from the summed feedback
  (``alpha``, ``beta``, ``tau``);
- ``walkway_expert``: the expert walkway model (weights, discounts, ``kappa``);
- ``walkway_learner``: the modular SARSA learner in the walkway
  (``alpha``, ``beta``, ``tau``);
- ``bimanual_models``: model recovery between ``bimanual-decomposed``,
  ``bimanual-joint`` and ``bimanual-credit`` under summed feedback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd


@dataclass(frozen=True)
class Study:
    """One recovery study of the paper.

    Attributes
    ----------
    name : str
        Folder and key in ``recovery.json``.
    kind : {"parameter", "model"}
        Parameter recovery (one model) or model recovery (several).
    task : str
        Task name.
    models : tuple of str
        The model (parameter recovery) or the candidate models.
    label : str
        Text for plots.
    full, quick : dict
        Keyword arguments of the recovery function for each size
        (``n_subjects``, ``n_trials``, ``n_episodes``, ``starts``).
    task_settings : dict
        Task settings of both sizes.
    """

    name: str
    kind: str
    task: str
    models: tuple[str, ...]
    label: str
    full: dict
    quick: dict
    task_settings: dict = field(default_factory=dict)


#: The paper's studies, in the order of the figures.
STUDIES: tuple[Study, ...] = (
    Study("bimanual_decomposed", "parameter", "bimanual", ("bimanual-decomposed",),
          "bimanual, decomposed (one delta rule per hand)",
          full=dict(n_subjects=40, n_trials=300, starts=3),
          quick=dict(n_subjects=6, n_trials=150, starts=2)),
    Study("bimanual_credit", "parameter", "bimanual", ("bimanual-credit",),
          "bimanual, credit assignment (summed feedback)",
          full=dict(n_subjects=30, n_trials=1000, starts=3),
          quick=dict(n_subjects=6, n_trials=300, starts=2),
          task_settings={"feedback": "summed"}),
    Study("walkway_expert", "parameter", "walkway", ("walkway-expert",),
          "walkway, expert model",
          full=dict(n_subjects=20, n_episodes=50, starts=3),
          quick=dict(n_subjects=4, n_episodes=8, starts=1)),
    Study("walkway_learner", "parameter", "walkway", ("modular",),
          "walkway, modular SARSA learner",
          full=dict(n_subjects=20, n_episodes=50, starts=3),
          quick=dict(n_subjects=4, n_episodes=8, starts=1)),
    Study("bimanual_models", "model", "bimanual",
          ("bimanual-decomposed", "bimanual-joint", "bimanual-credit"),
          "bimanual model recovery (summed feedback)",
          full=dict(n_subjects=20, n_trials=300, starts=3),
          quick=dict(n_subjects=3, n_trials=150, starts=1),
          task_settings={"feedback": "summed"}),
)


def study_names() -> list[str]:
    """Names of :data:`STUDIES`."""
    return [s.name for s in STUDIES]


def _finite(x):
    """``x`` as a float, or ``None`` if it is not finite."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def run_study(study: Study, out: Path, *, quick: bool, seed: int, executor, progress: bool):
    """Run one study through the recovery API into ``out / study.name``.

    Returns
    -------
    ParameterRecovery or ModelRecovery
    """
    from modfit.recovery import model_recovery, parameter_recovery

    size = dict(study.quick if quick else study.full)
    common = dict(task_settings=study.task_settings or None, seed=seed, executor=executor,
                  out=out / study.name, progress=progress, plots=True, **size)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if study.kind == "parameter":
            return parameter_recovery(study.task, study.models[0], **common)
        return model_recovery(study.task, list(study.models), **common)


def _parameter_record(study: Study, res, seconds: float) -> dict:
    p = res.parameters_.set_index("parameter")
    table = res.recovery_
    params = {}
    for name, row in p.iterrows():
        params[str(name)] = {
            "distribution": str(row.get("distribution", "")),
            "pearson_r": _finite(row.get("pearson_r")),
            "spearman_rho": _finite(row.get("spearman_rho")),
            "bias": _finite(row.get("bias")),
            "rmse": _finite(row.get("rmse")),
            "true_sd": _finite(row.get("true_sd")),
            "share_at_bound": _finite(row.get("share_at_bound")),
            "share_converged": _finite(row.get("share_converged")),
            "identifiable": bool(row.get("identifiable")),
            "reason": "" if pd.isna(row.get("reason")) else str(row.get("reason")),
        }
    rs = [v["pearson_r"] for v in params.values() if v["pearson_r"] is not None]
    size = res.settings_
    return {
        "kind": "parameter",
        "label": study.label,
        "task": study.task,
        "model": study.models[0],
        "n_subjects": int(size["n_subjects"]),
        "n_trials": size.get("n_trials"),
        "n_episodes": size.get("n_episodes"),
        "starts": int(size["starts"]),
        "task_settings": size.get("task_settings", {}),
        "free": list(size["free"]),
        "n_free": len(params),
        "n_identifiable": int(sum(v["identifiable"] for v in params.values())),
        "all_identifiable": bool(all(v["identifiable"] for v in params.values())),
        "min_pearson_r": min(rs) if rs else None,
        "n_failed": int(table["error"].notna().sum()) if "error" in table else 0,
        "parameters": params,
        "seconds": round(seconds, 1),
    }


def _model_record(study: Study, res, seconds: float) -> dict:
    out = {
        "kind": "model",
        "label": study.label,
        "task": study.task,
        "models": list(study.models),
        "n_subjects": int(res.settings_["n_subjects"]),
        "n_trials": res.settings_.get("n_trials"),
        "starts": int(res.settings_["starts"]),
        "task_settings": res.settings_.get("task_settings", {}),
        "seconds": round(seconds, 1),
    }
    for ev in ("bic", "lme"):
        conf = getattr(res, f"confusion_{ev}_")
        inv = getattr(res, f"inversion_{ev}_")
        diag = {str(m): _finite(conf.loc[m, m]) for m in conf.index}
        out[f"confusion_{ev}"] = {str(r): {str(c): _finite(conf.loc[r, c]) for c in conf.columns}
                                  for r in conf.index}
        out[f"inversion_{ev}"] = {str(r): {str(c): _finite(inv.loc[r, c]) for c in inv.columns}
                                  for r in inv.index}
        out[f"diagonal_{ev}"] = diag
        vals = [v for v in diag.values() if v is not None]
        out[f"accuracy_{ev}"] = float(np.mean(vals)) if vals else None
        # the most frequent wrong winner per simulated model
        confused = {}
        for r in conf.index:
            row = conf.loc[r].drop(r)
            confused[str(r)] = {"model": str(row.idxmax()), "share": _finite(row.max())}
        out[f"most_confused_{ev}"] = confused
    return out


def _fmt(x) -> str:
    return "NA" if x is None else f"{x:.2f}"


def _short(model: str) -> str:
    return model.replace("bimanual-", "").replace("walkway-", "")


def plot_parameters(path: Path, results: dict) -> None:
    """True (x) against recovered (y), one row per parameter-recovery study."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [(s, results[s.name]) for s in STUDIES if s.kind == "parameter" and s.name in results]
    ncol = max(len(r.settings_["free"]) for _, r in rows)
    fig, axes = plt.subplots(len(rows), ncol, figsize=(2.6 * ncol, 2.6 * len(rows) + 0.3),
                             squeeze=False)
    for i, (study, res) in enumerate(rows):
        table = res.recovery_
        bounds = [set(str(b).split()) for b in table.get(
            "bound_params", pd.Series([""] * len(table))).fillna("")]
        free = list(res.settings_["free"])
        stats = res.parameters_.set_index("parameter")
        for j in range(ncol):
            ax = axes[i, j]
            if j >= len(free):
                ax.set_visible(False)
                continue
            p = free[j]
            t = table[f"true_{p}"].to_numpy(float)
            f = table[f"fit_{p}"].to_numpy(float)
            at = np.array([p in b for b in bounds], dtype=bool)
            ok = np.isfinite(t) & np.isfinite(f)
            ax.scatter(t[ok & ~at], f[ok & ~at], s=10, color="C0", alpha=0.8)
            if (ok & at).any():
                ax.scatter(t[ok & at], f[ok & at], s=14, facecolors="none", edgecolors="C3")
            if ok.any():
                lo = float(min(t[ok].min(), f[ok].min()))
                hi = float(max(t[ok].max(), f[ok].max()))
                ax.plot([lo, hi], [lo, hi], color="0.5", lw=0.8, ls="--")
            r = _finite(stats.loc[p, "pearson_r"]) if p in stats.index else None
            ident = bool(stats.loc[p, "identifiable"]) if p in stats.index else False
            ax.set_title(f"{p}  r = {'NA' if r is None else f'{r:.2f}'}"
                         + ("" if ident else "  (not identifiable)"), fontsize=8)
            ax.tick_params(labelsize=6)
            if j == 0:
                ax.set_ylabel(f"{study.name}\nrecovered", fontsize=8)
            ax.set_xlabel("true", fontsize=7)
    fig.suptitle("Parameter recovery (open red circles: fit at a bound)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_confusion(path: Path, res) -> None:
    """Confusion matrices ``p(fitted | simulated)`` by BIC and by LME, side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, ev in zip(axes, ("bic", "lme"), strict=True):
        conf = getattr(res, f"confusion_{ev}_")
        m = conf.to_numpy(float)
        ax.imshow(m, vmin=0, vmax=1, cmap="Blues")
        for r in range(m.shape[0]):
            for c in range(m.shape[1]):
                ax.text(c, r, f"{m[r, c]:.2f}", ha="center", va="center",
                        color="white" if m[r, c] > 0.6 else "black", fontsize=9)
        ax.set_xticks(range(m.shape[1]), [_short(c) for c in conf.columns], fontsize=8)
        ax.set_yticks(range(m.shape[0]), [_short(r) for r in conf.index], fontsize=8)
        ax.set_xlabel("fitted model (winner)")
        ax.set_ylabel("simulated model")
        ax.set_title(f"p(fitted | simulated), {ev.upper()}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def make(out_dir, quick: bool = False, seed: int = 0, progress: bool = True,
         workers: int | None = None, studies=None) -> dict:
    """Run the paper's recovery studies and write their figures, CSVs and ``recovery.json``.

    Parameters
    ----------
    out_dir : path
        Output folder; each study resumes inside ``out_dir / <study>``.
    quick : bool
        Small studies (about a minute on 2 cores) for tests.
    seed : int
        Root seed of every study.
    progress : bool
        Progress bars.
    workers : int, optional
        Worker processes (default ``min(2, os.cpu_count())``; 1 runs serially).
    studies : list of str, optional
        A subset of :data:`STUDIES` by name.

    Returns
    -------
    dict
        The content of ``recovery.json``.
    """
    from modfit.recovery import make_executor

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    chosen = [s for s in STUDIES if studies is None or s.name in studies]
    unknown = set(studies or []) - set(study_names())
    if unknown:
        raise ValueError(f"unknown studies {sorted(unknown)}; studies: {', '.join(study_names())}")
    workers = workers or min(2, os.cpu_count() or 1)
    t0 = time.perf_counter()
    results, records = {}, {}
    with make_executor("local", workers=workers) as ex:
        for study in chosen:
            t = time.perf_counter()
            res = run_study(study, out, quick=quick, seed=seed, executor=ex, progress=progress)
            sec = time.perf_counter() - t
            results[study.name] = res
            records[study.name] = (_parameter_record(study, res, sec) if study.kind == "parameter"
                                   else _model_record(study, res, sec))
            if progress:
                print(f"recovery {study.name}: {sec:.1f} s", file=sys.stderr)

    # tables
    frames = []
    for study in chosen:
        if study.kind == "parameter":
            df = results[study.name].parameters_.copy()
            df.insert(0, "study", study.name)
            df.insert(1, "model", study.models[0])
            frames.append(df)
    if frames:
        pd.concat(frames, ignore_index=True).to_csv(out / "recovery_parameters.csv", index=False)
    rows = []
    for study in chosen:
        if study.kind == "model":
            res = results[study.name]
            for ev in ("bic", "lme"):
                conf = getattr(res, f"confusion_{ev}_")
                for r in conf.index:
                    for c in conf.columns:
                        rows.append({"study": study.name, "evidence": ev, "simulated": r,
                                     "fitted": c, "p_fitted_given_simulated": conf.loc[r, c]})
    if rows:
        pd.DataFrame(rows).to_csv(out / "recovery_confusion.csv", index=False)

    # figures
    figures = []
    if any(s.kind == "parameter" for s in chosen):
        plot_parameters(out / "recovery_parameters.png", results)
        figures.append("recovery_parameters.png")
    model_studies = [s for s in chosen if s.kind == "model"]
    if model_studies:
        plot_confusion(out / "recovery_confusion.png", results[model_studies[0].name])
        figures.append("recovery_confusion.png")

    par = {k: v for k, v in records.items() if v["kind"] == "parameter"}
    summary = {
        "n_parameters": int(sum(v["n_free"] for v in par.values())),
        "n_identifiable": int(sum(v["n_identifiable"] for v in par.values())),
        "not_identifiable": [f"{k}.{p}" for k, v in par.items()
                             for p, s in v["parameters"].items() if not s["identifiable"]],
    }
    summary["n_not_identifiable"] = len(summary["not_identifiable"])
    from modfit.recovery import BOUND_MAX, R_MIN

    result = {
        "format": "modfit.recovery_figures/1",
        "quick": bool(quick),
        "seed": int(seed),
        "workers": int(workers),
        "rule": {"r_min": R_MIN, "bound_max": BOUND_MAX},
        "studies": records,
        "summary": summary,
        "figures": figures,
        "elapsed_s": round(time.perf_counter() - t0, 1),
    }
    (out / "recovery.json").write_text(json.dumps(result, indent=1, allow_nan=False) + "\n",
                                       encoding="utf-8")
    return result


def main(argv: list[str] | None = None) -> int:
    """Command line entry point."""
    ap = argparse.ArgumentParser(prog="python -m analyses.recovery_figures",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=Path, help="output folder")
    ap.add_argument("--quick", action="store_true", help="small studies (tests)")
    ap.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default 2)")
    ap.add_argument("--study", action="append", choices=study_names(),
                    help="run only this study (repeatable)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars")
    a = ap.parse_args(argv)
    res = make(a.out, quick=a.quick, seed=a.seed, progress=not a.no_progress,
               workers=a.workers, studies=a.study)
    print(f"wrote {a.out / 'recovery.json'} in {res['elapsed_s']:.0f} s")
    for name, rec in res["studies"].items():
        if rec["kind"] == "parameter":
            rs = ", ".join(f"{p} r={_fmt(s['pearson_r'])}" for p, s in rec["parameters"].items())
            print(f"  {name}: {rs}")
        else:
            print(f"  {name}: accuracy BIC {_fmt(rec['accuracy_bic'])}, "
                  f"LME {_fmt(rec['accuracy_lme'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
