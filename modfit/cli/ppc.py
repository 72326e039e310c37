"""``modfit predict LOG --fits FITS.nc --posterior-predictive --out PPC.nc [--plot PPC.png]``.

The posterior predictive check of a NUTS fit (:mod:`modfit.ppc`): a new netCDF with the
fit's groups, ``posterior_predictive`` and the observed choices, and optionally the
choice-rate figure (:mod:`modfit.ppc_plot`). The input is never replaced.
"""

from __future__ import annotations

from pathlib import Path

from modfit.errors import UserError

PPC_OPTIONS = ("draws", "seed", "plot")


def add_ppc_options(p) -> None:
    """The posterior predictive options of ``modfit predict``."""
    g = p.add_argument_group(
        "posterior predictive check",
        description="modfit predict LOG --fits FITS.nc --posterior-predictive --out PPC.nc "
        "[--draws N] [--seed S] [--plot PPC.png]. FITS.nc: the posterior of 'modfit fit "
        "--sampler nuts' on LOG. For N posterior draws (N // chains of each chain, the same "
        "draw numbers in every chain, chosen at random with the seed), each subject's "
        "observed history is replayed with the draw's parameters: each step's probability "
        "of every option (the one-step-ahead predictive, what the likelihood scores) and "
        "one choice drawn from it. PPC.nc: FITS.nc's groups, posterior_predictive (y: the "
        "simulated choices, dims chain, draw, obs; p_choice: the probabilities, with dim "
        "option) and observed_data y (the observed choices). Models that give no "
        "probability of every option (the walkway walkers and experts) are refused.",
    )
    g.add_argument("--posterior-predictive", action="store_true",
                   help="posterior predictive check of a NUTS fit (--fits FITS.nc)")
    g.add_argument("--draws", type=int, default=None,
                   help="posterior draws to use (default 200, or all when fewer)")
    g.add_argument("--seed", type=int, default=None,
                   help="seeds the draws chosen and the simulated choices (default 0)")
    g.add_argument("--plot", metavar="PPC.png", default=None,
                   help="also write the choice-rate figure: moving average of each option's "
                   "choice rate, data against the predictive mean and 90%% band, for the "
                   "group and the first 16 subjects")


def refuse_ppc_options(args) -> None:
    """Without ``--posterior-predictive``, its options are refused by name."""
    given = [f"--{n}" for n in PPC_OPTIONS if getattr(args, n, None) is not None]
    if given:
        raise UserError(f"{', '.join(given)}: for a posterior predictive check "
                        "(--posterior-predictive --fits FITS.nc)")


def _same_file(a: Path, b: Path) -> bool:
    return a.resolve() == b.resolve()


def run_ppc(args) -> int:
    """Write PPC.nc (and the figure) and print what was written."""
    from modfit.cli.options import output_path, read_input_log
    from modfit.ppc import (
        DEFAULT_DRAWS,
        held_values,
        posterior_predictive,
        read_posterior,
        write_ppc,
    )

    if args.queries is not None:
        raise UserError("--queries predicts walkway routes; drop it for "
                        "--posterior-predictive")
    fits = Path(args.fits)
    if _same_file(Path(args.out), fits):
        raise UserError(f"--out {args.out} is the input --fits: write the check to a new file")
    out = output_path(args.out, args.force, suffixes=(".nc",))
    plot = None
    if args.plot is not None:
        plot = output_path(args.plot, args.force, suffixes=(".png",))
    idata = read_posterior(fits)
    if args.allow_truncated and args.map is None:
        raise UserError("--allow-truncated is for a recording read with --map")
    cut = {"allow_truncated": True} if args.allow_truncated else {}
    log = read_input_log(args.log, fmt=args.format, columns=args.columns, arms=args.arms,
                         map_path=args.map, **cut)
    post = idata.posterior
    available = post.sizes["chain"] * post.sizes["draw"]
    draws = min(DEFAULT_DRAWS, available) if args.draws is None else args.draws
    seed = 0 if args.seed is None else args.seed
    result = posterior_predictive(log, idata, draws=draws, seed=seed, model=args.model,
                                  held=held_values(fits), source=f"--fits {args.fits}")
    write_ppc(result, out)
    pp = result.posterior_predictive
    n_subjects = len(set(pp["obs_subject"].values.tolist()))
    print(f"wrote {out}: posterior predictive of {pp.sizes['obs']} steps of {n_subjects} "
          f"subject(s), {pp.attrs['modfit_draws']} ({pp.sizes['chain'] * pp.sizes['draw']} "
          f"in all), seed {seed}")
    if plot is not None:
        from modfit.ppc_plot import plot_choice_rates

        plot_choice_rates(result, plot)
        print(f"wrote {plot}")
    return 0
