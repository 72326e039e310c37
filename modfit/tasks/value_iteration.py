"""Optimal action values of a module's own MDP, by value iteration."""

from __future__ import annotations

import warnings

import numpy as np


def value_iteration(
    P: np.ndarray,
    R: np.ndarray,
    gamma: float,
    tol: float = 1e-10,
    max_iter: int = 100_000,
) -> np.ndarray:
    """Optimal action values ``Q*`` of a finite MDP.

    Iterates ``Q <- R + gamma * P @ max_a' Q`` (vectorised) until the largest
    change of ``Q`` falls below ``tol * (1 - gamma) / gamma``, so that the
    returned ``Q`` is within ``tol`` of ``Q*`` in the max norm.

    Parameters
    ----------
    P : float ndarray [S, A, S']
        Transition probabilities; each ``P[s, a]`` sums to 1.
    R : float ndarray [S, A]
        Expected reward of taking ``a`` in ``s``.
    gamma : float
        Discount, ``0 <= gamma < 1``.
    tol : float
        Wanted accuracy of ``Q*`` in the max norm.
    max_iter : int
        Iteration limit; a ``RuntimeWarning`` says when it was reached.

    Returns
    -------
    Q : float64 ndarray [S, A]
        The optimal action values; ``Q.max(axis=1)`` is ``V*``.
    """
    P = np.asarray(P, dtype=np.float64)
    R = np.asarray(R, dtype=np.float64)
    if P.ndim != 3 or P.shape[0] != P.shape[2] or R.shape != P.shape[:2]:
        raise ValueError(
            f"value_iteration: expected P [S, A, S] and R [S, A], got {P.shape} and {R.shape}"
        )
    if not 0.0 <= gamma < 1.0:
        raise ValueError(f"value_iteration: gamma={gamma}: expected 0 <= gamma < 1")
    rows = P.sum(axis=2)
    if not np.allclose(rows, 1.0, atol=1e-9) or np.any(P < 0):
        bad = np.argwhere(~np.isclose(rows, 1.0, atol=1e-9))
        raise ValueError(
            f"value_iteration: P[s, a] must be probability vectors; first bad (s, a): "
            f"{tuple(bad[0]) if bad.size else 'negative entry'}"
        )
    Q = R.copy()
    if gamma == 0.0:
        return Q
    threshold = tol * (1.0 - gamma) / gamma
    S, A = R.shape
    P2 = P.reshape(S * A, S)
    for _ in range(max_iter):
        Q_new = R + gamma * (P2 @ Q.max(axis=1)).reshape(S, A)
        change = np.max(np.abs(Q_new - Q))
        Q = Q_new
        if change < threshold:
            return Q
    warnings.warn(
        f"value_iteration: not converged after {max_iter} iterations (last change {change:.3g})",
        RuntimeWarning,
        stacklevel=2,
    )
    return Q
