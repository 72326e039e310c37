"""Certified maximum-likelihood weights of a softmax choice model linear in its weights.

The expert (non-learning) modules of MODEL.md section 6 choose with

    U[t, a] = sum_k theta_k X[t, a, k],     P(a_t) = softmax_a U[t, a]

where, with every module discount fixed, ``X[t, a, k]`` is module ``k``'s unit
value of action ``a`` at step ``t`` and ``theta = w / tau``. The log-likelihood
``sum_t U[t, a_t] - log sum_a exp U[t, a]`` is concave in ``theta``, so its
maximum (under optional box bounds) is a convex program: cvxpy with Clarabel
(exponential cones) returns it with a solver certificate.
:func:`certification_gap` says how far an optimiser's answer is from it.

Unavailable actions (``mask[t, a] = False``) are left out of the softmax; no
``-inf`` enters the program: the steps are grouped by their number of
available actions and each group's available utilities are gathered into a
dense ``[T_g, k]`` block.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp

from modfit.checks.status import SolverStatusError, check_status
from modfit.errors import UserError


@dataclass
class Certificate:
    """The certified maximum of a linear-in-weights softmax likelihood.

    Attributes
    ----------
    theta : float64 [K]
        The maximum-likelihood weights.
    loglik : float
        The log-likelihood at ``theta`` (evaluated exactly in numpy).
    status : str
        cvxpy's status (``optimal``; ``optimal_inaccurate`` warns).
    solve_time : float
        Seconds of the solve.
    objective : float
        The solver's optimal value (equals ``loglik`` up to solver tolerance).
    n_steps : int
        Steps that enter the likelihood.
    """

    theta: np.ndarray
    loglik: float
    status: str
    solve_time: float
    objective: float = float("nan")
    n_steps: int = 0


def _check_inputs(X, actions, mask):
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 3:
        raise UserError(f"X: expected an array [T, A, K], got shape {X.shape}")
    T, A, K = X.shape
    actions = np.asarray(actions)
    if actions.shape != (T,) or not np.issubdtype(actions.dtype, np.integer):
        raise UserError(f"actions: expected {T} integer actions, got shape {actions.shape}")
    if T and (actions.min() < 0 or actions.max() >= A):
        raise UserError(f"actions: expected values in 0..{A - 1}")
    if not np.isfinite(X).all():
        raise UserError("X: every feature must be finite (use mask for unavailable actions)")
    if mask is None:
        mask = np.ones((T, A), dtype=bool)
    else:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (T, A):
            raise UserError(f"mask: expected shape {(T, A)}, got {mask.shape}")
        bad = np.flatnonzero(~mask[np.arange(T), actions])
        if bad.size:
            raise UserError(f"mask: the chosen action is unavailable at step(s) {bad[:5].tolist()}")
    return X, actions.astype(np.int64), mask


def _bound_vector(value, K: int, name: str) -> np.ndarray | None:
    if value is None:
        return None
    v = np.broadcast_to(np.asarray(value, dtype=np.float64), (K,)).copy()
    if np.isnan(v).any():
        raise UserError(f"{name}: NaN bound")
    return v


def softmax_loglik(theta, X, actions, mask=None) -> float:
    """Log-likelihood of the actions under ``softmax_a sum_k theta_k X[t, a, k]``.

    Parameters
    ----------
    theta : array [K]
    X : array [T, A, K]
    actions : int array [T]
    mask : bool array [T, A], optional
        Available actions (default all).
    """
    X, actions, mask = _check_inputs(X, actions, mask)
    U = X @ np.asarray(theta, dtype=np.float64)
    U = np.where(mask, U, -np.inf)
    return float(np.sum(U[np.arange(len(actions)), actions] - logsumexp(U, axis=1)))


def _check_attained(X, actions, mask, lo, hi, solver: str) -> None:
    """Refuse data whose likelihood keeps rising along a direction the bounds leave open.

    The maximum is not attained (it lies at infinity) iff some direction ``d``
    allowed by the bounds' recession cone makes every chosen action at least as
    good as every available alternative, ``(X[t, a_t] - X[t, a]) @ d >= 0``, with
    at least one strict inequality (the choices are separable). An LP finds it.
    """
    import cvxpy as cp

    T, A, K = X.shape
    t_idx, a_idx = np.nonzero(mask & (np.arange(A)[None, :] != actions[:, None]))
    if t_idx.size == 0:
        return
    D = X[t_idx, actions[t_idx]] - X[t_idx, a_idx]
    d = cp.Variable(K)
    cons = [D @ d >= 0, d >= -1, d <= 1]
    lo_open = np.ones(K, bool) if lo is None else ~np.isfinite(lo)
    hi_open = np.ones(K, bool) if hi is None else ~np.isfinite(hi)
    if np.any(~lo_open):
        cons.append(d[np.flatnonzero(~lo_open)] >= 0)
    if np.any(~hi_open):
        cons.append(d[np.flatnonzero(~hi_open)] <= 0)
    scale = max(float(np.abs(D).max()), 1e-300)
    prob = cp.Problem(cp.Maximize(cp.sum(D @ d) / scale), cons)
    prob.solve(solver=solver)
    if prob.status in ("optimal", "optimal_inaccurate") and prob.value > 1e-6 * t_idx.size**0.5:
        direction = np.round(np.asarray(d.value), 6).tolist()
        raise SolverStatusError(
            "softmax weights: the maximum likelihood is not attained (status 'unbounded'): the "
            f"choices are separable along theta direction {direction}; the likelihood keeps "
            "rising that way. Give lower/upper bounds on theta."
        )


def certify_softmax_weights(
    X,
    actions,
    *,
    lower=None,
    upper=None,
    mask=None,
    solver: str = "CLARABEL",
) -> Certificate:
    """Maximum-likelihood weights of a linear-in-weights softmax, certified by cvxpy.

    Parameters
    ----------
    X : array [T, A, K]
        Features: utility ``U[t, a] = X[t, a] @ theta``.
    actions : int array [T]
        Chosen actions.
    lower, upper : float or array [K], optional
        Box bounds on ``theta`` (``-inf`` / ``inf`` entries leave a side open).
    mask : bool array [T, A], optional
        Available actions per step; the chosen action must be available.
    solver : str
        A cvxpy solver with exponential cones (default ``"CLARABEL"``).

    Returns
    -------
    Certificate

    Raises
    ------
    modfit.checks.SolverStatusError
        If the solver does not reach ``optimal``, or if the maximum is not
        attained: the choices are separable along a direction the bounds leave
        open (checked first with a small LP), so the likelihood rises without
        limit and no finite weights are maximum-likelihood.
    """
    import cvxpy as cp

    X, actions, mask = _check_inputs(X, actions, mask)
    T, A, K = X.shape
    lo = _bound_vector(lower, K, "lower")
    hi = _bound_vector(upper, K, "upper")
    theta = cp.Variable(K)
    chosen = X[np.arange(T), actions].sum(axis=0)  # sum_t X[t, a_t, :]
    n_avail = mask.sum(axis=1)
    terms = []
    used = 0
    for k in np.unique(n_avail):
        if k <= 1:
            continue  # one available action: probability 1, no term
        rows = np.flatnonzero(n_avail == k)
        cols = np.nonzero(mask[rows])[1].reshape(rows.size, k)
        Xg = X[rows[:, None], cols]  # [T_g, k, K]
        Ug = cp.reshape(Xg.reshape(rows.size * k, K) @ theta, (rows.size, k), order="C")
        terms.append(cp.sum(cp.log_sum_exp(Ug, axis=1)))
        used += rows.size
    # steps with a single available action add X[t, a_t] @ theta - the same value: drop them
    single = np.flatnonzero(n_avail <= 1)
    if single.size:
        chosen = chosen - X[single, actions[single]].sum(axis=0)
    objective = chosen @ theta - (cp.sum(cp.hstack(terms)) if terms else 0)
    constraints = []
    if lo is not None and np.isfinite(lo).any():
        f = np.isfinite(lo)
        constraints.append(theta[np.flatnonzero(f)] >= lo[f])
    if hi is not None and np.isfinite(hi).any():
        f = np.isfinite(hi)
        constraints.append(theta[np.flatnonzero(f)] <= hi[f])
    if lo is not None and hi is not None and np.any(lo > hi):
        raise UserError("lower > upper for some weight")
    _check_attained(X, actions, mask, lo, hi, solver)
    prob = cp.Problem(cp.Maximize(objective), constraints)
    t0 = time.perf_counter()
    try:
        prob.solve(solver=solver)
    except cp.error.SolverError as exc:
        raise SolverStatusError(f"softmax weights: solver {solver} failed: {exc}") from exc
    elapsed = time.perf_counter() - t0
    check_status(prob.status, "softmax weights")
    th = np.asarray(theta.value, dtype=np.float64)
    return Certificate(
        theta=th,
        loglik=softmax_loglik(th, X, actions, mask),
        status=str(prob.status),
        solve_time=elapsed,
        objective=float(prob.value),
        n_steps=int(used),
    )


def certification_gap(
    theta_optimiser,
    X,
    actions,
    *,
    lower=None,
    upper=None,
    mask=None,
    certificate: Certificate | None = None,
    solver: str = "CLARABEL",
) -> dict:
    """How much log-likelihood an optimiser's weights leave below the certified maximum.

    Parameters
    ----------
    theta_optimiser : array [K]
        Weights found by another optimiser (e.g. the walkway model's fit).
    X, actions, lower, upper, mask, solver
        As in :func:`certify_softmax_weights`.
    certificate : Certificate, optional
        A certificate already computed for the same data.

    Returns
    -------
    dict
        ``loglik_optimiser``, ``loglik_certified``, ``gap`` (certified minus
        optimiser: about 0 when the optimiser found the maximum, positive when
        it stopped short; slightly negative values are solver tolerance),
        ``theta_certified``, ``status``, ``within_bounds`` (the optimiser's
        weights respect the bounds).
    """
    cert = certificate or certify_softmax_weights(
        X, actions, lower=lower, upper=upper, mask=mask, solver=solver
    )
    th = np.asarray(theta_optimiser, dtype=np.float64)
    K = np.asarray(X).shape[2]
    if th.shape != (K,):
        raise UserError(f"theta_optimiser: expected {K} weights, got shape {th.shape}")
    ll = softmax_loglik(th, X, actions, mask)
    lo = _bound_vector(lower, K, "lower")
    hi = _bound_vector(upper, K, "upper")
    inside = bool(
        (lo is None or np.all(th >= lo - 1e-9)) and (hi is None or np.all(th <= hi + 1e-9))
    )
    return {
        "loglik_optimiser": ll,
        "loglik_certified": cert.loglik,
        "gap": cert.loglik - ll,
        "theta_certified": cert.theta,
        "status": cert.status,
        "within_bounds": inside,
    }
