"""``modfit reproduce FIGURE``: rerun one of the chapter's simulation studies.

Figures: ``fig3_4``, ``fig5_7``, ``fig9_10`` (Rothkopf & Ballard 2013, sec. 6)
or a single figure number (``fig3`` .. ``fig10``, which runs its study);
``--all`` runs every study, each into its own subfolder of ``--out``.
Finished repetitions are kept in ``OUT/runs/``; rerunning the same command
resumes an interrupted run. ``docs/reproduce.md`` lists the settings.
"""

from __future__ import annotations

import time
from pathlib import Path

from modfit.errors import UserError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "reproduce",
        help="reproduce the chapter's figures (simulation studies of sec. 6)",
        description="Reproduce the figures of Rothkopf & Ballard (2013) sec. 6: PNGs, the "
        "CSV numbers behind them and findings.json. Interrupted runs resume.",
    )
    p.add_argument("figure", nargs="?", default=None,
                   help="fig3_4, fig5_7, fig9_10 (or fig3 .. fig10)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--quick", action="store_true", help="small runs (seconds, for tests)")
    p.add_argument("--all", action="store_true", help="every figure, one subfolder each")
    p.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from analyses.figures import STUDIES, canonical, get_figure

    if args.all and args.figure:
        raise UserError("give a FIGURE or --all, not both")
    if not args.all and not args.figure:
        raise UserError(f"give a FIGURE ({', '.join(STUDIES)}) or --all")
    names = list(STUDIES) if args.all else [canonical(args.figure)]
    out = Path(args.out)
    for name in names:
        target = out / name if args.all else out
        t0 = time.time()
        findings = get_figure(name)(
            target, quick=args.quick, seed=args.seed, progress=not args.no_progress
        )
        print(f"{name}: wrote {target} in {time.time() - t0:.1f} s")
        for key, value in findings.get("summary", {}).items():
            print(f"  {key}: {value}")
    return 0
