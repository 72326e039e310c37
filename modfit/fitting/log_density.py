"""Log posterior densities, with their exact gradients, in the sampler's unbounded space.

Two densities over the free parameters of a set of subjects:

- :class:`SubjectsDensity`: every subject on its own, ``u = (z_1, ..., z_S)``,
  each ``z_s`` the subject's free parameters in the transformed space of
  :mod:`modfit.fitting.transforms`; the natural-scale prior of each parameter
  (the fit's ``priors``, else the declared one, else uniform on finite bounds)
  times the transform's Jacobian.
- :class:`HierarchicalDensity`: the non-centred group model
  ``z_s = mu + sd * eta_s``, ``eta_s ~ N(0, I)``, with
  ``u = (mu, log sd, eta_1, ..., eta_S)``. Group priors (modfit's defaults,
  documented in ``docs/fitting.md``): ``sd_j ~ halfnormal(1)``; ``mu_j ~
  normal(z(default_j), 2)``, or, for a parameter given a natural-scale
  prior, that prior on the group median ``x(mu_j)`` (times ``|dx/dmu|``).

Both return ``(log density, gradient)`` in one call from the model's
``loglik_grad``; any non-finite value gives ``(-inf, zeros)``, which the
sampler counts as a divergence.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from modfit.errors import ModelSpecError
from modfit.fitting.optimize import resolve_priors
from modfit.fitting.prior_grad import JacobianTerms, grad_logpdf
from modfit.fitting.transforms import Transform
from modfit.models.priors import HalfNormal, Prior, as_prior
from modfit.models.spec import FreeParams

__all__ = ["SubjectsDensity", "HierarchicalDensity", "GROUP_MU_SD", "GROUP_SD_PRIOR"]

GROUP_MU_SD = 2.0
"""SD of the default normal prior on a group mean ``mu_j`` (transformed space)."""
GROUP_SD_PRIOR = HalfNormal(1.0)
"""Default prior on a group standard deviation ``sd_j`` (transformed space)."""


def require_gradient(view: FreeParams) -> None:
    """Refuse, naming the model, a model that has no exact gradient."""
    if not view.has_gradient:
        raise ModelSpecError(
            f"model {view.spec.name!r} has no exact gradient (ModelSpec.loglik_grad); "
            "NUTS needs one: fit it with --method mle/map or --hierarchical EM instead"
        )


class _Subjects:
    """The likelihood part shared by both densities: every subject at ``Z`` (S, k)."""

    def __init__(self, view: FreeParams, datasets: Mapping[str, Any]):
        require_gradient(view)
        self.view = view
        self.subjects = [str(s) for s in datasets]
        self.data = list(datasets.values())
        self.transform = Transform.for_params(view.parameters)
        self.jacobian = JacobianTerms(self.transform.lower, self.transform.upper)
        self.k = view.k
        self.n_subjects = len(self.subjects)
        grad = view.spec.loglik_grad
        assert grad is not None  # require_gradient refused the model otherwise
        self._grad = grad
        self._index = np.asarray(view.index, dtype=np.int64)

    def loglik_grad_z(self, Z: np.ndarray) -> tuple[float, np.ndarray, tuple]:
        """Summed log-likelihood, its gradient with respect to ``Z``, and the Jacobian terms.

        The log-likelihood is ``-inf`` when any value is not finite.
        """
        terms = self.jacobian.terms(Z)
        X, dX = terms[0], terms[1]
        total = 0.0
        theta = self.view.base.copy()
        index, grad = self._index, self._grad
        rows = []
        try:
            with np.errstate(all="ignore"):
                for x, data in zip(X.tolist(), self.data, strict=True):
                    theta[index] = x
                    v, g = grad(theta, data, index)
                    total += v
                    rows.append(g)
                G = np.array(rows, dtype=float).reshape(Z.shape) * dX
        except ArithmeticError:  # a model computing in Python floats at an extreme point
            return -math.inf, np.zeros_like(Z), terms
        if not math.isfinite(total) or not np.all(np.isfinite(G)):
            return -math.inf, G, terms
        return total, G, terms

    def natural(self, Z: np.ndarray) -> dict[str, np.ndarray]:
        """Natural-scale values per free parameter, each of shape ``(S,)``."""
        X = self.jacobian.terms(Z)[0]
        return {n: np.ascontiguousarray(X[:, j]) for j, n in enumerate(self.view.free)}


def _finite_or_impossible(v: float, g: np.ndarray) -> tuple[float, np.ndarray]:
    if math.isfinite(v) and np.all(np.isfinite(g)):
        return v, g
    return -math.inf, np.zeros_like(g)


class SubjectsDensity(_Subjects):
    """Independent subjects, each with the natural-scale priors of its free parameters.

    Parameters
    ----------
    view : FreeParams
        The model with its free and fixed parameters; needs ``loglik_grad``.
    datasets : Mapping
        Subject -> that subject's data.
    priors : Mapping, optional
        ``{name: prior}`` overriding declared priors (text or Prior). A free
        parameter with neither gets ``uniform(lower, upper)`` when both bounds
        are finite; an unbounded one without a prior is refused.
    """

    def __init__(self, view: FreeParams, datasets: Mapping[str, Any],
                 priors: Mapping[str, Prior | str] | None = None):
        super().__init__(view, datasets)
        self.priors: list[Prior] = []
        for name, p in zip(view.free, resolve_priors(view, priors, "map"), strict=True):
            if p is None:  # resolve_priors refuses this for "map"; kept for the type checker
                raise ModelSpecError(f"NUTS needs a prior for {name!r}")
            self.priors.append(p)
        self.n_dim = self.n_subjects * self.k

    def unpack(self, u: np.ndarray) -> np.ndarray:
        """``Z`` of shape ``(S, k)`` from the flat sampler vector."""
        return np.asarray(u, dtype=float).reshape(self.n_subjects, self.k)

    def logp_grad(self, u: np.ndarray) -> tuple[float, np.ndarray]:
        """Log posterior density at ``u`` (up to a constant) and its gradient."""
        Z = self.unpack(u)
        ll, G, (X, dX, L, gL) = self.loglik_grad_z(Z)
        if not math.isfinite(ll):
            return -math.inf, np.zeros(self.n_dim)
        lp = float(np.sum(L))
        G = G + gL
        for j, prior in enumerate(self.priors):
            lp += float(np.sum(prior.logpdf(X[:, j])))
            G[:, j] += grad_logpdf(prior, X[:, j]) * dX[:, j]
        return _finite_or_impossible(ll + lp, G.reshape(-1))

    def expand(self, u: np.ndarray) -> dict[str, np.ndarray]:
        """The draw's natural-scale parameters, ``{name: (S,)}``."""
        return self.natural(self.unpack(u))

    def initial_point(self, rng: np.random.Generator) -> np.ndarray:
        """Defaults in the transformed space, jittered by up to +-1."""
        z0 = self.transform.to_unbounded(self.view.defaults, eps=1e-6)
        return (z0[None, :] + rng.uniform(-1, 1, (self.n_subjects, self.k))).reshape(-1)


