"""``modfit predict LOG --fits FITS.csv``: per-step action probabilities of a fitted model."""

from __future__ import annotations

from modfit.cli.options import add_bandit_csv_options, add_map_option
from modfit.cli.ppc import add_ppc_options
from modfit.errors import UserError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "predict",
        help="per-step probabilities of the observed actions under fitted parameters, "
        "or predicted walkway routes (--queries)",
        description="Replay a fitted model on a log and write, per step, the "
        "log-probability of the observed action(s) (for cross-validation and plots). "
        "With --queries, predict walkway routes instead (below).",
    )
    p.add_argument("log", help="log file or folder (with --queries: a walkway VR folder)")
    p.add_argument("--fits", required=True, help="FITS.csv from 'modfit fit' (with "
                   "--posterior-predictive: FITS.nc of a NUTS fit)")
    p.add_argument("--model", default=None, help="model name (default: the one in FITS.csv)")
    p.add_argument("--format", default=None)
    add_bandit_csv_options(p)
    add_map_option(p, allow_truncated=True)
    p.add_argument("--out", required=True, help="PREDICTIONS.csv (with --queries: R.csv; "
                   "with --posterior-predictive: PPC.nc)")
    p.add_argument("--force", action="store_true")
    routes = p.add_argument_group(
        "route prediction",
        description="modfit predict FOLDER --fits FITS.csv --queries Q.csv --out R.csv. "
        "FOLDER holds walkway VR trials (subjSS/SS_TRIAL_TASK.data), FITS.csv a route "
        "model's fits ('modfit fit FOLDER --by-condition'; rows with an error are not used). "
        "Q.csv has the columns trial (a file name without .data, e.g. 31_10_3), origin and "
        "target (0-based line numbers in that file, target > origin); other columns are "
        "kept. R.csv: the same rows in the same order, then x, z (the predicted position at "
        "line target, in the file's coordinates, m), subject, condition, n_steps (samples "
        "from origin to target) and fit (the fit row used, e.g. 31@targ). A prediction uses "
        "only the file's lines up to and including origin, with the scene as it stands then: "
        "the model is given the trial cut after origin and rolls the walker n_steps samples "
        "on. A subject without a usable fit in a trial's condition is predicted with the "
        "median of that condition's fits over subjects (fit group@targ; a notice on stderr); "
        "a condition nobody has a fit of is refused. Refused, naming the row of Q.csv (its "
        "data row and line) and writing nothing: an unknown trial, a line number that is not "
        "a whole number >= 0, a line past the file's samples or a blank one, target <= "
        "origin, an empty file, a missing or doubled column.",
    )
    routes.add_argument("--queries", metavar="Q.csv", default=None,
                        help="route queries: columns trial, origin, target")
    add_ppc_options(p)
    p.set_defaults(func=run)


def _warnings_to_stderr(call, notices: type | tuple = ()):
    """``call()``, its warnings printed to stderr as one line each (``notice:`` for the
    categories in ``notices``, ``warning:`` for the rest)."""
    import sys
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = call()
    for w in caught:
        kind = "notice" if issubclass(w.category, notices) else "warning"
        print(f"{kind}: {w.message}", file=sys.stderr)
    return out


def read_fits(path: str):
    """A FITS.csv and the task of the log it was fitted on (from its JSON sidecar, if any).

    Returns
    -------
    fits : pandas.DataFrame
    task : str or None
        ``settings.task`` of ``<path>.json``; None without a sidecar.

    Raises
    ------
    modfit.errors.UserError
        For a missing, empty or unreadable file or sidecar.
    """
    import json
    from pathlib import Path

    from modfit.fitting.fits_csv import read_fits_csv

    p = Path(path)
    fits = read_fits_csv(p, f"--fits {path}")
    sidecar = Path(f"{p}.json")
    task = None
    if sidecar.is_file():
        try:
            info = json.loads(sidecar.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise UserError(f"{sidecar}: the fits' JSON sidecar is not JSON ({exc})") from None
        settings = info.get("settings") if isinstance(info, dict) else None
        if isinstance(settings, dict) and isinstance(settings.get("task"), str):
            task = settings["task"]
        models = info.get("models") if isinstance(info, dict) else None
        if isinstance(models, list):  # several models in one FITS.csv
            tasks = {
                m["settings"].get("task") for m in models
                if isinstance(m, dict) and isinstance(m.get("settings"), dict)
            }
            task = tasks.pop() if len(tasks) == 1 and None not in tasks else None
    return fits, task


def run(args) -> int:

    if args.posterior_predictive:
        from modfit.cli.ppc import run_ppc

        return run_ppc(args)
    from modfit.cli.ppc import refuse_ppc_options

    refuse_ppc_options(args)
    if args.queries is not None:
        return run_routes(args)

    from modfit.cli.options import output_path, read_input_log
    from modfit.formats.atomic import atomic_write
    from modfit.predict import predict

    out = output_path(args.out, args.force, suffixes=(".csv",))
    fits, task = read_fits(args.fits)
    if args.allow_truncated and args.map is None:
        raise UserError("--allow-truncated is for a recording read with --map")
    cut = {"allow_truncated": True} if args.allow_truncated else {}  # only with --map
    log = read_input_log(args.log, fmt=args.format, columns=args.columns, arms=args.arms,
                         map_path=args.map, **cut)
    table = _warnings_to_stderr(
        lambda: predict(log, fits, model=args.model, source=args.fits, task=task))
    with atomic_write(out) as f:
        table.to_csv(f, index=False)
    print(f"wrote {out}: {len(table)} steps; mean log-probability per step "
          f"{table['logp'].mean():.4f}")
    return 0


def run_routes(args) -> int:
    """``modfit predict FOLDER --fits FITS.csv --queries Q.csv --out R.csv`` (or a recording
    and ``--map MAP.toml`` instead of the folder)."""

    from modfit.cli.options import output_path
    from modfit.formats.atomic import atomic_write
    from modfit.routes import RouteFallback, predict_routes

    out = output_path(args.out, args.force, suffixes=(".csv",))
    if args.allow_truncated and args.map is None:
        raise UserError("--allow-truncated is for a recording read with --map")
    if args.format not in (None, "walkway-vr"):
        raise UserError(f"--format {args.format}: route prediction (--queries) reads a walkway "
                        "VR folder (--format walkway-vr, or leave it out)")
    fits, task = read_fits(args.fits)
    if task is not None and task != "walkway-vr":
        raise UserError(f"--fits {args.fits}: the fits were made on a {task!r} log; route "
                        "prediction needs fits of a walkway VR folder")
    trials = args.log
    if args.map is not None:  # the recording's trials, named SUBJECT_TRIAL_TASK
        from modfit.formats.recording_log import read_recording_trials
        from modfit.routes import recording_trial_names

        trials = recording_trial_names(read_recording_trials(
            args.log, args.map, allow_truncated=args.allow_truncated))
    table = _warnings_to_stderr(
        lambda: predict_routes(trials, fits, args.queries, model=args.model, source=args.fits),
        notices=RouteFallback)
    with atomic_write(out) as f:
        table.to_csv(f, index=False)
    print(f"wrote {out}: {len(table)} predicted positions of {table['trial'].nunique()} "
          f"trial(s)")
    return 0
