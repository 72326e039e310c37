"""Plain-Python reference of :mod:`modfit.kernels.learner_fit`: the projected L-BFGS.

Written as the algorithm reads, on numpy vectors and any objective
``fun(z) -> (f, gradient)``; the tests run it on the compiled kernels'
objective and compare it with :func:`~modfit.kernels.learner_fit.minimize_starts`
iterate for iterate, and on textbook functions (a quadratic, Rosenbrock's).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from modfit.kernels.learner_fit import (
    BAD_GRADIENT,
    C1,
    CONVERGED_FTOL,
    CONVERGED_GTOL,
    CURVATURE,
    LINE_SEARCH,
    MAX_TRIALS,
    MAXITER,
    MEMORY,
    START_IMPOSSIBLE,
)


@dataclass
class Result:
    """Where a start ended: point, objective, gradient, status and counts."""

    z: np.ndarray
    f: float
    g: np.ndarray
    status: int
    n_eval: int
    n_iter: int
    path: list[np.ndarray] = field(default_factory=list)


def projected_gradient(z, g, lo, hi):
    """The gradient with the coordinates that would leave the box set to zero."""
    out = ((z <= lo) & (g > 0)) | ((z >= hi) & (g < 0))
    return np.where(out, 0.0, g)


def two_loop(pg, pairs):
    """``-H pg`` from the pairs ``(s, y)``, oldest first; zero where ``pg`` is zero."""
    q = pg.copy()
    alphas = []
    for s, y in reversed(pairs):
        a = (1.0 / (s @ y)) * (s @ q)
        alphas.append(a)
        q = q - a * y
    if pairs:
        s, y = pairs[-1]
        q = q * ((s @ y) / (y @ y))
    for (s, y), a in zip(pairs, reversed(alphas), strict=True):
        b = (1.0 / (s @ y)) * (y @ q)
        q = q + (a - b) * s
    return np.where(pg == 0.0, 0.0, -q)


def minimize(fun: Callable[[np.ndarray], tuple[float, np.ndarray]], z0, lo, hi, *,
             ftol: float, gtol: float, maxiter: int) -> Result:
    """Minimise ``fun`` on the box ``[lo, hi]`` from ``z0``."""
    z = np.clip(np.asarray(z0, dtype=float), lo, hi)
    f, g = fun(z)
    n_eval, path = 1, [z.copy()]
    if not math.isfinite(f):
        return Result(z, f, g, START_IMPOSSIBLE, n_eval, 0, path)
    pairs: list[tuple[np.ndarray, np.ndarray]] = []
    fresh = False
    for it in range(maxiter):
        if not np.isfinite(g).all():
            return Result(z, f, g, BAD_GRADIENT, n_eval, it, path)
        pg = projected_gradient(z, g, lo, hi)
        if np.max(np.abs(pg), initial=0.0) <= gtol:
            return Result(z, f, g, CONVERGED_GTOL, n_eval, it, path)
        d = two_loop(pg, pairs)
        if d @ pg >= 0:
            pairs, d = [], -pg
        t = min(1.0, 1.0 / math.sqrt(d @ d)) if it == 0 else 1.0
        for _ in range(MAX_TRIALS):
            zt = np.clip(z + t * d, lo, hi)
            ft, gt = fun(zt)
            n_eval += 1
            slope = g @ (zt - z)
            if math.isfinite(ft) and ft <= f + C1 * slope:
                break
            if not math.isfinite(ft):
                t *= 0.1
            else:
                curv = ft - f - slope
                t_new = 0.5 * t if curv <= 0 else -0.5 * slope * t / curv
                t = min(max(t_new, 0.1 * t), 0.5 * t)
        else:
            return Result(z, f, g, LINE_SEARCH, n_eval, it, path)
        s, y = zt - z, gt - g
        if s @ y > CURVATURE * (y @ y) and y @ y > 0:
            pairs = (pairs + [(s, y)])[-MEMORY:]
        reduction, f_old = f - ft, f
        z, f, g = zt, ft, gt
        path.append(z.copy())
        if reduction > ftol * max(abs(f_old), abs(f), 1.0):
            fresh = False
        elif fresh or not pairs:
            status = BAD_GRADIENT if not np.isfinite(g).all() else CONVERGED_FTOL
            return Result(z, f, g, status, n_eval, it + 1, path)
        else:
            pairs, fresh = [], True
    return Result(z, f, g, MAXITER, n_eval, maxiter, path)
