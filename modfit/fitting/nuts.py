"""NUTS sampling of a model's posterior with nutpie, driven by modfit's log density.

nutpie (a Rust implementation of the No-U-Turn sampler, used by PyMC) takes a
Python function returning ``(log density, gradient)``; the densities of
:mod:`modfit.fitting.log_density` give both in one pass from the model's exact
``loglik_grad``. Chains run on threads, in parallel where the likelihood
kernels release the interpreter lock (numba ``nogil=True``).

The result is an ArviZ ``InferenceData``: ``posterior`` (each free parameter
on the natural scale, dims ``subject``; hierarchical fits add ``mu_z``,
``sd_z`` and ``group_median`` with dim ``parameter``), ``sample_stats``,
``log_likelihood`` (one value per observation when the model gives them)
and ``observed_data``.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from modfit.errors import UserError

__all__ = ["check_sampler_settings", "run_nuts", "add_log_likelihood", "sample_posterior"]

Pointwise = Callable[[np.ndarray, Any], np.ndarray]


def check_sampler_settings(chains: int, draws: int, tune: int) -> None:
    """Clear one-line errors for settings NUTS cannot run with."""
    for name, value, least in (("chains", chains, 1), ("draws", draws, 1), ("tune", tune, 0)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise UserError(f"--{name} {value!r}: expected a whole number")
        if value < least:
            raise UserError(f"--{name} {value}: expected at least {least}")
    if chains * draws < 4:
        raise UserError(f"--chains {chains} x --draws {draws}: too few draws for diagnostics")


def _variables(density) -> tuple[list[str], list[tuple[int, ...]], dict[str, tuple[str, ...]]]:
    names: list[str] = list(density.view.free)
    shapes: list[tuple[int, ...]] = [(density.n_subjects,)] * len(names)
    dims: dict[str, tuple[str, ...]] = {n: ("subject",) for n in names}
    if hasattr(density, "mu_priors"):
        for g in ("mu_z", "sd_z", "group_median"):
            names.append(g)
            shapes.append((density.k,))
            dims[g] = ("parameter",)
    return names, shapes, dims


class LogProgress:
    """Progress lines of a NUTS run outside a terminal: time and gradient evaluations so far.

    nutpie reports draws only to a terminal or a notebook; what modfit can see from
    outside the sampler is its own log density's calls (one per gradient evaluation,
    over every chain).
    """

    def __init__(self, chains: int, tune: int, draws: int, every: float | None = None,
                 stream=None):
        self.every = float(os.environ.get("TQDM_MININTERVAL", "30")) if every is None else every
        self.stream = stream
        self.what = f"{chains} chain{'s' if chains != 1 else ''} x ({tune} tuning + {draws} draws)"
        self.calls = 0
        self.t0 = time.monotonic()
        self.last = self.t0

    def tick(self) -> None:
        self.calls += 1
        now = time.monotonic()
        if now - self.last >= self.every:
            self.last = now
            print(f"NUTS: {now - self.t0:.0f} s, {self.calls:,} gradient evaluations so far "
                  f"({self.what})", file=self.stream or sys.stderr, flush=True)


def run_nuts(
    density,
    *,
    chains: int = 4,
    draws: int = 1000,
    tune: int = 1000,
    seed: int | None = 0,
    cores: int | None = None,
    progress: bool = True,
    target_accept: float = 0.8,
    maxdepth: int = 10,
):
    """Sample ``density`` with nutpie's NUTS.

    Parameters
    ----------
    density : SubjectsDensity or HierarchicalDensity
        Has ``n_dim``, ``logp_grad(u)``, ``expand(u)``, ``initial_point(rng)``.
    chains, draws, tune : int
        Chains, kept draws per chain, and adaptation draws per chain.
    seed : int, optional
        Seeds the sampler and the chains' initial points.
    cores : int, optional
        Chains run at once (default: ``min(chains, os.cpu_count())``).
    progress : bool
        nutpie's progress display, one line per chain, in a terminal; outside one
        (a log file, a pipe), where that display shows nothing, a line on stderr at
        most every ``TQDM_MININTERVAL`` seconds (default 30) with the time so far and
        the gradient evaluations made (:class:`LogProgress`).
    target_accept, maxdepth
        NUTS step-size target and tree-depth limit (nutpie's and Stan's
        defaults, 0.8 and 10).

    Returns
    -------
    arviz.InferenceData
        ``posterior`` and ``sample_stats`` (no warm-up draws).
    """
    import nutpie
    from nutpie.compiled_pyfunc import from_pyfunc

    check_sampler_settings(chains, draws, tune)
    names, shapes, dims = _variables(density)
    n_dim = density.n_dim
    log = LogProgress(chains, tune, draws) if progress and not sys.stderr.isatty() else None
    if log is not None:
        progress = False  # nutpie's display is for terminals

    def make_logp_fn():
        def logp(u, **_):
            if log is not None:
                log.tick()
            try:
                v, g = density.logp_grad(np.asarray(u, dtype=float))
            except (FloatingPointError, ZeroDivisionError, OverflowError):
                return -math.inf, np.zeros(n_dim)
            if not math.isfinite(v):
                return -math.inf, np.zeros(n_dim)
            return float(v), np.ascontiguousarray(g, dtype=np.float64)

        return logp

    def make_expand_fn(seed1, seed2, chain):
        def expand(u, **_):
            return density.expand(np.asarray(u, dtype=float))

        return expand

    root = np.random.SeedSequence(seed)

    def initial_point(init_seed: int) -> np.ndarray:
        words = root.generate_state(2, dtype=np.uint32)
        rng = np.random.default_rng([int(init_seed) & 0xFFFFFFFF, *map(int, words)])
        return density.initial_point(rng)

    model = from_pyfunc(
        n_dim, make_logp_fn, make_expand_fn, [np.dtype("float64")] * len(names), shapes, names,
        coords={"subject": list(density.subjects), "parameter": list(density.view.free)},
        dims=dims, make_initial_point_fn=initial_point,
    )
    if cores is None:
        cores = max(1, min(chains, os.cpu_count() or 1))
    nut_seed = int(root.generate_state(1, dtype=np.uint32)[0])
    sampler = nutpie.sample(
        model, draws=draws, tune=tune, chains=chains, cores=cores, seed=nut_seed,
        progress_bar=progress, save_warmup=False, target_accept=target_accept,
        maxdepth=maxdepth, blocking=False,
    )
    # nutpie's blocking call answers Ctrl-C with the draws so far as if finished; here an
    # interrupt stays an interrupt, so no caller writes a partial posterior as a whole one
    try:
        idata = sampler.wait()
    except KeyboardInterrupt:
        sampler.cancel()
        raise
    got = idata.posterior.sizes.get("draw", 0) if "posterior" in idata.groups() else 0
    if got != draws or idata.posterior.sizes.get("chain", 0) != chains:
        raise RuntimeError(f"nutpie returned {got} draws of {draws} per chain; sampling stopped")
    return idata


def _draws_theta(idata, density) -> np.ndarray:
    """Full natural-scale vectors per (chain, draw, subject), shape ``(C, D, S, P)``."""
    post = idata.posterior
    C, D = post.sizes["chain"], post.sizes["draw"]
    theta = np.broadcast_to(density.view.base, (C, D, density.n_subjects, len(density.view.base)))
    theta = theta.copy()
    for j, name in zip(density.view.index, density.view.free, strict=True):
        theta[..., j] = post[name].transpose("chain", "draw", "subject").values
    return theta


def add_log_likelihood(idata, density, pointwise: Pointwise | None = None) -> None:
    """Add ``log_likelihood`` and ``observed_data`` groups to ``idata`` (in place).

    Parameters
    ----------
    idata : arviz.InferenceData
    density : SubjectsDensity or HierarchicalDensity
    pointwise : callable, optional
        ``pointwise(theta, data) -> (n_obs,)`` log-likelihood of each
        observation at the full natural-scale ``theta``. With it
        ``log_likelihood["y"]`` has dim ``obs`` (every subject's observations
        in turn, coordinate ``obs_subject``); without it one value per subject
        (leave-one-subject-out).
    """
    import xarray as xr

    theta = _draws_theta(idata, density)
    C, D, S, _ = theta.shape
    spec = density.view.spec
    chain = idata.posterior["chain"].values
    draw = idata.posterior["draw"].values
    n_obs = np.array([spec.n_obs(d) for d in density.data], dtype=np.int64)
    if pointwise is None:
        ll = np.empty((C, D, S))
        for s, data in enumerate(density.data):
            for c in range(C):
                for d in range(D):
                    ll[c, d, s] = spec.loglik(theta[c, d, s], data)
        y = xr.DataArray(ll, dims=("chain", "draw", "subject"),
                         coords={"chain": chain, "draw": draw, "subject": density.subjects})
    else:
        parts = []
        for s, data in enumerate(density.data):
            first = np.asarray(pointwise(theta[0, 0, s], data), dtype=float)
            block = np.empty((C, D, first.shape[0]))
            for c in range(C):
                for d in range(D):
                    block[c, d] = pointwise(theta[c, d, s], data)
            parts.append(block)
        ll = np.concatenate(parts, axis=2)
        labels = np.repeat(np.array(density.subjects, dtype=object), [p.shape[2] for p in parts])
        y = xr.DataArray(
            ll, dims=("chain", "draw", "obs"),
            coords={"chain": chain, "draw": draw, "obs": np.arange(ll.shape[2]),
                    "obs_subject": ("obs", labels.astype(str))},
        )
    idata.add_groups(
        log_likelihood=xr.Dataset({"y": y}),
        observed_data=xr.Dataset(
            {"n_obs": xr.DataArray(n_obs, dims=("subject",),
                                   coords={"subject": density.subjects})}
        ),
    )


def subject_loglik_at(theta: np.ndarray, density) -> np.ndarray:
    """Each subject's log-likelihood at its own full vector ``theta[s]`` (shape ``(S, P)``)."""
    spec = density.view.spec
    return np.array([float(spec.loglik(theta[s], d)) for s, d in enumerate(density.data)])