class HierarchicalDensity(_Subjects):
    """Non-centred hierarchical model: ``z_s = mu + sd * eta_s``, ``eta_s ~ N(0, I)``.

    Parameters
    ----------
    view : FreeParams
    datasets : Mapping
        At least two subjects.
    priors : Mapping, optional
        ``{name: natural-scale prior}`` for the group median ``x(mu_j)`` of
        the named parameters; the others get ``normal(z(default), GROUP_MU_SD)``
        on ``mu_j``.
    sd_prior : Prior
        Prior of every group SD ``sd_j`` (default ``halfnormal(1)``).
    """

    def __init__(self, view: FreeParams, datasets: Mapping[str, Any],
                 priors: Mapping[str, Prior | str] | None = None,
                 sd_prior: Prior | str = GROUP_SD_PRIOR):
        super().__init__(view, datasets)
        if self.n_subjects < 2:
            raise ModelSpecError(
                f"a hierarchical fit needs at least 2 subjects; got {self.n_subjects} "
                f"({', '.join(self.subjects)})"
            )
        priors = dict(priors or {})
        for name in priors:
            view.spec.index(name)
            if name not in view.free:
                raise ModelSpecError(f"prior given for {name!r}, which is not a free parameter")
        self.mu_priors: list[Prior | None] = [as_prior(priors.get(n)) for n in view.free]
        self.mu_center = self.transform.to_unbounded(view.defaults, eps=1e-6)
        self._all_default_mu = all(p is None for p in self.mu_priors)
        sd = as_prior(sd_prior)
        if sd is None:
            raise ModelSpecError("the group SD prior must be a distribution, e.g. halfnormal(1)")
        self.sd_prior: Prior = sd
        self.n_dim = (2 + self.n_subjects) * self.k

    def unpack(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(mu, log_sd, eta)`` with ``eta`` of shape ``(S, k)``."""
        u = np.asarray(u, dtype=float)
        k = self.k
        return u[:k], u[k:2 * k], u[2 * k:].reshape(self.n_subjects, k)

    def _mu_prior(self, mu: np.ndarray) -> tuple[float, np.ndarray]:
        d = (mu - self.mu_center) / GROUP_MU_SD
        if self._all_default_mu:
            return -0.5 * float(d @ d), -d / GROUP_MU_SD
        lp, g = 0.0, np.empty(self.k)
        xm, dxm, ljac, gjac = self.jacobian.terms(mu)
        for j, prior in enumerate(self.mu_priors):
            if prior is None:
                lp += -0.5 * d[j] * d[j]
                g[j] = -d[j] / GROUP_MU_SD
            else:
                lp += float(prior.logpdf(xm[j])) + float(ljac[j])
                g[j] = float(grad_logpdf(prior, xm[j])) * dxm[j] + gjac[j]
        return lp, g

    def logp_grad(self, u: np.ndarray) -> tuple[float, np.ndarray]:
        """Log posterior density at ``u`` (up to a constant) and its gradient."""
        mu, log_sd, eta = self.unpack(u)
        sd = np.exp(log_sd)
        Z = mu[None, :] + sd[None, :] * eta
        ll, Gz, _ = self.loglik_grad_z(Z)
        if not math.isfinite(ll):
            return -math.inf, np.zeros(self.n_dim)
        lp_mu, g_mu = self._mu_prior(mu)
        lp_sd = float(np.sum(self.sd_prior.logpdf(sd))) + float(np.sum(log_sd))
        g_logsd = grad_logpdf(self.sd_prior, sd) * sd + 1.0
        lp_eta = -0.5 * float(np.sum(eta * eta))
        grad = np.concatenate([
            Gz.sum(axis=0) + g_mu,
            (Gz * eta).sum(axis=0) * sd + g_logsd,
            (Gz * sd[None, :] - eta).reshape(-1),
        ])
        return _finite_or_impossible(ll + lp_mu + lp_sd + lp_eta, grad)

    def expand(self, u: np.ndarray) -> dict[str, np.ndarray]:
        """Subjects' natural-scale parameters and the group's ``mu_z``, ``sd_z``, median."""
        mu, log_sd, eta = self.unpack(u)
        sd = np.exp(log_sd)
        out = self.natural(mu[None, :] + sd[None, :] * eta)
        out["mu_z"] = np.ascontiguousarray(mu)
        out["sd_z"] = np.ascontiguousarray(sd)
        out["group_median"] = np.ascontiguousarray(self.jacobian.terms(mu)[0])
        return out

    def initial_point(self, rng: np.random.Generator) -> np.ndarray:
        """Group mean at the defaults (jittered), sd about 0.5, subjects near the mean."""
        k = self.k
        mu = self.mu_center + rng.uniform(-0.5, 0.5, k)
        log_sd = np.log(0.5) + rng.uniform(-0.5, 0.5, k)
        eta = rng.uniform(-1, 1, (self.n_subjects, k))
        return np.concatenate([mu, log_sd, eta.reshape(-1)])


def group_var_names() -> Sequence[str]:
    """Names of the group-level variables a hierarchical posterior holds."""
    return ("mu_z", "sd_z", "group_median")
