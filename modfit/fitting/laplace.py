"""The Laplace approximation at an optimum: Hessian, covariance, standard errors, evidence.

Everything is computed in the transformed (unbounded) space, where the
posterior is closer to Gaussian, and mapped to the natural scale by the delta
method. Conventions (also in ``docs/fitting.md``):

- ``hessian`` is the Hessian of ``-logpost(z)`` (of ``-loglik(z)`` for MLE):
  central differences of the exact gradient when the model has one
  (:func:`hessian_from_gradient`, ``2k`` gradient passes, symmetrised), else
  second differences of the value (:func:`hessian_fd`, ``2k^2 + 1`` values).
- ``se_x = |dx/dz| * sqrt(diag(H^-1))`` (delta method).
- MAP / hierarchical: ``LME = logpost(z*) + k/2 log(2 pi) - 1/2 log|H|``, with
  ``logpost`` including the prior density on the transformed scale.
- MLE (mfit's convention, ``mfit_optimize``/``mfit_bms``): the same formula with
  ``logpost = loglik``, i.e. an improper flat prior of unit density on the
  natural scale; the Hessian is taken to the natural scale,
  ``log|H_x| = log|H_z| - 2 sum log|dx/dz|`` (exact at a stationary point).
- A Hessian that is not positive definite gives NaN standard errors and LME,
  and ``pd = False``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["LaplaceResult", "hessian_fd", "hessian_from_gradient", "fd_steps", "laplace"]

_LOG_2PI = math.log(2.0 * math.pi)


def fd_steps(z: np.ndarray, rel: float) -> np.ndarray:
    """Finite-difference steps ``rel * max(1, |z|)``, rounded to representable offsets."""
    z = np.asarray(z, dtype=float)
    h = rel * np.maximum(1.0, np.abs(z))
    return (z + h) - z


def hessian_fd(
    f_batch: Callable[[np.ndarray], np.ndarray], z: np.ndarray, rel: float = 1e-4
) -> tuple[np.ndarray, float]:
    """Central finite-difference Hessian of a scalar function.

    Parameters
    ----------
    f_batch : callable
        ``f_batch(Z) -> values``, ``Z`` of shape ``(K, k)``; all ``2k^2 + 1``
        points are evaluated in one call.
    z : ndarray
        The point, shape ``(k,)``.
    rel : float
        Relative step (``~eps**(1/4)``).

    Returns
    -------
    H : ndarray, shape (k, k)
        Symmetric; NaN entries where a needed value was not finite.
    f0 : float
        The function at ``z``.
    """
    z = np.asarray(z, dtype=float)
    k = z.shape[0]
    h = fd_steps(z, rel)
    E = np.diag(h)
    pts = [z]
    for i in range(k):
        pts += [z + E[i], z - E[i]]
    pairs = [(i, j) for i in range(k) for j in range(i + 1, k)]
    for i, j in pairs:
        pts += [z + E[i] + E[j], z + E[i] - E[j], z - E[i] + E[j], z - E[i] - E[j]]
    vals = np.asarray(f_batch(np.array(pts)), dtype=float)
    f0 = float(vals[0])
    H = np.empty((k, k))
    for i in range(k):
        fp, fm = vals[1 + 2 * i], vals[2 + 2 * i]
        H[i, i] = (fp - 2.0 * f0 + fm) / (h[i] * h[i])
    base = 1 + 2 * k
    for n, (i, j) in enumerate(pairs):
        pp, pm, mp, mm = vals[base + 4 * n: base + 4 * n + 4]
        H[i, j] = H[j, i] = (pp - pm - mp + mm) / (4.0 * h[i] * h[j])
    H[~np.isfinite(H)] = np.nan
    return H, f0


def hessian_from_gradient(
    grad: Callable[[np.ndarray], np.ndarray], z: np.ndarray, rel: float = 1e-5
) -> np.ndarray:
    """Hessian as central differences of an exact gradient, symmetrised.

    Parameters
    ----------
    grad : callable
        ``grad(z) -> (k,)``, the gradient of the scalar function.
    z : ndarray
        The point, shape ``(k,)``.
    rel : float
        Relative step (``~eps**(1/3)``: the gradient is exact, so the error is
        the ``h^2`` truncation plus rounding ``eps / h``).

    Returns
    -------
    ndarray, shape (k, k)
        ``(H + H.T) / 2`` with ``H[:, i] = (g(z + h_i e_i) - g(z - h_i e_i)) / (2 h_i)``;
        NaN entries where a gradient was not finite.
    """
    z = np.asarray(z, dtype=float)
    k = z.shape[0]
    h = fd_steps(z, rel)
    H = np.empty((k, k))
    for i in range(k):
        step = np.zeros(k)
        step[i] = h[i]
        H[:, i] = (np.asarray(grad(z + step)) - np.asarray(grad(z - step))) / (2.0 * h[i])
    H = 0.5 * (H + H.T)
    H[~np.isfinite(H)] = np.nan
    return H


@dataclass
class LaplaceResult:
    """The Laplace approximation at one optimum.

    Attributes
    ----------
    hessian : ndarray (k, k)
        Hessian of the negative objective in the transformed space.
    pd : bool
        Whether it is positive definite.
    cov_z : ndarray (k, k)
        Its inverse (NaN when not positive definite).
    se : ndarray (k,)
        Natural-scale standard errors by the delta method.
    logdet : float
        ``log|H|`` (transformed space), NaN when not positive definite.
    lme : float
        Laplace log model evidence (see the module notes).
    """

    hessian: np.ndarray
    pd: bool
    cov_z: np.ndarray
    se: np.ndarray
    logdet: float
    lme: float


def laplace(
    hessian: np.ndarray,
    z: np.ndarray,
    logpost: float,
    dx_dz: np.ndarray,
    *,
    flat_natural_prior: bool = False,
) -> LaplaceResult:
    """Covariance, standard errors and log evidence from a Hessian.

    Parameters
    ----------
    hessian : ndarray (k, k)
        Hessian of ``-logpost`` in the transformed space at ``z``.
    z : ndarray (k,)
        The optimum in the transformed space.
    logpost : float
        The objective (log-likelihood plus log prior on ``z``) at ``z``.
    dx_dz : ndarray (k,)
        ``dx/dz`` at ``z``.
    flat_natural_prior : bool
        MLE: ``logpost`` is the log-likelihood and the evidence uses mfit's flat
        natural-scale prior (the Hessian is mapped to the natural scale).
    """
    H = np.asarray(hessian, dtype=float)
    k = H.shape[0]
    nan = np.full((k, k), np.nan)
    pd_ok = False
    L = None
    if np.all(np.isfinite(H)):
        try:
            L = np.linalg.cholesky(0.5 * (H + H.T))
            pd_ok = True
        except np.linalg.LinAlgError:
            pd_ok = False
    if not pd_ok or L is None:
        return LaplaceResult(H, False, nan, np.full(k, np.nan), math.nan, math.nan)
    logdet = float(2.0 * np.sum(np.log(np.diag(L))))
    Linv = np.linalg.inv(L)
    cov = Linv.T @ Linv
    se = np.abs(np.asarray(dx_dz, dtype=float)) * np.sqrt(np.diag(cov))
    logdet_e = logdet
    if flat_natural_prior:
        with np.errstate(divide="ignore"):
            logdet_e = logdet - 2.0 * float(np.sum(np.log(np.abs(dx_dz))))
    lme = float(logpost + 0.5 * k * _LOG_2PI - 0.5 * logdet_e)
    if not math.isfinite(lme):
        lme = math.nan
    return LaplaceResult(H, True, cov, se, logdet, lme)
