"""What the three chapter studies share: settings, resumable repetitions, files.

Settings
--------
Each study module holds ``SETTINGS``, a dict with three parts:

- ``"chapter"``: values Rothkopf & Ballard (2013, sec. 6) state;
- ``"modfit"``: values the chapter leaves open, chosen by modfit (documented
  in ``docs/reproduce.md``);
- ``"quick"``: overrides for ``--quick`` (smaller runs for tests).

:func:`resolve` merges them into one flat dict (``quick`` last, only when
asked); a key may appear in only one of ``chapter`` and ``modfit``.

Repetitions
-----------
:func:`run_jobs` runs a study's repetitions (one job per condition and
repetition) in up to ``workers`` processes with a tqdm bar. Each job's
result, a dict of numpy arrays, is written atomically to
``OUT/runs/<job>.npz`` as it finishes, together with a fingerprint of the job's
arguments; a rerun loads every finished job whose fingerprint matches and
runs only the rest, so an interrupted reproduction resumes.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Sequence
from concurrent.futures import as_completed
from pathlib import Path
from typing import Any

import numpy as np

from modfit.common import jsonable
from modfit.formats.atomic import atomic_write, write_frame_csv


def resolve(settings: dict, quick: bool = False) -> dict:
    """Flatten a study's ``SETTINGS`` (``chapter`` + ``modfit`` [+ ``quick``]).

    Parameters
    ----------
    settings : dict
        ``{"chapter": {...}, "modfit": {...}, "quick": {...}}``; a flat dict
        (already resolved) is returned as a copy.
    quick : bool
        Apply the ``quick`` overrides.

    Returns
    -------
    dict
        One value per setting.
    """
    if not {"chapter", "modfit"} <= set(settings):
        return dict(settings)
    both = set(settings["chapter"]) & set(settings["modfit"])
    if both:
        raise ValueError(f"settings {sorted(both)} are marked both chapter and modfit")
    out = {**settings["chapter"], **settings["modfit"]}
    if quick:
        unknown = set(settings.get("quick", {})) - set(out)
        if unknown:
            raise ValueError(f"quick overrides of unknown settings {sorted(unknown)}")
        out.update(settings.get("quick", {}))
    return out


def provenance(settings: dict) -> dict[str, str]:
    """``{setting: "chapter" | "modfit"}`` for a study's ``SETTINGS``."""
    out = {k: "chapter" for k in settings.get("chapter", {})}
    out.update({k: "modfit" for k in settings.get("modfit", {})})
    return out


def fingerprint(obj: Any) -> str:
    """A short stable hash of a JSON-able object (a job's arguments)."""
    text = json.dumps(jsonable(obj, other="error"), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _save_npz(path: Path, arrays: dict[str, np.ndarray], fp: str) -> None:
    with atomic_write(path, "wb") as f:
        np.savez_compressed(f, _fingerprint=np.array(fp), **arrays)


def _load_npz(path: Path, fp: str) -> dict[str, np.ndarray] | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["_fingerprint"]) != fp:
                return None
            return {k: z[k] for k in z.files if k != "_fingerprint"}
    except (OSError, ValueError, KeyError):
        return None


def run_jobs(
    fn: Callable[..., dict[str, np.ndarray]],
    jobs: Sequence[tuple[str, dict]],
    out_dir: str | os.PathLike,
    *,
    workers: int = 2,
    progress: bool = True,
    desc: str = "runs",
) -> dict[str, dict[str, np.ndarray]]:
    """Run (or load) every job; each result is saved as it finishes.

    Parameters
    ----------
    fn : callable
        A module-level function ``fn(**kwargs) -> dict of ndarray`` (it must
        pickle, for the worker processes).
    jobs : sequence of (name, kwargs)
        Unique job names (file names under ``OUT/runs/``) and arguments;
        the arguments must be JSON-able (they are fingerprinted).
    out_dir : path
        The figure's output folder.
    workers : int
        Processes; 1 runs the jobs in this process.
    progress : bool
        Show a tqdm bar.
    desc : str
        The bar's label.

    Returns
    -------
    dict
        Job name -> its result.
    """
    from tqdm.auto import tqdm

    runs = Path(out_dir) / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict[str, np.ndarray]] = {}
    todo = []
    for name, kwargs in jobs:
        fp = fingerprint({"fn": f"{fn.__module__}.{fn.__name__}", "kwargs": kwargs})
        path = runs / f"{name}.npz"
        loaded = _load_npz(path, fp) if path.exists() else None
        if loaded is not None:
            results[name] = loaded
        else:
            todo.append((name, kwargs, fp, path))
    bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc=desc, disable=not progress)
    try:
        if workers <= 1 or len(todo) <= 1:
            for name, kwargs, fp, path in todo:
                res = fn(**kwargs)
                _save_npz(path, res, fp)
                results[name] = res
                bar.update(1)
        else:
            from modfit.parallel import process_pool

            with process_pool(workers) as pool:
                futures = {pool.submit(fn, **kw): (name, fp, path) for name, kw, fp, path in todo}
                for fut in as_completed(futures):
                    name, fp, path = futures[fut]
                    res = fut.result()
                    _save_npz(path, res, fp)
                    results[name] = res
                    bar.update(1)
    finally:
        bar.close()
    return {name: results[name] for name, _ in jobs}


