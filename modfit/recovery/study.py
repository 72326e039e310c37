"""The recovery study engine: work items, running them (resumable), and their seeds.

A study is a list of :class:`WorkItem`: simulate one subject with known
parameters, fit one or more models to it. :func:`run_study` runs the items not
yet in the study folder on an executor and saves each as it finishes.
Parameter recovery (:mod:`modfit.recovery.parameter_recovery`) and model
recovery (:mod:`modfit.recovery.model_recovery`) build their items and tables
on it.
"""

from __future__ import annotations

import time
import traceback
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from modfit.errors import ModelSpecError, UserError
from modfit.recovery.distributions import ParameterSpace
from modfit.recovery.executors import Executor, SerialExecutor
from modfit.recovery.store import StudyStore

__all__ = [
    "FitSpec",
    "MISSED_TOL",
    "TRIAL_TASKS",
    "WorkItem",
    "check_simulable",
    "length_settings",
    "run_item",
    "run_study",
    "streams",
    "subject_ids",
    "subject_seeds",
    "write_csv",
]

#: A fit whose log-likelihood is more than this below the log-likelihood at
#: the generating parameters missed the maximum (``missed_optimum``).
MISSED_TOL = 1e-3

#: Tasks whose length is set in trials (``n_trials``, one session or block per
#: episode); the others are set in episodes.
TRIAL_TASKS = ("bimanual", "bandit")


# -----------------------------------------------------------------------------
# one work item: simulate one dataset, fit one or more models to it
# -----------------------------------------------------------------------------
@dataclass(frozen=True)
class FitSpec:
    """One model to fit to a simulated dataset (names and numbers only: pickles)."""

    model: str
    free: tuple[str, ...]
    fixed: dict


@dataclass(frozen=True)
class WorkItem:
    """Everything a worker needs to simulate one subject and fit it (picklable).

    Attributes
    ----------
    key : str
        The item's name in the study folder.
    index : int
        The child-seed index of the subject.
    subject : str
        Subject id in the simulated log.
    task, generating : str
        Task and generating model names.
    task_settings : dict
    n_episodes : int or None
    true : dict
        The drawn (free) generating parameters.
    held : dict
        The generating model's other parameters.
    entropy : int
        Root entropy of the study's ``SeedSequence``.
    spawn_key : tuple of int
        The subject's child seed's spawn key.
    fits : tuple of FitSpec
        Models to fit.
    starts : int
    method : str
    fit_seed : int
    """

    key: str
    index: int
    subject: str
    task: str
    generating: str
    task_settings: dict
    n_episodes: int | None
    true: dict
    held: dict
    entropy: int
    spawn_key: tuple
    fits: tuple
    starts: int
    method: str
    fit_seed: int


def _fit_record(res, spec: FitSpec) -> dict:
    row = res.subjects_.iloc[0]

    def f(v):
        try:
            return float(v)
        except (TypeError, ValueError):
            return float("nan")

    err = row["error"]
    return {
        "model": spec.model,
        "free": list(spec.free),
        "params": {n: f(row[n]) for n in spec.free},
        "se": {n: f(row[f"se_{n}"]) for n in spec.free},
        "loglik": f(row["loglik"]),
        "n_obs": int(row["n_obs"]),
        "k": int(row["k"]),
        "aic": f(row["aic"]),
        "bic": f(row["bic"]),
        "lme": f(row["lme"]),
        "converged": bool(row["converged"]),
        "at_bound": bool(row["at_bound"]),
        "bound_params": str(row["bound_params"] or "").split(),
        "hessian_pd": bool(row["hessian_pd"]),
        "n_starts_at_best": int(row["n_starts_at_best"]),
        "error": None if err is None or (isinstance(err, float) and np.isnan(err)) else str(err),
    }


