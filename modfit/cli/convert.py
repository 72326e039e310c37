"""``modfit convert IN OUT``: read a behaviour log in any format, write canonical CSV or MCAP."""

from __future__ import annotations

import argparse
from pathlib import Path

from modfit.cli.convert_foxglove import add_foxglove_options
from modfit.cli.options import add_bandit_csv_options, add_map_option
from modfit.errors import UserError

#: The names of ``modfit.formats.detect.READ_FORMATS``, repeated here so that
#: building the parser does not import the readers (and pandas); a test keeps
#: the two equal.
READ_FORMAT_NAMES = ("bandit-csv", "bimanual-csv", "csv", "mcap", "walkway-vr")


def register(subparsers) -> None:
    """Add the ``convert`` sub-command."""
    p = subparsers.add_parser(
        "convert",
        help="convert a behaviour log to canonical CSV or MCAP",
        description=(
            "Read a behaviour log (canonical CSV or MCAP, bimanual CSV, a plain bandit CSV "
            "with --from bandit-csv, a folder of walkway VR files, a foreign MCAP recording "
            "with --map) and write it as canonical "
            "CSV or MCAP, chosen by OUT's extension (.csv, .mcap); or, with --foxglove, "
            "as messages Foxglove shows (docs/foxglove.md). The output is written atomically."
        ),
    )
    p.add_argument("input", metavar="IN", help="input file or folder")
    p.add_argument("output", metavar="OUT",
                   help="output file (.csv or .mcap; with --foxglove: .mcap)")
    p.add_argument(
        "--from",
        dest="from_format",
        choices=READ_FORMAT_NAMES,
        default=None,
        help="input format (default: detected from the content)",
    )
    p.add_argument("--force", action="store_true", help="overwrite OUT if it exists")
    add_bandit_csv_options(p)
    add_map_option(p)
    p.add_argument(
        "--allow-truncated", action="store_true",
        help="MCAP input that ends early (cut off before its footer): keep the steps of its "
        "complete chunks (with --map: the messages before the cut), with a note; a corrupted "
        "file of full length is still refused",
    )
    add_foxglove_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Convert ``args.input`` to ``args.output``; return the exit code."""
    from modfit.cli.convert_foxglove import check_foxglove_options, run_foxglove
    from modfit.formats.detect import format_for_path, write_log

    if check_foxglove_options(args):
        return run_foxglove(args, read_input)
    out = Path(args.output)
    out_format = format_for_path(out)
    if out.is_dir():
        raise UserError(f"{out} is a folder; expected a file name ending in .csv or .mcap")
    if out.exists() and not args.force:
        raise UserError(f"{out} exists; pass --force to overwrite it")
    if not out.parent.exists():
        raise UserError(f"{out.parent} does not exist")
    log, source = read_input(args)
    write_log(log, out, format=out_format)
    n_sub = len(log.subjects)
    print(
        f"wrote {out} ({out_format}): {len(log)} steps, {n_sub} subject"
        f"{'' if n_sub == 1 else 's'}, from {args.input} {source}"
    )
    return 0


def read_input(args: argparse.Namespace):
    """The log ``args.input`` and how it was read (for the report line)."""
    from modfit.cli.options import read_input_log
    from modfit.formats.detect import detect_format

    if args.map is not None:
        log = read_input_log(args.input, fmt=args.from_format, columns=args.columns,
                             arms=args.arms, map_path=args.map,
                             allow_truncated=args.allow_truncated)
        source = f"through the map {args.map}"
    else:
        bandit = args.columns is not None or args.arms is not None
        in_format = args.from_format or ("bandit-csv" if bandit else detect_format(args.input))
        if args.allow_truncated and in_format != "mcap":
            raise UserError(f"--allow-truncated is for MCAP input; {args.input} is {in_format}")
        options = {"allow_truncated": True} if args.allow_truncated else {}
        log = read_input_log(args.input, fmt=in_format, columns=args.columns, arms=args.arms,
                             **options)
        source = f"({in_format})"
    return log, source
