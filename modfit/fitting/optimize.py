"""Maximum-likelihood and MAP fits of one subject or many, from several starts.

The optimiser is scipy's L-BFGS-B in the transformed (unbounded) space of
:mod:`modfit.fitting.transforms`, with central-difference gradients; when the
model has a ``loglik_batch`` all ``2k + 1`` points of a gradient are scored in
one call. The first start is the declared defaults; the others are drawn from
``np.random.default_rng(seed)``: from the priors (MAP, when every free
parameter has one) or uniformly in a box of the transformed space.

A point where the likelihood is NaN or ``-inf``, or raises, is "impossible": the
optimiser sees a large finite penalty there and backs off. A start that ends
impossible fails; when every start fails the :class:`SubjectFit` says so in
``error`` instead of raising, so the other subjects of :func:`fit_subjects`
still fit.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import minimize

from modfit.common import child_seeds
from modfit.errors import ModelSpecError
from modfit.fitting.laplace import fd_steps, hessian_fd, laplace
from modfit.fitting.results import FitResult, SubjectFit
from modfit.fitting.transforms import Transform
from modfit.models.priors import Prior, Uniform, as_prior
from modfit.models.spec import FreeParams, ModelSpec

__all__ = ["ConvergenceWarning", "fit_subject", "fit_subjects", "Problem"]

_PENALTY = 1e10  # objective seen by L-BFGS-B where the model is impossible
_GRAD_REL = 6e-6  # ~eps**(1/3)
_HESS_REL = 1e-4  # ~eps**(1/4)
_Z_LIMIT = 30.0  # |z| box for logit/log transforms: keeps the optimiser off infinity
_BEST_WITHIN = 0.01


class ConvergenceWarning(UserWarning):
    """The optimiser did not report success (statsmodels' warning of the same name)."""


# -----------------------------------------------------------------------------
# the objective of one subject
# -----------------------------------------------------------------------------
@dataclass
class Problem:
    """One subject's objective in the transformed space.

    ``logpost(z) = loglik(x(z)) + logprior(z)``; ``logprior`` is zero for MLE,
    the natural-scale priors plus the Jacobian for MAP, a Gaussian on ``z`` for
    hierarchical fits.

    Attributes
    ----------
    view : FreeParams
    data : Any
    transform : Transform
    logprior : callable or None
        ``logprior(Z) -> (K,)`` for ``Z`` of shape ``(K, k)``.
    """

    view: FreeParams
    data: Any
    transform: Transform
    logprior: Callable[[np.ndarray], np.ndarray] | None = None

    def logpost_batch(self, Z: np.ndarray) -> np.ndarray:
        """Objective at the rows of ``Z``; ``-inf`` where impossible."""
        Z = np.atleast_2d(np.asarray(Z, dtype=float))
        with np.errstate(all="ignore"):
            out = self.view.loglik_batch(self.transform.to_natural(Z), self.data)
            if self.logprior is not None:
                out = out + self.logprior(Z)
        out = np.where(np.isnan(out) | (out == np.inf), -np.inf, out)
        return out

    def logpost(self, z: np.ndarray) -> float:
        """Objective at one point."""
        return float(self.logpost_batch(z)[0])

    def loglik(self, z: np.ndarray) -> float:
        """Log-likelihood at one point of the transformed space."""
        with np.errstate(all="ignore"):
            return float(self.view.loglik(self.transform.to_natural(z), self.data))

    def value_and_grad(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        """``-logpost`` and its central-difference gradient (one batched call)."""
        k = z.shape[0]
        h = fd_steps(z, _GRAD_REL)
        E = np.diag(h)
        f = -self.logpost_batch(np.vstack([z[None, :], z + E, z - E]))
        f0, fp, fm = f[0], f[1:k + 1], f[k + 1:]
        if not np.isfinite(f0):
            return _PENALTY, np.zeros(k)
        okp, okm = np.isfinite(fp), np.isfinite(fm)
        with np.errstate(all="ignore"):
            g = np.where(
                okp & okm,
                (fp - fm) / (2 * h),
                np.where(okp, (fp - f0) / h, np.where(okm, (f0 - fm) / h, 0.0)),
            )
        return float(f0), g


def natural_logprior(
    transform: Transform, priors: Sequence[Prior]
) -> Callable[[np.ndarray], np.ndarray]:
    """``logprior(Z)`` for natural-scale priors: ``sum log p(x(z)) + log|dx/dz|``."""

    def logprior(Z: np.ndarray) -> np.ndarray:
        X = transform.to_natural(Z)
        out = transform.log_jacobian(Z)
        for i, p in enumerate(priors):
            out = out + p.logpdf(X[..., i])
        return np.asarray(out, dtype=float)

    return logprior


def gaussian_logprior(mu: np.ndarray, cov: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """``logprior(Z)`` for a Gaussian ``N(mu, cov)`` on the transformed space."""
    mu = np.asarray(mu, dtype=float)
    L = np.linalg.cholesky(np.asarray(cov, dtype=float))
    const = -0.5 * mu.shape[0] * math.log(2 * math.pi) - float(np.sum(np.log(np.diag(L))))
    Linv = np.linalg.inv(L)

    def logprior(Z: np.ndarray) -> np.ndarray:
        d = (np.atleast_2d(Z) - mu) @ Linv.T
        return const - 0.5 * np.sum(d * d, axis=-1)

    return logprior


# -----------------------------------------------------------------------------
# settings shared by the fitters
# -----------------------------------------------------------------------------
def resolve_priors(
    view: FreeParams, priors: Mapping[str, Prior | str] | None, method: str
) -> list[Prior | None]:
    """The prior of each free parameter: the fit's override, else the declared one.

    For ``method="map"`` a free parameter without a prior gets ``uniform(lo, hi)``
    when both its bounds are finite; an unbounded one without a prior is a
    :class:`ModelSpecError` (its evidence would be undefined).
    """
    priors = dict(priors or {})
    for name in priors:
        view.spec.index(name)
        if name not in view.free:
            raise ModelSpecError(f"prior given for {name!r}, which is not a free parameter")
    out: list[Prior | None] = []
    for p in view.parameters:
        pr = as_prior(priors[p.name]) if p.name in priors else p.prior
        if pr is None and method == "map":
            if math.isfinite(p.lower) and math.isfinite(p.upper):
                pr = Uniform(p.lower, p.upper)
            else:
                raise ModelSpecError(
                    f"MAP needs a prior for {p.name!r} (bounds [{p.lower}, {p.upper}]); "
                    f"declare one on the Parameter or pass priors={{{p.name!r}: "
                    "'normal(0, 10)'}"
                )
        out.append(pr)
    return out


def start_points(
    view: FreeParams,
    transform: Transform,
    starts: int | np.ndarray,
    rng: np.random.Generator,
    priors: Sequence[Prior | None] | None = None,
) -> np.ndarray:
    """Starting points in the transformed space, shape ``(n, k)``.

    Parameters
    ----------
    starts : int or array_like
        A count (the first start is the defaults, the rest random) or explicit
        natural-scale starting points of shape ``(n, k)``.
    priors : sequence, optional
        When every entry is a prior, random starts are drawn from them;
        otherwise uniformly: ``z ~ U(-3, 3)`` for two bounds, the default's
        ``z`` ``+- 2`` for one bound or none (scaled by ``max(1, |default|)``).
    """
    if not np.isscalar(starts):
        X = np.atleast_2d(np.asarray(starts, dtype=float))
        if X.shape[1] != view.k:
            raise ModelSpecError(
                f"explicit starts need {view.k} columns ({', '.join(view.free)}), "
                f"got {X.shape[1]}"
            )
        return transform.to_unbounded(X, eps=1e-6)
    n = int(starts)
    if n < 1:
        raise ModelSpecError(f"starts must be >= 1, got {n}")
    z0 = transform.to_unbounded(view.defaults, eps=1e-6)
    Z = np.empty((n, view.k))
    Z[0] = z0
    if n == 1:
        return Z
    use_priors = priors is not None and all(p is not None for p in priors)
    for i, p in enumerate(view.parameters):
        kind = transform.kind[i]
        if use_priors:
            x = np.asarray(priors[i].sample(rng, n - 1), dtype=float)  # type: ignore[index]
            x = np.clip(x, p.lower, p.upper)
            Z[1:, i] = transform.to_unbounded(_col(view, x, i), eps=1e-6)[:, i]
        elif kind == 0:
            Z[1:, i] = rng.uniform(-3.0, 3.0, n - 1)
        else:
            c = z0[i] if abs(z0[i]) < 10 else 0.0
            scale = 1.0 if kind != 3 else max(1.0, abs(c))
            Z[1:, i] = c + scale * rng.uniform(-2.0, 2.0, n - 1)
    return Z


def _col(view: FreeParams, x: np.ndarray, i: int) -> np.ndarray:
    X = np.tile(view.defaults, (x.shape[0], 1))
    X[:, i] = x
    return X


def _z_bounds(transform: Transform) -> list[tuple[float | None, float | None]]:
    return [
        (None, None) if kind == 3 else (-_Z_LIMIT, _Z_LIMIT) for kind in transform.kind
    ]


@dataclass
class _Run:
    z: np.ndarray | None
    logpost: float
    success: bool
    message: str


#: A line search that stopped where max |gradient| <= this * max(1, |objective|)
#: counts as converged.
_FLAT_GRADIENT = 1e-4


def run_starts(
    problem: Problem, Z0: np.ndarray, *, tol: float, maxiter: int
) -> tuple[_Run | None, list[_Run]]:
    """Run L-BFGS-B from each row of ``Z0``; return the best run and all runs."""
    bounds = _z_bounds(problem.transform)
    runs: list[_Run] = []
    for z0 in Z0:
        try:
            if not np.isfinite(problem.logpost(z0)):
                runs.append(_Run(None, -math.inf, False, "the model is impossible at the start"))
                continue
            r = minimize(
                problem.value_and_grad, z0, jac=True, method="L-BFGS-B", bounds=bounds,
                options={"ftol": tol, "gtol": 1e-6, "maxiter": maxiter},
            )
            z = np.asarray(r.x, dtype=float)
            lp = problem.logpost(z)
            msg = str(r.message)
            ok = bool(r.success)
            if not ok and "ABNORMAL" in msg and np.isfinite(lp):
                # L-BFGS-B's line search gives up when finite-difference noise
                # dominates, often at the optimum: accept only a flat gradient.
                f, g = problem.value_and_grad(z)
                gmax = float(np.max(np.abs(g))) if g.size else 0.0
                if gmax <= _FLAT_GRADIENT * max(1.0, abs(f)):
                    ok = True
                    msg = f"{msg} at a flat point (max |gradient| {gmax:.2g})"
            runs.append(_Run(z, lp if np.isfinite(lp) else -math.inf,
                             ok and np.isfinite(lp), msg))
        except Exception as e:  # a likelihood that raises fails this start only
            runs.append(_Run(None, -math.inf, False, f"{type(e).__name__}: {e}"))
    finite = [r for r in runs if r.z is not None and np.isfinite(r.logpost)]
    if not finite:
        return None, runs
    best = max(finite, key=lambda r: r.logpost)
    return best, runs


def _at_bound(x: np.ndarray, view: FreeParams, rel: float = 1e-6) -> tuple[str, ...]:
    out = []
    for xi, p in zip(x, view.parameters, strict=True):
        width = p.upper - p.lower
        hit = False
        for b in (p.lower, p.upper):
            if math.isfinite(b):
                scale = width if math.isfinite(width) else max(1.0, abs(b))
                hit |= abs(xi - b) <= rel * scale
        if hit:
            out.append(p.name)
    return tuple(out)


def finish_fit(
    problem: Problem,
    best: _Run | None,
    runs: list[_Run],
    *,
    subject: str,
    method: str,
    flat_natural_prior: bool,
    condition: str | None = None,
) -> SubjectFit:
    """Laplace approximation and the SubjectFit at the best run."""
    view = problem.view
    spec = view.spec
    try:
        n_obs = int(spec.n_obs(problem.data))
    except Exception:  # the data itself may be what failed
        n_obs = 0
    if best is None:
        msgs = sorted({r.message for r in runs})
        return SubjectFit.failed(
            subject, spec.name, method, spec.names, view.free,
            f"every start failed ({len(runs)}): {'; '.join(msgs)}",
            n_obs=n_obs, n_starts=len(runs), condition=condition,
        )
    z = best.z
    assert z is not None
    x = problem.transform.to_natural(z)
    full = view.full(x)
    ll = problem.loglik(z)
    H, _ = hessian_fd(lambda Z: -problem.logpost_batch(Z), z, _HESS_REL)
    lap = laplace(H, z, best.logpost, problem.transform.dx_dz(z),
                  flat_natural_prior=flat_natural_prior)
    k = view.k
    finite = [r.logpost for r in runs if r.z is not None and np.isfinite(r.logpost)]
    bound = _at_bound(x, view)
    return SubjectFit(
        subject=str(subject), model=spec.name, method=method,
        params={n: float(v) for n, v in zip(spec.names, full, strict=True)},
        se={n: float(s) for n, s in zip(view.free, lap.se, strict=True)},
        loglik=ll, logpost=float(best.logpost), n_obs=n_obs, k=k,
        aic=2 * k - 2 * ll,
        bic=(k * math.log(n_obs) - 2 * ll) if n_obs > 0 else math.nan,
        lme=lap.lme, converged=bool(best.success), at_bound=bool(bound),
        n_starts=len(runs),
        n_starts_at_best=sum(v >= best.logpost - _BEST_WITHIN for v in finite),
        optima_range=(float(min(finite)), float(max(finite))),
        hessian=H, hessian_pd=lap.pd, error=None, condition=condition,
        message=best.message, free=view.free, bound_params=bound, z=z, cov_z=lap.cov_z,
    )


def _check_method(method: str) -> str:
    m = str(method).lower()
    if m not in ("mle", "map"):
        raise ModelSpecError(f"method must be 'mle' or 'map', got {method!r}")
    return m


def _prepare(spec, free, fixed, priors, method):
    method = _check_method(method)
    view = spec.select(free, fixed)
    transform = Transform.for_params(view.parameters)
    plist = resolve_priors(view, priors, method)
    return method, view, transform, plist


def _fit_core(
    item: tuple[str, Any, Any],
    *,
    view: FreeParams,
    transform: Transform,
    plist: list[Prior | None],
    method: str,
    starts: int | np.ndarray,
    tol: float,
    maxiter: int,
    condition: Callable[[Any], str | None] | None = None,
) -> SubjectFit:
    subject, data, seed = item
    logprior = natural_logprior(transform, plist) if method == "map" else None  # type: ignore[arg-type]
    problem = Problem(view, data, transform, logprior)
    cond = None
    if condition is not None:
        try:
            cond = condition(data)
        except Exception:
            cond = None
    try:
        rng = np.random.default_rng(seed)
        Z0 = start_points(view, transform, starts, rng, plist if method == "map" else None)
        best, runs = run_starts(problem, Z0, tol=tol, maxiter=maxiter)
        return finish_fit(problem, best, runs, subject=subject, method=method,
                          flat_natural_prior=(method == "mle"), condition=cond)
    except ModelSpecError:
        raise
    except Exception as e:
        return SubjectFit.failed(subject, view.spec.name, method, view.spec.names, view.free,
                                 f"{type(e).__name__}: {e}", condition=cond)


def _warn(fits: Sequence[SubjectFit], stacklevel: int = 3) -> None:
    bad = [f.subject for f in fits if f.error is None and not f.converged]
    if bad:
        shown = ", ".join(bad[:10]) + (" ..." if len(bad) > 10 else "")
        warnings.warn(
            f"the optimiser did not converge for {len(bad)} subject(s): {shown}",
            ConvergenceWarning, stacklevel=stacklevel,
        )


def fit_subject(
    spec: ModelSpec,
    data: Any,
    *,
    free: Sequence[str] | None = None,
    fixed: Mapping[str, float] | None = None,
    priors: Mapping[str, Prior | str] | None = None,
    method: str = "mle",
    starts: int | np.ndarray = 5,
    seed: int | np.random.SeedSequence | None = 0,
    tol: float = 1e-10,
    maxiter: int = 1000,
    subject: str = "subject",
) -> SubjectFit:
    """Fit one subject by maximum likelihood or MAP.

    Parameters
    ----------
    spec : ModelSpec
        The model.
    data : Any
        One subject's data, passed unchanged to ``spec.loglik``.
    free : list of str, optional
        Parameters to estimate (default: all not in ``fixed``).
    fixed : dict, optional
        Parameters held at given values.
    priors : dict, optional
        Name -> prior (object or text), overriding the Parameter's prior.
    method : {"mle", "map"}
        ``"map"`` adds the log priors (natural scale) and the transform's
        log-Jacobian, i.e. finds the posterior mode in the transformed space.
    starts : int or array_like
        Number of starts (the first at the defaults) or explicit natural-scale
        starts of shape ``(n, k)``.
    seed : int or SeedSequence, optional
        Seeds ``np.random.default_rng`` for the random starts.
    tol : float
        L-BFGS-B's ``ftol`` (relative reduction of the objective).
    maxiter : int
        Iterations per start.
    subject : str
        Label stored in the result.

    Returns
    -------
    SubjectFit
        With ``error`` set (and NaN values) when every start failed.

    Warns
    -----
    ConvergenceWarning
        When the best start's optimiser did not report success.
    """
    method, view, transform, plist = _prepare(spec, free, fixed, priors, method)
    fit = _fit_core((subject, data, seed), view=view, transform=transform, plist=plist,
                    method=method, starts=starts, tol=tol, maxiter=maxiter)
    _warn([fit])
    return fit


def _progress(it, total: int, progress: bool, desc: str):
    if not progress:
        return it
    from tqdm.auto import tqdm

    return tqdm(it, total=total, desc=desc, unit="subject")


def settings_dict(
    spec: ModelSpec, view: FreeParams, plist, method: str, seed, starts, tol, maxiter, **extra
) -> dict:
    """The settings recorded in a FitResult."""
    return {
        "model": spec.name,
        "method": method,
        "free": list(view.free),
        "fixed": dict(view.fixed),
        "held_at_default": {
            n: float(v) for n, v in zip(spec.names, view.base, strict=True)
            if n not in view.free and n not in view.fixed
        },
        "priors": {n: (None if p is None else str(p))
                   for n, p in zip(view.free, plist, strict=True)},
        "transforms": dict(zip(view.free, Transform.for_params(view.parameters).names(),
                               strict=True)),
        "seed": seed,
        "seeding": "subject i uses np.random.SeedSequence(seed).spawn(n_subjects)[i], "
                   "subjects in the order given",
        "starts": starts if np.isscalar(starts) else np.asarray(starts).tolist(),
        "tol": tol,
        "maxiter": maxiter,
        **extra,
    }


def fit_subjects(
    spec: ModelSpec,
    datasets: Mapping[str, Any],
    *,
    free: Sequence[str] | None = None,
    fixed: Mapping[str, float] | None = None,
    priors: Mapping[str, Prior | str] | None = None,
    method: str = "mle",
    starts: int | np.ndarray = 5,
    seed: int | None = 0,
    tol: float = 1e-10,
    maxiter: int = 1000,
    map_fn: Callable = map,
    progress: bool = True,
    condition: Callable[[Any], str | None] | None = None,
) -> FitResult:
    """Fit every subject separately (MLE or MAP).

    Parameters
    ----------
    spec : ModelSpec
    datasets : Mapping
        Subject id -> that subject's data.
    free, fixed, priors, method, starts, tol, maxiter
        As in :func:`fit_subject`.
    seed : int, optional
        Subject ``i`` (in the mapping's order) uses
        ``np.random.SeedSequence(seed).spawn(n)[i]``.
    map_fn : callable
        ``map_fn(function, iterable)``; pass an executor's ``map`` to fit
        subjects in parallel (the function is a picklable ``functools.partial``
        when ``spec`` is picklable).
    progress : bool
        Show a tqdm progress bar over subjects.
    condition : callable, optional
        ``condition(data) -> str``: a label stored with each subject.

    Returns
    -------
    FitResult
        Failed subjects are listed in ``failed_``; the others are fitted.

    Warns
    -----
    ConvergenceWarning
        Once, naming the subjects whose optimiser did not converge.
    """
    method, view, transform, plist = _prepare(spec, free, fixed, priors, method)
    subjects = [str(s) for s in datasets]
    seeds = child_seeds(seed, len(subjects))
    items = [(s, d, sd) for s, d, sd in zip(subjects, datasets.values(), seeds, strict=True)]
    fn = functools.partial(_fit_core, view=view, transform=transform, plist=plist,
                           method=method, starts=starts, tol=tol, maxiter=maxiter,
                           condition=condition)
    fits = list(_progress(map_fn(fn, items), len(items), progress, f"fit {spec.name}"))
    _warn(fits)
    settings = settings_dict(spec, view, plist, method, seed, starts, tol, maxiter)
    return FitResult(fits, model=spec.name, method=method, names=spec.names,
                     free=view.free, settings=settings)