def run_conditions(
    study: str,
    simulate: Callable[..., dict[str, np.ndarray]],
    s: dict,
    conds: Sequence[tuple[str, dict]],
    *,
    seed: int,
    out_dir: str | os.PathLike,
    progress: bool,
    version: int,
) -> dict:
    """Run (or resume) every condition and repetition of a study's resolved settings ``s``.

    Returns ``settings`` (flat), ``conditions`` (names) and ``results``:
    ``{condition: {name: ndarray stacked over repetitions}}``. A repetition's
    result does not depend on how many repetitions or workers there are.
    """
    sim_keys = {k: v for k, v in s.items() if k not in ("workers", "n_reps")}
    jobs = [
        (f"{study}_{name}_rep{r}",
         {"settings": sim_keys, "agent": agent, "seed": seed, "rep": r, "version": version})
        for name, agent in conds
        for r in range(s["n_reps"])
    ]
    done = run_jobs(simulate, jobs, out_dir, workers=s["workers"], progress=progress, desc=study)
    results = {}
    for name, _ in conds:
        reps = [done[f"{study}_{name}_rep{r}"] for r in range(s["n_reps"])]
        results[name] = {k: np.stack([rep[k] for rep in reps]) for k in reps[0]}
    return {"settings": s, "conditions": [c for c, _ in conds], "results": results}


def study_runner(
    study: str,
    simulate: Callable[..., dict[str, np.ndarray]],
    default_settings: dict,
    version: int,
    conditions: Callable[[dict], Sequence[tuple[str, dict]]] | None = None,
) -> Callable[..., dict]:
    """The ``run()`` of a study module: resolve its settings, run (or resume) every job.

    Parameters
    ----------
    study : str
        The study's name (job names start with it).
    simulate : callable
        The module-level function that runs one repetition.
    default_settings : dict
        The module's ``SETTINGS``.
    version : int
        The module's ``RESULT_VERSION`` (part of every job's fingerprint).
    conditions : callable, optional
        ``conditions(settings) -> [(name, agent settings)]``; without it the
        study has one condition and ``run()`` returns one result per repetition.
    """

    def run(
        settings: dict | None = None,
        out_dir: str | os.PathLike = ".",
        quick: bool = False,
        seed: int = 0,
        progress: bool = True,
    ) -> dict:
        s = resolve(default_settings if settings is None else settings, quick)
        if conditions is not None:
            return run_conditions(study, simulate, s, conditions(s), seed=seed,
                                  out_dir=out_dir, progress=progress, version=version)
        # a repetition does not depend on how many there are or on the worker count
        sim_keys = {k: v for k, v in s.items() if k not in ("workers", "n_reps")}
        jobs = [
            (f"{study}_rep{r}", {"settings": sim_keys, "seed": seed, "rep": r, "version": version})
            for r in range(s["n_reps"])
        ]
        done = run_jobs(simulate, jobs, out_dir, workers=s["workers"], progress=progress,
                        desc=study)
        return {"settings": s, "results": [done[name] for name, _ in jobs]}

    run.__doc__ = f"""Run (or resume) every condition and repetition of the {study} study.

    Parameters
    ----------
    settings : dict, optional
        A ``SETTINGS``-shaped dict (default: the module's) or a flat one.
    out_dir : path
        Output folder; repetitions go to ``out_dir/runs/``.
    quick : bool
        Apply the quick overrides.
    seed : int
        Root seed; repetition ``r`` uses ``SeedSequence(seed).spawn(n)[r]``.
    progress : bool
        Show a progress bar.

    Returns
    -------
    dict
        ``settings`` (flat) and ``results``: with conditions, ``conditions``
        (names) and ``{{condition: {{name: ndarray stacked over repetitions}}}}``;
        without, one dict of arrays per repetition.
    """
    run.__name__ = run.__qualname__ = "run"
    return run


def write_csv(frame, path: str | os.PathLike) -> None:
    """Write a pandas DataFrame as CSV (6 significant digits), atomically."""
    write_frame_csv(frame, path, float_format="%.6g")


def write_json(obj: Any, path: str | os.PathLike) -> None:
    """Write JSON (numpy scalars and arrays allowed), atomically."""
    with atomic_write(path) as f:
        json.dump(jsonable(obj, other="error"), f, indent=2, sort_keys=False)
        f.write("\n")


def bin_means(x: np.ndarray, n_bins: int, axis: int = -1) -> np.ndarray:
    """Means of ``x`` over ``n_bins`` consecutive equal blocks along ``axis``.

    The trailing remainder (when the length is not a multiple) is dropped.
    """
    x = np.moveaxis(np.asarray(x, dtype=float), axis, -1)
    n = x.shape[-1]
    n_bins = max(1, min(n_bins, n))
    size = n // n_bins
    y = x[..., : size * n_bins].reshape(*x.shape[:-1], n_bins, size).mean(axis=-1)
    return np.moveaxis(y, -1, axis)


def bin_centres(n: int, n_bins: int) -> np.ndarray:
    """Centres (1-based item positions) of :func:`bin_means`'s blocks."""
    n_bins = max(1, min(n_bins, n))
    size = n // n_bins
    return (np.arange(n_bins) + 0.5) * size


def mean_sd(x: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation across repetitions (``ddof=1`` when possible)."""
    x = np.asarray(x, dtype=float)
    n = x.shape[axis]
    return x.mean(axis=axis), (x.std(axis=axis, ddof=1) if n > 1 else np.zeros_like(x.mean(axis)))
