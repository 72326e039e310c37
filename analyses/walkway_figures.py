"""Figures of the human walkway analysis: trajectories with held-out headings, weights, errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from analyses.walkway_fits import CONDITIONS, MODULES


def plot_trajectories(path: Path, log, steps: pd.DataFrame, records: dict, subject: str,
                      variant: str = "expert_vm", every: int = 3) -> None:
    """One trial per condition: path, objects, walk and held-out predicted headings."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from modfit.models.expert import geometry_settings

    radii = geometry_settings(log.meta)["radii"]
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
        rec = records[(subject, trial)]
        W = rec.waypoints
        ax.plot(W[:, 0], W[:, 1], "-", color="0.8", lw=18, solid_capstyle="round", zorder=0)
        ax.plot(W[:, 0], W[:, 1], "--", color="0.5", lw=0.8)
        for xy in rec.obstacles[0]:
            ax.add_patch(plt.Circle(xy, radii["obstacle"], color="tab:red", alpha=0.6))
        for xy in rec.targets[0]:
            ax.add_patch(plt.Circle(xy, radii["target"], color="tab:blue", alpha=0.5))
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
