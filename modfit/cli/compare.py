"""``modfit compare FITS_A.csv FITS_B.csv ...``: compare models fitted to the same subjects."""

from __future__ import annotations

from pathlib import Path

from modfit.errors import UserError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "compare",
        help="compare models: summed BIC, evidence, random-effects BMS",
        description="Compare models fitted to the same subjects (one FITS.csv per model): "
        "summed AIC, BIC and Laplace evidence, expected model frequencies, exceedance and "
        "protected exceedance probabilities (Rigoux et al. 2014).",
    )
    p.add_argument("fits", nargs="+",
                   help="FITS.csv files written by 'modfit fit' (a file may hold several models)")
    p.add_argument("--evidence", choices=("lme", "bic"), default="lme",
                   help="log evidence used by BMS (default: Laplace LME)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="write the table as CSV")
    p.add_argument("--force", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    import pandas as pd

    from modfit.cli.options import output_path
    from modfit.fitting.compare import compare
    from modfit.formats.atomic import atomic_write

    frames = []
    for path in args.fits:
        if not Path(path).exists():
            raise UserError(f"{path}: no such file")
        try:
            df = pd.read_csv(path)
        except Exception as exc:  # pandas raises several types for a bad CSV
            raise UserError(f"{path}: not a readable CSV ({exc})") from None
        missing = {"subject", "model", "loglik", "bic"} - set(df.columns)
        if missing:
            raise UserError(f"{path}: not a FITS.csv (missing {sorted(missing)})")
        if "condition" in df.columns and df["condition"].notna().any():
            df = df.assign(subject=df["subject"].astype(str) + "@" + df["condition"].astype(str))
        frames.extend(part for _, part in df.groupby("model", sort=False))
    if len(frames) < 2:
        raise UserError("the files hold only one model; compare needs at least two")
    try:
        table = compare(frames, evidence=args.evidence, seed=args.seed)
    except ValueError as exc:
        raise UserError(str(exc)) from exc
    with pd.option_context("display.width", 120, "display.max_columns", 20):
        print(table.to_string(float_format=lambda x: f"{x:.4g}"))
    if "bor" in table.attrs:
        print(f"Bayesian omnibus risk: {table.attrs['bor']:.4g}")
    if args.out:
        out = output_path(args.out, args.force, suffixes=(".csv",))
        with atomic_write(out) as f:
            table.to_csv(f)
        print(f"wrote {out}")
    return 0