def run_item(item: WorkItem) -> dict:
    """Simulate ``item``'s subject and fit each of its models; never raises.

    Returns
    -------
    dict
        ``key, index, subject, generating, true, held, fits: {model: {...}},
        n_steps, seconds`` and ``error`` (``None``, or the traceback's last
        lines when the simulation or a fit raised).
    """
    from modfit.fit import fit
    from modfit.simulation import simulate_log

    t0 = time.perf_counter()
    rec: dict = {
        "key": item.key,
        "index": item.index,
        "subject": item.subject,
        "generating": item.generating,
        "true": dict(item.true),
        "held": dict(item.held),
        "spawn_key": list(item.spawn_key),
        "fits": {},
        "error": None,
    }
    try:
        seq = np.random.SeedSequence(item.entropy, spawn_key=tuple(item.spawn_key))
        log = simulate_log(
            item.task,
            item.generating,
            subjects=[item.subject],
            seed=seq,
            subject_params={item.subject: {**item.held, **item.true}},
            n_episodes=item.n_episodes,
            task_settings=dict(item.task_settings),
        )
        rec["n_steps"] = int(len(log.steps))
        for spec in item.fits:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = fit(
                    log, spec.model, free=list(spec.free), fixed=dict(spec.fixed),
                    method=item.method, starts=item.starts, seed=item.fit_seed,
                    by_condition=False, progress=False,
                )
            rec["fits"][spec.model] = _fit_record(res, spec)
            if spec.model == item.generating:
                rec["loglik_true"] = loglik_at(log, item, spec)
    except Exception as exc:  # one bad subject must not end a study
        tb = traceback.format_exception(exc)
        rec["error"] = f"{type(exc).__name__}: {exc} | " + "".join(tb[-3:]).strip()[-800:]
    rec["seconds"] = time.perf_counter() - t0
    return rec


def loglik_at(log, item: WorkItem, spec: FitSpec) -> float:
    """Log-likelihood of the simulated data at the generating parameters.

    An MLE fit should reach at least this value; a fit below it means the
    optimiser missed the maximum (not that the parameter is unidentifiable).
    """
    from modfit.models.registry import get_model

    m = get_model(spec.model)
    s = m.spec(log.meta)
    values = {p.name: p.default for p in s.parameters}
    values.update(spec.fixed)
    values.update(item.true)
    theta = np.array([float(values[n]) for n in s.names])
    return float(s.loglik(theta, m.prepare(log, item.subject)))


def subject_seeds(seed: int, n: int) -> tuple[int, list[np.random.SeedSequence]]:
    """The study's root entropy and its ``n`` child seeds."""
    root = np.random.SeedSequence(seed)
    entropy: Any = root.entropy  # an int, as numpy makes it
    return int(entropy), root.spawn(n)


def streams(child: np.random.SeedSequence) -> tuple[np.random.Generator, int]:
    """From a subject's child seed: the generator of its parameters and its fit seed.

    ``simulate_log(seed=child)`` uses ``child.spawn(1)[0]``; the parameters use
    the second spawned child and the fit seed is drawn from the third.
    """
    fresh = np.random.SeedSequence(child.entropy, spawn_key=child.spawn_key)
    _sim, par, fit_seq = fresh.spawn(3)
    return np.random.default_rng(par), int(fit_seq.generate_state(1, dtype=np.uint32)[0])


def length_settings(task: str, n_trials: int | None, n_episodes: int | None) -> dict:
    """``task_settings`` for ``--trials`` (trials per subject, split evenly over the
    episodes); refuse ``--trials`` where trials are not a setting."""
    return study_design(task, n_trials, n_episodes)[0]


