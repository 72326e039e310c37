"""``modfit reproduce FIGURE``: rerun one of the chapter's simulation studies.

Figures: ``fig3_4``, ``fig5_7``, ``fig9_10`` (Rothkopf & Ballard 2013, sec. 6)
or a single figure number (``fig3`` .. ``fig10``, which runs its study);
``--all`` runs every study, each into its own subfolder of ``--out``.
Finished repetitions are kept in ``OUT/runs/``; rerunning the same command
resumes an interrupted run. ``docs/reproduce.md`` lists the settings.

The studies (``sims/``) and figure scripts (``analyses/``) are folders of the
repository, not part of the installed package: this command runs
``python -m analyses.figures`` in the clone it is called from (the current
folder or one above it), and says so when there is none.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from modfit.errors import UserError

#: Files that mark a modfit clone's root.
CLONE_MARKERS = ("analyses/figures.py", "sims/common.py", "pyproject.toml")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "reproduce",
        help="reproduce the chapter's figures (simulation studies of sec. 6)",
        description="Reproduce the figures of Rothkopf & Ballard (2013) sec. 6: PNGs, the "
        "CSV numbers behind them and findings.json. Interrupted runs resume. Run it "
        "inside a clone of the modfit repository (the studies are not installed).",
    )
    p.add_argument("figure", nargs="?", default=None,
                   help="fig3_4, fig5_7, fig9_10 (or fig3 .. fig10)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--quick", action="store_true", help="small runs (seconds, for tests)")
    p.add_argument("--all", action="store_true", help="every figure, one subfolder each")
    p.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def find_clone(start: Path) -> Path | None:
    """The modfit clone holding ``start`` (its root folder), or ``None``."""
    start = start.resolve()
    for folder in (start, *start.parents):
        if all((folder / marker).is_file() for marker in CLONE_MARKERS):
            return folder
    return None


def run(args: argparse.Namespace) -> int:
    clone = find_clone(Path.cwd())
    if clone is None:
        raise UserError(
            f"{Path.cwd()} is not inside a clone of the modfit repository: the chapter's "
            "studies (sims/) and figure scripts (analyses/) are not installed with modfit; "
            "clone the repository and run 'modfit reproduce' inside it"
        )
    argv = [sys.executable, "-m", "analyses.figures", "--out", str(Path(args.out).resolve()),
            "--seed", str(args.seed)]
    argv += [args.figure] if args.figure else []
    argv += ["--all"] if args.all else []
    argv += ["--quick"] if args.quick else []
    argv += ["--no-progress"] if args.no_progress else []
    return subprocess.run(argv, cwd=clone).returncode
