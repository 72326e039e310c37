"""Write ``docs/cli.md`` from the parsers themselves: ``python -m modfit.cli.reference_doc``."""

from __future__ import annotations

import argparse
import sys

from modfit.cli.main import build_parser

HEADER = """# Command line

`modfit COMMAND --help` prints the same text. This page is generated from the
parsers (`python -m modfit.cli.reference_doc > docs/cli.md`); a test checks it
is up to date.

Conventions: outputs are written atomically and never replace an existing file
unless `--force`; errors name the file, row or argument and what was expected,
and exit with status 2.
"""


def render() -> str:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    parts = [HEADER]
    for name, p in sub.choices.items():
        p.formatter_class = lambda prog: argparse.HelpFormatter(prog, width=88)
        help_text = p.format_help().replace("usage: modfit", "modfit", 1).rstrip()
        parts.append(f"## modfit {name}\n\n```\n{help_text}\n```\n")
    return "\n".join(parts)


if __name__ == "__main__":
    sys.stdout.write(render())
