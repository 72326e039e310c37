"""``modfit fit LOG``: fit a model to every subject of a behaviour log."""

from __future__ import annotations

import sys
import warnings

from modfit.cli.options import (
    add_bandit_csv_options,
    add_map_option,
    output_path,
    parse_assignments,
    read_input_log,
)
from modfit.errors import ModelSpecError, UserError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "fit",
        help="fit a model to a behaviour log",
        description="Fit a model to every subject (and condition) of a behaviour log: "
        "canonical CSV or MCAP, bimanual CSV, a plain bandit CSV (--columns), a "
        "walkway VR folder, or a foreign MCAP recording (or folder of them) with --map. "
        "Writes one row per subject and model, plus a JSON sidecar.",
    )
    p.add_argument("log", nargs="?", help="log file or folder")
    p.add_argument("--task", default=None, help="the log's task (checked; 'bandit' reads a "
                   "plain bandit CSV with --columns)")
    p.add_argument("--model", default=None,
                   help="model name, or several comma-separated (compared at the end); "
                   "see 'modfit fit --list-models'")
    p.add_argument("--list-models", action="store_true", help="list the models and exit")
    p.add_argument("--format", default=None, help="override format detection")
    add_bandit_csv_options(p)
    add_map_option(p, allow_truncated=True)
    p.add_argument("--free", default=None, help="comma-separated parameters to estimate")
    p.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                   help="hold a parameter at a value (repeatable)")
    p.add_argument("--prior", action="append", default=[], metavar="NAME=DIST",
                   help="prior for MAP, e.g. alpha='beta(2,2)' (repeatable; implies --method map)")
    p.add_argument("--method", choices=("mle", "map"), default=None)
    p.add_argument("--starts", type=int, default=5, help="optimiser starts per subject (5)")
    p.add_argument("--optimizer", choices=("auto", "scipy"), default="auto",
                   help="auto: the compiled L-BFGS where the model has a compiled likelihood "
                   "(MLE, MAP, EM), else scipy's L-BFGS-B; scipy: scipy's throughout")
    p.add_argument("--hierarchical", action="store_true",
                   help="empirical-Bayes EM with a Gaussian group prior")
    p.add_argument("--em-max-iter", type=int, default=None,
                   help="--hierarchical: EM iterations at most (default 100)")
    p.add_argument("--em-tol", type=float, default=None,
                   help="--hierarchical: stop when the summed log posterior changes by less "
                   "(default 0.001)")
    p.add_argument("--by-condition", action="store_true", default=None,
                   help="one fit per subject and condition")
    p.add_argument("--certify", action="store_true",
                   help="expert models: certify the weights with a convex program")
    p.add_argument("--sampler", choices=("nuts",), default=None,
                   help="full Bayesian inference with NUTS (needs modfit[bayes]); with "
                   "--hierarchical the non-centred group model, --prior then on the group")
    p.add_argument("--chains", type=int, default=4, help="NUTS chains (4)")
    p.add_argument("--draws", type=int, default=1000, help="NUTS draws kept per chain (1000)")
    p.add_argument("--tune", type=int, default=1000, help="NUTS adaptation draws per chain "
                   "(1000)")
    p.add_argument("--no-pointwise", action="store_true",
                   help="NUTS: leave the per-observation log-likelihood out of the .nc (a much "
                   "smaller file; no PSIS-LOO in 'modfit compare')")
    p.add_argument("--workers", type=int, default=1,
                   help="fit subjects in this many processes (results do not depend on it)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="FITS.csv (required unless --list-models)")
    p.add_argument("--plots", metavar="DIR", default=None,
                   help="also write the first figures to look at into DIR: estimates with "
                   "intervals, their distribution, the fit's probability of each step; for "
                   "NUTS trace and rank plots (one folder per model with several)")
    p.add_argument("--force", action="store_true", help="replace an existing --out")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar, and no notice while kernels compile")
    p.set_defaults(func=run)


def _read(args):
    if args.map is not None:
        log = read_input_log(args.log, fmt=args.format, columns=args.columns, arms=args.arms,
                             map_path=args.map, allow_truncated=args.allow_truncated)
        if args.task and args.task != log.meta.task:
            raise UserError(f"--task {args.task}: {args.log} holds a {log.meta.task!r} log")
        return log
    if args.allow_truncated:
        raise UserError("--allow-truncated is for a recording read with --map")
    if args.task == "bandit" and (args.columns or args.arms or args.format == "bandit-csv"):
        return read_input_log(args.log, fmt="bandit-csv", columns=args.columns, arms=args.arms)
    if args.columns or args.arms:
        raise UserError("--columns and --arms are for a plain bandit CSV: add --task bandit")
    log = read_input_log(args.log, fmt=args.format)
    if args.task and args.task != log.meta.task:
        raise UserError(f"--task {args.task}: {args.log} holds a {log.meta.task!r} log")
    return log


def _plots(results, log, folder) -> None:
    from pathlib import Path

    from modfit.fitting.plots import fit_plots

    for r in results:
        where = Path(folder) if len(results) == 1 else Path(folder) / r.model
        written = fit_plots(r, log, where)
        print(f"wrote {len(written)} figure(s) to {where}: "
              + ", ".join(p.name for p in written))


def _warning_lines(caught) -> list[str]:
    """Each distinct warning once, with where it came from (a bare numpy ``invalid value``
    says nothing of its source): ``warning: MESSAGE [Category, file.py:line]``."""
    from pathlib import Path

    seen: dict[str, str] = {}
    for w in caught:
        msg = str(w.message)
        if msg not in seen:
            seen[msg] = (f"warning: {msg} [{w.category.__name__}, "
                         f"{Path(str(w.filename)).name}:{w.lineno}]")
    return [seen[m] for m in sorted(seen)]


def _list_parameters(args) -> int:
    """The parameters of each ``--model``: bounds, default, free or held, meaning."""
    from modfit.models.registry import get_model

    meta = _read(args).meta if args.log else None
    for name in [m.strip() for m in args.model.split(",") if m.strip()]:
        m = get_model(name)
        try:
            params = m.parameters_for(meta)
            free = set(m.default_free_for(meta))
        except (AttributeError, TypeError, ModelSpecError):
            raise UserError(f"model {name!r}: its parameters depend on the log's modules; "
                            f"give a log: modfit fit LOG --list-models --model {name}") from None
        print(f"{name}: {m.description}")
        print(f"  {'parameter':16s} {'bounds':>22s} {'default':>9s}  {'fitted':8s} "
              f"{'prior':20s} meaning")
        for p in params:
            bounds = f"[{p.lower:g}, {p.upper:g}]"
            fitted = "free" if p.name in free else "held"
            prior = "-" if p.prior is None else str(p.prior).replace(" ", "")
            print(f"  {p.name:16s} {bounds:>22s} {p.default:>9g}  {fitted:8s} {prior:20s} "
                  f"{p.description}")
        print()
    print("free: estimated by default; held: at its default unless --free names it "
          "(--fix NAME=VALUE holds any); prior: the model's, used by MAP and per-subject NUTS "
          "unless --prior replaces it. tau is a temperature (higher: more random), not an "
          "inverse temperature; docs/model.md maps the names to hBayesDM's and mfit's.")
    return 0


DEFAULT_MODELS = {
    "bimanual": "bimanual-decomposed",
    "bandit": "bandit",
    "walkway-vr": "walkway-walker",
}
"""The model fitted without ``--model``. For walkway VR recordings it is the walker that
predicts held-out routes best (docs/walkway-routes.md)."""


def default_model(task: str) -> str:
    return DEFAULT_MODELS.get(task, "modular")


def run(args) -> int:
    from modfit.fit import fit
    from modfit.models.registry import get_model, model_names

    if args.list_models:
        if args.model:
            return _list_parameters(args)
        defaults: dict[str, list[str]] = {}
        for task, name in DEFAULT_MODELS.items():
            defaults.setdefault(name, []).append(task)
        for name in model_names():
            m = get_model(name)
            mark = (f" [default for {', '.join(defaults[name])} logs]" if name in defaults
                    else "")
            print(f"{name:22s} {m.description}{mark}")
        print("\nEach model's parameters: modfit fit --list-models --model NAME (the walkway "
              "experts' depend on the log: modfit fit LOG --list-models --model NAME)")
        return 0
    if args.log is None or args.out is None:
        missing = [n for n, v in (("LOG", args.log), ("--out", args.out)) if v is None]
        raise UserError(f"{' and '.join(missing)} required (or --list-models)")
    out = output_path(args.out, args.force, suffixes=(".csv",))
    if args.workers < 1:
        raise UserError(f"--workers {args.workers}: expected at least 1")
    if args.starts < 1:
        raise UserError(f"--starts {args.starts}: expected at least 1")
    sampling = _sampler_options(args)
    _check_pointwise(args)
    em = {}
    for name, value in (("em_max_iter", args.em_max_iter), ("em_tol", args.em_tol)):
        if value is None:
            continue
        flag = "--" + name.replace("_", "-")
        if not args.hierarchical or args.sampler:
            raise UserError(f"{flag} is for the EM of --hierarchical (without --sampler)")
        if not value > 0:
            raise UserError(f"{flag} {value}: expected a positive number")
        em[name] = value
    log = _read(args)
    models = [m.strip() for m in (args.model or default_model(log.meta.task)).split(",")]
    free = [f.strip() for f in args.free.split(",") if f.strip()] if args.free else None
    fixed = parse_assignments(args.fix, "--fix")
    priors = parse_assignments(args.prior, "--prior", numeric=False)
    method = args.method or ("map" if priors else "mle")
    results = []
    for model in models:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                result = fit(
                    log, model, free=free, fixed=fixed, priors=priors or None, method=method,
                    starts=args.starts, hierarchical=args.hierarchical, seed=args.seed,
                    by_condition=args.by_condition, progress=not args.no_progress,
                    workers=args.workers, optimizer=args.optimizer, **sampling, **em,
                )
            except ModelSpecError as exc:
                raise UserError(str(exc)) from exc
        if args.certify:
            from modfit.checks.expert_certify import certify_result

            certify_result(result, log, get_model(model))
        print(result.summary())
        for w in _warning_lines(caught):
            print(w, file=sys.stderr)
        if result.failed_:
            print(f"{len(result.failed_)} fit(s) failed:", file=sys.stderr)
            for subject, why in result.failed_.items():
                print(f"  {subject}: {why}", file=sys.stderr)
        if args.no_pointwise and hasattr(result, "posterior_"):
            result.settings_["pointwise"] = False
        results.append(result)
    if len(results) == 1:
        results[0].to_csv(out)
    else:
        _write_posteriors(results, out)
        write_many(results, out)
        from modfit.fitting.compare import compare

        table = compare(results, seed=args.seed)
        print(table.to_string(float_format=lambda x: f"{x:.4g}"))
    if args.plots:
        _plots(results, log, args.plots)
    posteriors = [str(r.settings_["posterior_file"]) for r in results
                  if "posterior_file" in r.settings_]
    print(f"wrote {out} and {out}.json" + "".join(f" and {p}" for p in posteriors))
    return 0


def _sampler_options(args) -> dict:
    """The ``fit(...)`` arguments of ``--sampler``; clear errors for what NUTS cannot use."""
    if args.sampler is None:
        return {}
    from modfit.fitting.nuts import check_sampler_settings

    check_sampler_settings(args.chains, args.draws, args.tune)
    if args.method == "mle":
        raise UserError("--sampler nuts samples a posterior; drop --method mle")
    if args.workers > 1:
        raise UserError("--sampler nuts runs its chains in parallel threads; drop --workers")
    try:
        import arviz  # noqa: F401
        import nutpie  # noqa: F401
    except ImportError as exc:
        raise UserError(f"--sampler nuts needs modfit[bayes] (nutpie, arviz): {exc}") from None
    return {"sampler": args.sampler, "chains": args.chains, "draws": args.draws,
            "tune": args.tune}


def _check_pointwise(args) -> None:
    if args.no_pointwise and args.sampler is None:
        raise UserError("--no-pointwise is for --sampler nuts (the posterior file)")


def _write_posteriors(results, out) -> None:
    """Several NUTS fits in one run: one ``<out>.<model>.nc`` per model."""
    from pathlib import Path

    from modfit.fitting.posterior import write_netcdf

    for r in results:
        if hasattr(r, "posterior_"):
            path = Path(out).with_suffix(f".{r.model}.nc")
            write_netcdf(r.posterior_, path, pointwise=bool(r.settings_.get("pointwise", True)))
            r.settings_["posterior_file"] = path.name


def write_many(results, out) -> None:
    """Several models' fits in one FITS.csv (one row per subject and model) + sidecar."""
    import json

    import pandas as pd

    from modfit.formats.atomic import atomic_write

    table = pd.concat([r.subjects_ for r in results], ignore_index=True)
    with atomic_write(out) as f:
        table.to_csv(f, index=False)
    sidecar = {"models": [{"model": r.model, "settings": r.settings_} for r in results]}
    with atomic_write(f"{out}.json") as f:
        json.dump(sidecar, f, indent=2, default=str)
