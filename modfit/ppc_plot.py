"""The standard figure of a posterior predictive check: choice rates over trials.

For each option (and each choosing module: a bimanual hand), the moving average of
choosing it, over the subject's trials: the data's, and the posterior predictive
mean with its 90% band (5th to 95th percentile over the predictive draws of the
same moving average). One panel for the group (at each trial, the mean over the
subjects that have it) above a grid of subjects. The moving average is centred,
``window`` trials wide and never crosses an episode (block) boundary: it is cut
short at the episode's ends.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from modfit.figures import pyplot, save_png

__all__ = ["plot_choice_rates", "moving_rate", "MAX_SUBJECTS", "WINDOW", "BAND"]

MAX_SUBJECTS = 16
"""Subjects drawn in the grid at most: the first ones in the posterior's order."""
WINDOW = 10
"""Trials in the moving average (modfit's choice)."""
BAND = (5.0, 95.0)
"""Percentiles of the predictive band."""


def moving_rate(x: np.ndarray, episode: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average of ``x [..., T]`` along its last axis, within episodes.

    At step ``t`` the mean of ``x`` over steps ``t - window // 2`` to
    ``t - window // 2 + window - 1`` that lie in ``t``'s episode.
    """
    x = np.asarray(x, dtype=float)
    episode = np.asarray(episode)
    T = episode.shape[0]
    t = np.arange(T)
    starts = np.r_[True, episode[1:] != episode[:-1]]
    first = np.maximum.accumulate(np.where(starts, t, 0))
    ends = np.r_[starts[1:], True]
    last = np.minimum.accumulate(np.where(ends, t, T - 1)[::-1])[::-1]
    lo = np.maximum(first, t - window // 2)
    hi = np.minimum(last + 1, t - window // 2 + window)
    cs = np.concatenate([np.zeros(x.shape[:-1] + (1,)), np.cumsum(x, axis=-1)], axis=-1)
    return (cs[..., hi] - cs[..., lo]) / (hi - lo)


def _series(idata) -> list[tuple[int | None, int, str]]:
    """``(chooser index or None, option, label)`` of every curve: every option, or of two
    options the second only (the first's rate is one minus it)."""
    pp = idata.posterior_predictive
    options = [int(o) for o in pp["option"].values]
    labels = json.loads(pp.attrs.get("modfit_option_labels", "null")) or [
        f"option {o}" for o in options]
    drawn = options[1:] if len(options) == 2 else options
    if "chooser" in pp["y"].dims:
        choosers = [str(c) for c in pp["chooser"].values]
        return [(c, o, f"{choosers[c]}: {labels[o]}") for c in range(len(choosers))
                for o in drawn]
    return [(None, o, str(labels[o])) for o in drawn]


def _rates(y: np.ndarray, chooser, option: int, episode: np.ndarray, window: int):
    v = y if chooser is None else y[..., chooser]
    return moving_rate((v == option).astype(float), episode, window)


def _draw_panel(ax, x, data, pred, colour, label, show_label: bool) -> None:
    lo, hi = np.percentile(pred, BAND, axis=0)
    ax.fill_between(x, lo, hi, color=colour, alpha=0.22, lw=0,
                    label=f"{label}: 90% predictive band" if show_label else None)
    ax.plot(x, pred.mean(axis=0), color=colour, lw=1.2, ls="--",
            label=f"{label}: predictive mean" if show_label else None)
    ax.plot(x, data, color=colour, lw=1.4, label=f"{label}: data" if show_label else None)


def _episode_lines(ax, episode: np.ndarray) -> None:
    for t in np.flatnonzero(episode[1:] != episode[:-1]) + 1:
        ax.axvline(t - 0.5, color="0.75", lw=0.6, zorder=0)


def plot_choice_rates(idata, path: str | Path, *, window: int = WINDOW,
                      max_subjects: int = MAX_SUBJECTS) -> Path:
    """Draw the choice-rate figure of :func:`modfit.ppc.posterior_predictive`'s result.

    Parameters
    ----------
    idata : arviz.InferenceData
        With ``posterior_predictive`` and ``observed_data`` ``y``.
    path : str or Path
        The PNG to write (atomically).
    window : int
        Trials in the moving average.
    max_subjects : int
        Subjects in the grid at most: the first ``max_subjects`` in the posterior's
        order (the figure says so when there are more); the group panel uses all.

    Returns
    -------
    Path
    """
    plt = pyplot()
    pp, od = idata.posterior_predictive, idata.observed_data
    y_pred = pp["y"].stack(sample=("chain", "draw")).transpose("sample", ...).values
    y_obs = od["y"].values
    subj = pp["obs_subject"].values.astype(str)
    episode = pp["obs_episode"].values
    subjects = list(dict.fromkeys(subj))
    series = _series(idata)
    colours = [f"C{i % 10}" for i in range(len(series))]
    shown = subjects[:max_subjects]
    ylabel = "choice rate"
    if pp.sizes["option"] == 2:
        ylabel = f"rate of choosing {series[0][2].split(': ')[-1]}"
    ncol = min(4, len(shown))
    nrow = math.ceil(len(shown) / ncol)
    fig = plt.figure(figsize=(3.3 * ncol + 2.6, 2.3 * nrow + 3.0), layout="constrained")
    grid = fig.add_gridspec(nrow + 1, ncol, height_ratios=[1.35] + [1.0] * nrow)
    group_ax = fig.add_subplot(grid[0, :])
    per_subject: dict[str, list] = {}
    for k, s in enumerate(shown + [s for s in subjects if s not in shown]):
        sel = subj == s
        ep = episode[sel]
        curves = [(_rates(y_obs[sel], c, o, ep, window), _rates(y_pred[:, sel], c, o, ep, window))
                  for c, o, _ in series]
        per_subject[s] = curves
        if k < len(shown):
            ax = fig.add_subplot(grid[1 + k // ncol, k % ncol])
            x = np.arange(1, int(sel.sum()) + 1)
            for (data, pred), colour, (_, _, label) in zip(curves, colours, series, strict=True):
                _draw_panel(ax, x, data, pred, colour, label, False)
            _episode_lines(ax, ep)
            ax.set_ylim(0.0, 1.0)
            ax.set_title(f"subject {s}", fontsize=9)
            ax.tick_params(labelsize=7)
            if k % ncol == 0:
                ax.set_ylabel(ylabel, fontsize=8)
            if k // ncol == nrow - 1 or k + ncol >= len(shown):
                ax.set_xlabel("trial", fontsize=8)
    longest = max(len(v[0][0]) for v in per_subject.values())
    x = np.arange(1, longest + 1)
    for j, (colour, (_, _, label)) in enumerate(zip(colours, series, strict=True)):
        data = np.full((len(subjects), longest), np.nan)
        pred = np.full((len(subjects), y_pred.shape[0], longest), np.nan)
        for i, s in enumerate(subjects):
            d, p = per_subject[s][j]
            data[i, : len(d)] = d
            pred[i, :, : p.shape[1]] = p
        _draw_panel(group_ax, x, np.nanmean(data, axis=0), np.nanmean(pred, axis=0), colour,
                    label, True)
    first = subj == subjects[0]
    if all((subj == s).sum() == first.sum() and np.array_equal(episode[subj == s],
                                                               episode[first])
           for s in subjects):
        _episode_lines(group_ax, episode[first])
    group_ax.set_ylim(0.0, 1.0)
    group_ax.set_xlabel("trial")
    group_ax.set_ylabel(ylabel)
    group_ax.set_title(f"group: mean over all {len(subjects)} subject(s)", fontsize=10)
    group_ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    rule = (f"subjects: all {len(subjects)}" if len(shown) == len(subjects) else
            f"subjects: the first {len(shown)} of {len(subjects)} in the posterior's order")
    n_draws = y_pred.shape[0]
    fig.suptitle(
        f"{pp.attrs.get('modfit_model', '')}: posterior predictive choice rates, one step "
        f"ahead ({n_draws} draws)\n{window}-trial moving average within blocks; {rule}",
        fontsize=10,
    )
    return save_png(plt, fig, Path(path), dpi=110)