def sample_posterior(
    spec,
    datasets: Mapping[str, Any],
    *,
    free=None,
    fixed: Mapping[str, float] | None = None,
    priors: Mapping[str, Any] | None = None,
    hierarchical: bool = False,
    chains: int = 4,
    draws: int = 1000,
    tune: int = 1000,
    seed: int | None = 0,
    progress: bool = True,
    pointwise: Pointwise | None = None,
    cores: int | None = None,
    target_accept: float = 0.8,
    maxdepth: int = 10,
):
    """Sample the posterior of every subject (or of the hierarchical model) with NUTS.

    Parameters
    ----------
    spec : ModelSpec
        Must have ``loglik_grad``; a model without it is refused by name.
    datasets : Mapping
        Subject -> that subject's data.
    free, fixed
        As for the optimisers (:meth:`ModelSpec.select`).
    priors : Mapping, optional
        Natural-scale priors. Per subject: override the declared priors.
        Hierarchical: the prior of the group median ``x(mu_j)``.
    hierarchical : bool
        Sample the non-centred group model of
        :class:`~modfit.fitting.log_density.HierarchicalDensity`.
    chains, draws, tune, seed, progress, cores, target_accept, maxdepth
        As :func:`run_nuts`.
    pointwise : callable, optional
        Per-observation log-likelihoods, see :func:`add_log_likelihood`.

    Returns
    -------
    PosteriorResult
        Posterior means per subject, ``posterior_``, ``diagnostics_``,
        ``flags_``; a ConvergenceWarning is issued when anything is flagged.
    """
    from modfit.fitting.log_density import HierarchicalDensity, SubjectsDensity
    from modfit.fitting.optimize import settings_dict
    from modfit.fitting.posterior import Diagnostics, PosteriorResult, group_table, subject_fits

    check_sampler_settings(chains, draws, tune)
    view = spec.select(free, fixed)
    density: HierarchicalDensity | SubjectsDensity
    if hierarchical:
        group_density = HierarchicalDensity(view, datasets, priors)
        method = "nuts-hierarchical"
        prior_text = {n: (f"group median ~ {p}" if p is not None else
                          f"mu_z ~ normal({group_density.mu_center[j]:.4g}, 2)")
                      for j, (n, p) in enumerate(zip(view.free, group_density.mu_priors,
                                                     strict=True))}
        prior_text["sd_z"] = f"each ~ {group_density.sd_prior}"
        density = group_density
    else:
        subjects_density = SubjectsDensity(view, datasets, priors)
        method = "nuts"
        prior_text = {n: str(p) for n, p in zip(view.free, subjects_density.priors,
                                                strict=True)}
        density = subjects_density
    t0 = time.perf_counter()
    idata = run_nuts(density, chains=chains, draws=draws, tune=tune, seed=seed, cores=cores,
                     progress=progress, target_accept=target_accept, maxdepth=maxdepth)
    t1 = time.perf_counter()
    add_log_likelihood(idata, density, pointwise)
    timing = {"sampling_s": t1 - t0, "log_likelihood_s": time.perf_counter() - t1}
    for name in ("posterior", "log_likelihood"):
        idata[name].attrs.update(modfit_model=spec.name, modfit_method=method)
    # what the posterior predictive check replays the parameters not sampled at (modfit.ppc)
    idata.posterior.attrs["modfit_held"] = json.dumps(
        {n: float(v) for n, v in zip(spec.names, view.base, strict=True) if n not in view.free})
    diag = Diagnostics(idata)

    def flags_of(subject: str) -> list[str]:
        return diag.sampler_flags() + diag.flags([f"{n}[{subject}]" for n in view.free])

    fits = subject_fits(idata, density, method, chains, flags_of)
    settings = settings_dict(spec, view, [None] * view.k, method, seed, 0, None, None,
                             chains=chains, draws=draws, tune=tune, sampler="nutpie NUTS",
                             target_accept=target_accept, maxdepth=maxdepth,
                             hierarchical=hierarchical)
    settings["priors"] = prior_text
    settings["timing"] = timing
    group: dict[str, Any] | None = None
    if hierarchical:
        group = {"table": group_table(diag, idata, density.transform, view.free),
                 "converged": not diag.flags(
                     [f"{g}[{n}]" for g in ("mu_z", "sd_z") for n in view.free])}
    result = PosteriorResult(fits, posterior=idata, diagnostics=diag, model=spec.name,
                             method=method, names=spec.names, free=view.free,
                             settings=settings, group=group)
    result.warn(stacklevel=2)
    return result
