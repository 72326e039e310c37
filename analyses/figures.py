"""Registry of the chapter's reproducible figures: name -> function.

Every function has the signature ``make(out_dir, quick=False, seed=0,
progress=True) -> dict`` and writes PNG(s), the CSV numbers behind them and
``findings.json`` into ``out_dir``; it returns the findings. Figures that
come from one study share one function (``fig3`` and ``fig4`` both run
:func:`analyses.chapter_fig3_4.make`).
"""

from __future__ import annotations

import argparse
import importlib
import time
from collections.abc import Callable

from modfit.errors import UserError

#: Figure name -> (module, function name). Imported on first use.
_FIGURES: dict[str, tuple[str, str]] = {
    "fig3_4": ("analyses.chapter_fig3_4", "make"),
    "fig5_7": ("analyses.chapter_fig5_7", "make"),
    "fig9_10": ("analyses.chapter_fig9_10", "make"),
}
#: Single figure numbers -> the study that makes them.
ALIASES: dict[str, str] = {
    "fig3": "fig3_4",
    "fig4": "fig3_4",
    "fig5": "fig5_7",
    "fig6": "fig5_7",
    "fig7": "fig5_7",
    "fig9": "fig9_10",
    "fig10": "fig9_10",
}
#: Every name :func:`get_figure` accepts.
FIGURES: tuple[str, ...] = tuple(_FIGURES) + tuple(ALIASES)
#: One name per study, in order (what ``--all`` runs).
STUDIES: tuple[str, ...] = tuple(_FIGURES)


def canonical(name: str) -> str:
    """The study name of a figure name (``"fig4"`` -> ``"fig3_4"``)."""
    key = name.strip().lower()
    key = ALIASES.get(key, key)
    if key not in _FIGURES:
        raise UserError(f"unknown figure {name!r}; figures: {', '.join(FIGURES)}")
    return key


def get_figure(name: str) -> Callable[..., dict]:
    """The function that makes figure ``name``.

    Raises
    ------
    modfit.errors.UserError
        For an unknown name; the message lists the names that exist.
    """
    module_name, func = _FIGURES[canonical(name)]
    return getattr(importlib.import_module(module_name), func)


def script_main(name: str, argv: list[str] | None = None) -> int:
    """Command line of one figure script (``python -m analyses.chapter_figX``)."""
    parser = argparse.ArgumentParser(
        prog=f"python -m {_FIGURES[name][0]}",
        description=f"Reproduce the chapter's {name} (Rothkopf & Ballard 2013, sec. 6).",
    )
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--quick", action="store_true", help="small runs (seconds)")
    parser.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    t0 = time.time()
    findings = get_figure(name)(
        args.out, quick=args.quick, seed=args.seed, progress=not args.no_progress
    )
    print(f"{name}: wrote {args.out} in {time.time() - t0:.1f} s")
    for key, value in findings.get("summary", {}).items():
        print(f"  {key}: {value}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m analyses.figures FIGURE|--all --out OUT``: what ``modfit reproduce`` runs."""
    import sys

    parser = argparse.ArgumentParser(
        prog="python -m analyses.figures",
        description="Reproduce the figures of Rothkopf & Ballard (2013) sec. 6.",
    )
    parser.add_argument("figure", nargs="?", default=None,
                        help="fig3_4, fig5_7, fig9_10 (or fig3 .. fig10)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--quick", action="store_true", help="small runs (seconds)")
    parser.add_argument("--all", action="store_true", help="every figure, one subfolder each")
    parser.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    try:
        if args.all and args.figure:
            raise UserError("give a FIGURE or --all, not both")
        if not args.all and not args.figure:
            raise UserError(f"give a FIGURE ({', '.join(STUDIES)}) or --all")
        names = list(STUDIES) if args.all else [canonical(args.figure)]
    except UserError as exc:
        print(f"modfit reproduce: error: {exc}", file=sys.stderr)
        return 2
    from pathlib import Path

    out = Path(args.out)
    for name in names:
        target = out / name if args.all else out
        t0 = time.time()
        findings = get_figure(name)(
            target, quick=args.quick, seed=args.seed, progress=not args.no_progress
        )
        print(f"{name}: wrote {target} in {time.time() - t0:.1f} s", flush=True)
        for key, value in findings.get("summary", {}).items():
            print(f"  {key}: {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
