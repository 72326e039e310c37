"""``modfit convert LOG --foxglove OUT.mcap``: a log as messages Foxglove shows.

A walkway-vr log (a folder of ``.data`` files, a recording read with
``--map``, or a canonical CSV or MCAP written from either) becomes the
walker's pose and the scene (:mod:`modfit.formats.foxglove_walkway`), with
``--routes R.csv`` the route predictions of ``modfit predict --queries``
drawn from their origins (:mod:`modfit.formats.route_lines`). A choice log
(bandit, bimanual) becomes one JSON message per trial, with ``--fits
FITS.csv`` the fitted choice probabilities (:mod:`modfit.formats.foxglove_choices`).
``docs/foxglove.md`` describes the files.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from modfit.errors import UserError

__all__ = ["add_foxglove_options", "check_foxglove_options", "run_foxglove"]


def add_foxglove_options(p) -> None:
    """The ``Foxglove output`` options of ``modfit convert``."""
    g = p.add_argument_group(
        "Foxglove output",
        description="modfit convert LOG --foxglove OUT.mcap [--routes R.csv | --fits FITS.csv]: "
        "a walkway-vr log as foxglove.PoseInFrame and foxglove.SceneUpdate messages, a choice "
        "log (bandit, bimanual) as JSON messages per trial (docs/foxglove.md; the walkway "
        "output needs modfit[recordings])")
    g.add_argument("--foxglove", action="store_true",
                   help="write the log to OUT (.mcap) as messages Foxglove shows")
    g.add_argument("--routes", metavar="R.csv", default=None,
                   help="walkway: route predictions (modfit predict --queries ... --out R.csv) "
                   "drawn as lines from each origin")
    g.add_argument("--fits", metavar="FITS.csv", default=None,
                   help="choice log: add each trial's fitted choice probability (modfit fit "
                   "--out FITS.csv)")
    g.add_argument("--model", default=None,
                   help="with --fits: the model whose fits to use (when they hold several)")
    g.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="the time base: samples (walkway, default 10) or trials (choice log, "
                   "default 1) per second; the logs have no clock")


def check_foxglove_options(args: argparse.Namespace) -> bool:
    """True for a Foxglove conversion; refuse options that do not go together."""
    given = [f"--{n}" for n in ("routes", "fits", "model", "rate") if getattr(args, n) is not None]
    if not args.foxglove:
        if given:
            raise UserError(f"{', '.join(given)}: only with --foxglove (modfit convert LOG "
                            "--foxglove OUT.mcap)")
        return False
    if args.model is not None and args.fits is None:
        raise UserError("--model: only with --fits")
    return True


def _output(path: str, force: bool) -> Path:
    out = Path(path)
    if out.suffix.lower() != ".mcap":
        raise UserError(f"{path}: --foxglove writes MCAP; expected a file name ending in .mcap")
    if out.is_dir():
        raise UserError(f"{path} is a folder; expected a file name ending in .mcap")
    if out.exists() and not force:
        raise UserError(f"{path} exists; pass --force to overwrite it")
    if not out.parent.exists():
        raise UserError(f"{path}: folder {out.parent} does not exist")
    return out


def run_foxglove(args: argparse.Namespace, read_input) -> int:
    """Read ``args.input`` with ``read_input(args)`` and write ``args.output`` for Foxglove."""
    from modfit.formats.foxglove_choices import CHOICE_TASKS

    out = _output(args.output, args.force)
    log, source = read_input(args)
    task = log.meta.task
    if task == "walkway-vr":
        if args.fits is not None:
            raise UserError("--fits adds choice probabilities to a choice log; for a walkway "
                            "log, draw route predictions with --routes R.csv")
        return _walkway(args, log, source, out)
    if task in CHOICE_TASKS:
        if args.routes is not None:
            raise UserError(f"--routes draws walkway route predictions; {args.input} is a "
                            f"{task} log")
        return _choices(args, log, source, out)
    raise UserError(f"{args.input}: a {task!r} log; --foxglove writes walkway-vr logs and "
                    f"choice logs ({', '.join(CHOICE_TASKS)})")


def _walkway(args, log, source: str, out: Path) -> int:
    from modfit.formats.foxglove_walkway import WALKWAY_RATE, foxglove_types, write_foxglove_walkway
    from modfit.formats.log_trials import walkway_trials_of
    from modfit.formats.route_lines import read_route_lines

    foxglove_types()  # the extra is there, before reading anything more
    trials = walkway_trials_of(log)
    routes = read_route_lines(args.routes, trials) if args.routes is not None else []
    rate = WALKWAY_RATE if args.rate is None else args.rate
    summary = write_foxglove_walkway(trials, out, routes=routes, rate=rate,
                                     source=str(log.meta.source))
    counts = ", ".join(f"{n} on {t}" for t, n in summary.messages.items())
    print(f"wrote {out} (Foxglove): {len(trials)} trial{'' if len(trials) == 1 else 's'}, "
          f"{counts}; time base {rate:g} samples/s, from {args.input} {source}")
    return 0


def _choices(args, log, source: str, out: Path) -> int:
    from modfit.formats.foxglove_choices import CHOICE_RATE, write_foxglove_choices

    predictions = None
    if args.fits is not None:
        from modfit.cli.predict import read_fits
        from modfit.predict import predict

        fits, task = read_fits(args.fits)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            predictions = predict(log, fits, model=args.model, source=args.fits, task=task)
        for w in caught:
            print(f"warning: {w.message}", file=sys.stderr)
    rate = CHOICE_RATE if args.rate is None else args.rate
    counts = write_foxglove_choices(log, out, predictions=predictions, rate=rate)
    n = sum(counts.values())
    print(f"wrote {out} (Foxglove): {n} trials on {len(counts)} topic"
          f"{'' if len(counts) == 1 else 's'} (/choices/SUBJECT)"
          + (", with fitted probabilities" if predictions is not None else "")
          + f"; time base {rate:g} trials/s, from {args.input} {source}")
    return 0
