"""Derivatives the samplers need beside the values: priors and the transforms' Jacobians.

``d log p(x) / dx`` for every distribution of :mod:`modfit.models.priors`, and
``d log|dx/dz| / dz`` for the transforms of :mod:`modfit.fitting.transforms`.
A prior that brings its own ``grad_logpdf`` method is used as it is.
"""

from __future__ import annotations

import numpy as np
from scipy import special

from modfit.models import priors as P

__all__ = ["grad_logpdf", "grad_log_abs_dx_dz"]


def grad_logpdf(prior: P.Prior, x: np.ndarray | float) -> np.ndarray:
    """``d log p(x) / dx`` on the natural scale (0 where the density is flat).

    Raises
    ------
    TypeError
        For a prior class this module does not know and that has no
        ``grad_logpdf`` of its own.
    """
    own = getattr(prior, "grad_logpdf", None)
    if callable(own):
        return np.asarray(own(x), dtype=float)
    x = np.asarray(x, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        if isinstance(prior, P.Normal | P.TruncNormal):
            return -(x - prior.mu) / prior.sigma**2
        if isinstance(prior, P.HalfNormal):
            return -x / prior.sigma**2
        if isinstance(prior, P.Beta):
            return (prior.a - 1.0) / x - (prior.b - 1.0) / (1.0 - x)
        if isinstance(prior, P.Gamma):
            return (prior.shape - 1.0) / x - 1.0 / prior.scale
        if isinstance(prior, P.LogNormal):
            return -(1.0 + (np.log(x) - prior.mu) / prior.sigma**2) / x
        if isinstance(prior, P.Uniform):
            return np.zeros_like(x)
    raise TypeError(f"no gradient known for the prior {prior} ({type(prior).__name__})")


def grad_log_abs_dx_dz(lower: np.ndarray, upper: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``d log|dx/dz| / dz`` for the transform the bounds imply.

    ``1 - 2 expit(z)`` for two finite bounds, ``1`` for one, ``0`` for none.
    """
    z = np.asarray(z, dtype=float)
    flo, fhi = np.isfinite(lower), np.isfinite(upper)
    both = 1.0 - 2.0 * special.expit(z)
    return np.where(flo & fhi, both, np.where(flo | fhi, 1.0, 0.0))


class JacobianTerms:
    """Everything a sampler needs of a :class:`~modfit.fitting.transforms.Transform` at once.

    ``terms(Z)`` returns ``x(z)``, ``dx/dz``, ``log|dx/dz|`` and
    ``d log|dx/dz| / dz`` for ``Z`` of shape ``(..., k)``, column by column
    (the same formulas as ``Transform``; the tests check they agree), without
    ``Transform``'s per-call ``np.select`` over every kind.
    """

    def __init__(self, lower: np.ndarray, upper: np.ndarray):
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        flo, fhi = np.isfinite(self.lower), np.isfinite(self.upper)
        self.kinds = ["both" if a and b else "lower" if a else "upper" if b else "none"
                      for a, b in zip(flo, fhi, strict=True)]

    def terms(self, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(x, dx/dz, log|dx/dz|, d log|dx/dz| / dz)``, each shaped like ``Z``."""
        Z = np.asarray(Z, dtype=float)
        X, D, L, G = (np.empty_like(Z) for _ in range(4))
        with np.errstate(over="ignore"):
            for j, kind in enumerate(self.kinds):
                z = Z[..., j]
                lo, hi = self.lower[j], self.upper[j]
                if kind == "both":
                    s = special.expit(z)
                    w = hi - lo
                    X[..., j] = np.clip(lo + w * s, lo, hi)
                    D[..., j] = w * s * (1.0 - s)
                    L[..., j] = np.log(w) - np.logaddexp(0.0, z) - np.logaddexp(0.0, -z)
                    G[..., j] = 1.0 - 2.0 * s
                elif kind == "none":
                    X[..., j], D[..., j], L[..., j], G[..., j] = z, 1.0, 0.0, 0.0
                else:
                    e = np.exp(z)
                    X[..., j] = np.clip(lo + e, lo, hi) if kind == "lower" else np.clip(
                        hi - e, lo, hi)
                    D[..., j] = e if kind == "lower" else -e
                    L[..., j], G[..., j] = z, 1.0
        return X, D, L, G
