"""Parameter recovery of every bandit variant (``docs/bandit-variants.md``).

``python -m analyses.bandit_variants_recovery --out DIR [--subjects N] [--trials T]
[--replicates R] [--method {mle,map}] [--model-recovery M] [--seed S] [--workers W]``
runs, for each variant of
:data:`modfit.models.bandit_variants.BANDIT_VARIANTS` (and the base ``bandit``),

- one parameter-recovery study of ``N`` subjects x ``T`` trials (one block,
  MLE or MAP with the model's declared priors, 3 starts, the generating distributions of
  :mod:`modfit.recovery.distributions`), in ``DIR/<model>/`` (the recovery
  API's own folder: it resumes);
- ``R`` replicate studies of 20 subjects x ``T`` trials (seeds ``S+1 ..
  S+R``), whose spread of correlations says what a study of the tests' size
  (``tests/test_bandit_variants_fit.py``) can show, in ``DIR/<model>-small/``;

and, with ``--model-recovery M``, one model-recovery study of ``M`` subjects
per model over all of them (``DIR/model-recovery/``, the API's folder with
its confusion figures); and writes ``DIR/bandit_variants_recovery.json`` (settings, every
parameter's statistics, the replicates' correlations, timings),
``DIR/bandit_variants_recovery.md`` (the table the docs paste) and
``DIR/bandit_variants_recovery.png`` (true against recovered, one row per
variant).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

MODELS = ("bandit", "bandit-gainloss", "bandit-forget", "bandit-sticky", "bandit-lapse",
          "bandit-pearcehall", "bandit-gainloss-sticky")
SMALL = 20


def _study(model, n, trials, seed, out, executor, method):
    from modfit.fitting.optimize import ConvergenceWarning
    from modfit.recovery import parameter_recovery

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return parameter_recovery("bandit", model, n_subjects=n, n_trials=trials, n_episodes=1,
                                  seed=seed, out=out, progress=False, plots=False,
                                  executor=executor, method=method)


def run(out: Path, subjects: int, trials: int, replicates: int, seed: int,
        workers: int, method: str = "mle", model_subjects: int = 0) -> dict:
    """Every study; the JSON record (also written to ``out``)."""
    from modfit.recovery.executors import make_executor

    executor = make_executor("serial" if workers == 1 else "local", workers=workers)
    out.mkdir(parents=True, exist_ok=True)
    record: dict = {"settings": {"subjects": subjects, "trials": trials, "episodes": 1,
                                 "replicates": replicates, "replicate_subjects": SMALL,
                                 "seed": seed, "method": method, "starts": 3},
                    "models": {}}
    tables = {}
    for model in MODELS:
        t0 = time.perf_counter()
        res = _study(model, subjects, trials, seed, out / model, executor, method)
        rows = res.parameters_.set_index("parameter")
        small = {p: [] for p in rows.index}
        small_rho = {p: [] for p in rows.index}
        for r in range(replicates):
            rep = _study(model, SMALL, trials, seed + 1 + r, out / f"{model}-small" / str(r),
                         executor, method).parameters_.set_index("parameter")
            for p in rows.index:
                small[p].append(float(rep.loc[p, "pearson_r"]))
                small_rho[p].append(float(rep.loc[p, "spearman_rho"]))
        record["models"][model] = {
            "distributions": res.settings_["distributions"],
            "parameters": {p: {k: _num(rows.loc[p, k]) for k in
                               ("pearson_r", "spearman_rho", "bias", "rmse", "share_at_bound")}
                           for p in rows.index},
            "replicates_pearson_r": small,
            "replicates_spearman_rho": small_rho,
            "seconds": round(time.perf_counter() - t0, 1),
        }
        tables[model] = res.recovery_
        print(f"{model}: " + ", ".join(f"{p} r={rows.loc[p, 'pearson_r']:.3f}"
                                        for p in rows.index), flush=True)
    if model_subjects:
        record["model_recovery"] = _model_recovery(out, model_subjects, trials, seed, method,
                                                   executor)
    (out / "bandit_variants_recovery.json").write_text(json.dumps(record, indent=1) + "\n")
    (out / "bandit_variants_recovery.md").write_text(markdown(record))
    figure(tables, record, out / "bandit_variants_recovery.png")
    return record


def _model_recovery(out: Path, n: int, trials: int, seed: int, method: str, executor) -> dict:
    """Every model simulated ``n`` times and fitted by every model; the confusion matrices."""
    from modfit.fitting.optimize import ConvergenceWarning
    from modfit.recovery import model_recovery

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        res = model_recovery("bandit", MODELS, n_subjects=n, n_trials=trials, n_episodes=1,
                             seed=seed, method=method, out=out / "model-recovery",
                             progress=False, executor=executor)
    print(res.summary(), flush=True)
    return {"subjects_per_model": n,
            **{f"confusion_{ev}": {sim: {fit: _num(v) for fit, v in row.items()}
                                   for sim, row in getattr(res, f"confusion_{ev}_")
                                   .to_dict("index").items()}
               for ev in ("bic", "lme")},
            "no_winner_bic": int(res.winners_["winner_bic"].isna().sum()),
            "no_winner_lme": int(res.winners_["winner_lme"].isna().sum()),
            "seconds": round(time.perf_counter() - t0, 1)}


def _num(v) -> float | None:
    v = float(v)
    return None if not np.isfinite(v) else round(v, 4)


def markdown(record: dict) -> str:
    """The table of every variant's parameters (what ``docs/bandit-variants.md`` shows)."""
    s = record["settings"]
    lines = [
        f"{s['subjects']} subjects x {s['trials']} trials (one block), {s['method'].upper()}, "
        f"{s['starts']} "
        f"starts, seed {s['seed']}; the last two columns: Pearson r and Spearman rho of "
        f"{s['replicates']} studies of {s['replicate_subjects']} subjects x {s['trials']} "
        "trials (min / median / max).",
        "",
        "| model | parameter | generating distribution | pearson r | spearman rho | bias | rmse "
        "| at bound | r, 20 subjects | rho, 20 subjects |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for model, m in record["models"].items():
        for p, st in m["parameters"].items():
            spread = [_spread(m[key].get(p, [])) for key in
                      ("replicates_pearson_r", "replicates_spearman_rho")]
            lines.append(
                f"| `{model}` | `{p}` | `{m['distributions'].get(p, '')}` | "
                f"{_fmt(st['pearson_r'])} | {_fmt(st['spearman_rho'])} | {_fmt(st['bias'])} | "
                f"{_fmt(st['rmse'])} | {_fmt(st['share_at_bound'])} | {spread[0]} | "
                f"{spread[1]} |")
    mr = record.get("model_recovery")
    if mr:
        names = list(mr["confusion_bic"])
        lines += ["", f"Model recovery: p(fitted model wins by BIC | simulated model), "
                  f"{mr['subjects_per_model']} subjects x {s['trials']} trials per model, "
                  f"{s['method'].upper()}; {mr['no_winner_bic']} datasets without a winner.", "",
                  "| simulated \\ fitted | " + " | ".join(f"`{n}`" for n in names) + " |",
                  "|---|" + "---|" * len(names)]
        for sim in names:
            row = mr["confusion_bic"][sim]
            lines.append(f"| `{sim}` | " + " | ".join(_fmt(row[f]) for f in names) + " |")
    return "\n".join(lines) + "\n"


def _spread(values) -> str:
    v = [x for x in values if np.isfinite(x)]
    return f"{min(v):.2f} / {np.median(v):.2f} / {max(v):.2f}" if v else "-"


def _fmt(v) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def figure(tables: dict, record: dict, path: Path) -> None:
    """True against recovered value of every free parameter, one row per model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    n_cols = max(len(m["parameters"]) for m in record["models"].values())
    fig, axes = plt.subplots(len(tables), n_cols, figsize=(3.0 * n_cols, 2.7 * len(tables)),
                             squeeze=False)
    for i, (model, table) in enumerate(tables.items()):
        params = list(record["models"][model]["parameters"])
        for j in range(n_cols):
            ax = axes[i, j]
            if j >= len(params):
                ax.axis("off")
                continue
            p = params[j]
            x, y = table[f"true_{p}"].to_numpy(float), table[f"fit_{p}"].to_numpy(float)
            ax.scatter(x, y, s=8, alpha=0.6)
            lo, hi = np.nanmin(np.r_[x, y]), np.nanmax(np.r_[x, y])
            ax.plot([lo, hi], [lo, hi], color="grey", lw=0.8, label="identity")
            r = record["models"][model]["parameters"][p]["pearson_r"]
            ax.set_title(f"{p}: r = {_fmt(r)}", fontsize=9)
            ax.set_xlabel(f"true {p}", fontsize=8)
            ax.set_ylabel((f"{model}\n" if j == 0 else "") + f"recovered {p}", fontsize=8)
            ax.tick_params(labelsize=7)
            if p == "tau":
                ax.set_xscale("log")
                ax.set_yscale("log")
                for axis in (ax.xaxis, ax.yaxis):
                    axis.set_minor_formatter(NullFormatter())
    axes[0, 0].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--subjects", type=int, default=100)
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--replicates", type=int, default=10)
    ap.add_argument("--method", choices=("mle", "map"), default="mle")
    ap.add_argument("--model-recovery", type=int, default=0, metavar="M",
                    help="subjects per model of a model-recovery study (0: none)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    a = ap.parse_args(argv)
    run(a.out, a.subjects, a.trials, a.replicates, a.seed, a.workers, a.method,
        a.model_recovery)
    print(f"wrote {a.out}/bandit_variants_recovery.json, .md and .png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
