"""``modfit predict LOG --fits FITS.csv``: per-step action probabilities of a fitted model."""

from __future__ import annotations

from modfit.errors import UserError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "predict",
        help="per-step probabilities of the observed actions under fitted parameters",
        description="Replay a fitted model on a log and write, per step, the "
        "log-probability of the observed action(s) (for cross-validation and plots).",
    )
    p.add_argument("log", help="log file or folder")
    p.add_argument("--fits", required=True, help="FITS.csv from 'modfit fit'")
    p.add_argument("--model", default=None, help="model name (default: the one in FITS.csv)")
    p.add_argument("--format", default=None)
    p.add_argument("--out", required=True, help="PREDICTIONS.csv")
    p.add_argument("--force", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    import pandas as pd

    from modfit.cli.options import output_path
    from modfit.formats import read_log
    from modfit.formats.atomic import atomic_write
    from modfit.predict import predict

    out = output_path(args.out, args.force, suffixes=(".csv",))
    log = read_log(args.log, format=args.format)
    try:
        fits = pd.read_csv(args.fits)
    except FileNotFoundError:
        raise UserError(f"{args.fits}: no such file") from None
    table = predict(log, fits, model=args.model)
    with atomic_write(out) as f:
        table.to_csv(f, index=False)
    print(f"wrote {out}: {len(table)} steps; mean log-probability per step "
          f"{table['logp'].mean():.4f}")
    return 0
