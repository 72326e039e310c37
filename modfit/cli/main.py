"""The ``modfit`` command: one sub-command per file in this folder.

Each sub-command module exposes ``register(subparsers)``, which adds its parser
and sets ``func`` (called with the parsed arguments, returning an exit code).
Errors a user can fix (``modfit.errors.UserError``) are printed as one line,
without a traceback, and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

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
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f"modfit.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"modfit.cli.{name}":
                continue
            raise
        module.register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        from modfit import __version__

        print(f"modfit {__version__}")
        return 0
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"modfit {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"modfit {args.command}: interrupted; finished work is kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
