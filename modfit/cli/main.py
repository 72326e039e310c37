"""The ``modfit`` command: one sub-command per file in this folder.

Each sub-command module exposes ``register(subparsers)``, which adds its parser
and sets ``func`` (called with the parsed arguments, returning an exit code).
Errors a user can fix (``modfit.errors.UserError``) are printed as one line,
without a traceback, and exit with status 2. Any other exception is an internal
error of modfit, also printed as one line (status 1) that names the input files
it was working on without blaming them; ``--debug`` (before or after the
sub-command) shows the traceback instead.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
import traceback

from modfit.errors import UserError

SUBCOMMANDS = (
    "simulate",
    "convert",
    "fit",
    "compare",
    "predict",
    "recover",
    "decompose",
    "reproduce",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="modfit",
        description="Simulate, fit and check modular reinforcement-learning models of behaviour.",
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    parser.add_argument("--debug", action="store_true", help=DEBUG_HELP)
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f"modfit.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"modfit.cli.{name}":
                continue
            raise
        module.register(subparsers)
    for sub in subparsers.choices.values():
        # SUPPRESS: an absent flag after the sub-command keeps the one given before it
        sub.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                         help=DEBUG_HELP)
    return parser


DEBUG_HELP = "on an error, show the full traceback"
#: Attributes of the parsed arguments that name input files, in the order named in errors.
INPUT_ARGUMENTS = ("log", "input", "fits")


def _inputs(args: argparse.Namespace) -> str:
    names: list[str] = []
    for attr in INPUT_ARGUMENTS:
        value = getattr(args, attr, None)
        if isinstance(value, str):
            names.append(value)
        elif isinstance(value, list):
            names.extend(str(v) for v in value)
    return ", ".join(names)


def _unexpected(args: argparse.Namespace, exc: BaseException) -> str:
    """One line for an exception modfit did not expect: an internal error, what it was
    working on, the exception, a hint.

    Input modfit can check is refused with a :class:`~modfit.errors.UserError`, so
    anything else is modfit's own failure (a bug, numba, the system), not the input's.
    """
    where = _inputs(args)
    text = " ".join(str(exc).split()) or "(no message)"
    return (
        f"modfit {args.command}: error: internal error of modfit"
        f"{' while working on ' + where if where else ''}: {type(exc).__name__}: {text[:300]} "
        "(modfit's own error, not a problem found in the input; rerun with --debug for the "
        "traceback and please report it)"
    )


#: Sub-commands that run numba kernels in this process, whose first run compiles them
#: (``reproduce`` runs its analyses in a child process, which this could not hear).
COMPILING = frozenset({"simulate", "fit", "predict", "recover"})


def _compile_notice(args: argparse.Namespace) -> contextlib.AbstractContextManager:
    """The notice of :mod:`modfit.cli.compile_notice` (on stderr, a terminal or a log file),
    unless --no-progress."""
    if args.command not in COMPILING or getattr(args, "no_progress", False):
        return contextlib.nullcontext()
    from modfit.cli.compile_notice import compile_notice  # imports numba

    return compile_notice(args.command)


LOG_PROGRESS_SECONDS = "30"
"""Outside a terminal (a log file, a pipe) a progress bar writes a line at most this often."""


def main(argv: list[str] | None = None) -> int:
    if not sys.stderr.isatty():  # tqdm reads its defaults from TQDM_* variables
        os.environ.setdefault("TQDM_MININTERVAL", LOG_PROGRESS_SECONDS)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        from modfit import __version__

        print(f"modfit {__version__}")
        return 0
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    debug = bool(getattr(args, "debug", False))
    try:
        with _compile_notice(args):
            return int(args.func(args) or 0)
    except UserError as exc:
        if debug:
            traceback.print_exc()
        print(f"modfit {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"modfit {args.command}: interrupted; finished work is kept", file=sys.stderr)
        return 130
    except Exception as exc:
        if debug:
            raise
        print(_unexpected(args, exc), file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