def study_design(task: str, n_trials: int | None, n_episodes: int | None,
                 task_settings: Mapping | None = None) -> tuple[dict, int, dict]:
    """The simulated design: ``(task settings, episodes per subject, design record)``.

    ``n_trials`` is the number of trials per subject: one episode of that many
    trials, or ``n_episodes`` episodes of ``n_trials / n_episodes`` (which must
    divide). Without it the task's own session length and the task's default
    number of episodes (``modfit.simulate.TASK_EPISODES``) are used. The record
    says ``episodes x trials`` per subject.
    """
    from modfit.simulate import TASK_EPISODES
    from modfit.tasks.registry import make_task

    if n_episodes is not None and int(n_episodes) < 1:
        raise UserError(f"--episodes {n_episodes}: expected at least 1")
    ts: dict = {}
    if n_trials is not None:
        if task not in TRIAL_TASKS:
            raise UserError(
                f"--trials sets the length of {', '.join(TRIAL_TASKS)} sessions; for {task!r} "
                "use --episodes"
            )
        if int(n_trials) < 1:
            raise UserError(f"--trials {n_trials}: expected at least 1")
        episodes = 1 if n_episodes is None else int(n_episodes)
        if int(n_trials) % episodes:
            raise UserError(f"--trials {n_trials} (per subject) does not split into "
                            f"--episodes {episodes} of equal length")
        ts = {"n_trials": int(n_trials) // episodes}
    else:
        episodes = int(n_episodes if n_episodes is not None else TASK_EPISODES.get(task, 10))
    length = getattr(make_task(task, **{**dict(task_settings or {}), **ts}), "episode_len",
                     None)
    record = {"episodes_per_subject": episodes,
              "trials_per_episode": None if length is None else int(length),
              "trials_per_subject": None if length is None else int(length) * episodes}
    return ts, episodes, record


def design_text(design: dict, n_subjects: int) -> str:
    """``"30 subjects x 1 episode x 100 trials (100 trials per subject)"``."""
    e, t = design["episodes_per_subject"], design["trials_per_episode"]
    head = f"{n_subjects} subject{'s' if n_subjects != 1 else ''} x {e} episode" + (
        "s" if e != 1 else "")
    if t is None:
        return head
    return head + f" x {t} trials ({design['trials_per_subject']} trials per subject)"


def subject_ids(n: int) -> list[str]:
    width = max(3, len(str(n)))
    return [f"s{i + 1:0{width}d}" for i in range(n)]


def check_simulable(task: str, model: str, task_settings: dict, space: ParameterSpace) -> None:
    """Refuse early (UserError) a model that cannot be simulated in ``task``."""
    from modfit.models.registry import get_model
    from modfit.tasks.registry import make_task

    values = {**space.held, **{n: float(np.mean(space.bounds[n])) for n in space.free}}
    try:
        get_model(model).simulation_values(task, make_task(task, **task_settings), values)
    except ModelSpecError as exc:
        raise UserError(f"cannot simulate model {model!r} in task {task!r}: {exc}") from exc


def run_study(
    items: Sequence[WorkItem],
    store: StudyStore | None,
    executor: Executor | None,
    progress: bool,
    desc: str,
) -> tuple[list[dict], dict]:
    """Run the items not yet in ``store``, saving each as it finishes; all records, in order."""
    from tqdm import tqdm

    done = store.done() if store is not None else {}
    todo = [it for it in items if it.key not in done]
    records = dict(done)
    executor = executor or SerialExecutor()
    t0 = time.perf_counter()
    with tqdm(total=len(items), initial=len(items) - len(todo), desc=desc,
              disable=not progress, unit="subject") as bar:
        for i, rec in executor.map(run_item, todo):
            records[todo[i].key] = rec
            if store is not None:
                store.save(rec)
            bar.update(1)
    elapsed = time.perf_counter() - t0
    ordered = [records[it.key] for it in items]
    timing = {
        "ran": len(todo),
        "resumed": len(items) - len(todo),
        "seconds": elapsed,
        "items_per_second": (len(todo) / elapsed) if todo and elapsed > 0 else None,
        **(executor.describe()),
    }
    return ordered, timing


def write_csv(df: pd.DataFrame, path: Path, index: bool = False) -> None:
    """Write ``df`` to ``path`` atomically."""
    from modfit.formats.atomic import write_frame_csv

    write_frame_csv(df, path, index=index)
