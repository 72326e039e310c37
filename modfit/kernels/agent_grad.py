"""The learner's log-likelihood and its exact gradient in one pass (forward mode).

Beside every table of the replay (``Q``, ``rhat``, ``P``) the kernel carries
its derivative with respect to each requested parameter (``dQ``, ``dR``,
``dP``, shape ``[entries, K]``), updated by the chain rule of the very update
that changes the table, and adds the derivative of each step's softmax
log-probability to the gradient. Only the ``K`` requested parameters are
carried, so the cost grows with the number of free parameters. The value is
the one :func:`modfit.kernels.agent.replay_loglik` computes (the same steps,
MODEL.md 2-5, in the same order); tests compare both with the plain-Python
reference (:mod:`modfit.kernels.reference.agent_grad`) and with finite
differences.

Covered: the credit rules ``fixed``, ``variance``, ``noise`` and ``oracle``,
and every parameter the agent reads: ``alpha``, ``beta``, ``tau``,
``sigma_obs2``, ``q``, ``p0``, ``q0``, ``r0`` and the discount ``gamma`` (one
discount moving all modules' together). The full-covariance ``kalman`` rule
has no exact gradient (its model declares none; fitters fall back to finite
differences).

Where the likelihood is not differentiable the kernel returns the derivative
of the branch it takes: at ``gamma == 0`` exactly (the update is completed at
once instead of pending, a jump in the likelihood) the derivative with respect
to ``gamma`` is 0.

Data layout (shared with :mod:`modfit.kernels.agent_myopic`; built by
:func:`pack_steps`):

- ``steps`` int64 ``[T, 1 + 2M]``: column 0 the step's flags (``FIRST``: the
  episode's first step, ``LAST``: its last); columns ``1..M`` the flat index
  ``row * A`` of the start of module ``i``'s action row for its state (-1 when
  inactive); columns ``1+M..2M`` the module's action. Only the ``(module,
  state)`` rows the data visits get a row (no other entry of a table is ever
  read), so the tables' size is bounded by the data, not by the state spaces.
- ``rewards`` float64 ``[T, 1 + M]``: the global reward G, then each module's
  own reward.
- ``dims`` int64: the model's switches and sizes, indexed by ``D_*``, then each
  module's action count.
- ``theta``, ``layout``, ``base``: the parameter vector, the position in
  ``theta`` of each setting the agent reads (``HP_*`` order, then ``GAMMA``;
  -1 when the model holds it fixed) and the fixed values.
"""

from __future__ import annotations

import numpy as np

from modfit.agent.config import (
    HP_ALPHA,
    HP_BETA,
    HP_P0,
    HP_Q,
    HP_Q0,
    HP_R0,
    HP_SIGMA_OBS2,
    HP_TAU,
    N_HP,
)
from modfit.agent.spec import ReplayData
from modfit.kernels.jit import njit

CREDIT_FIXED, CREDIT_VARIANCE, CREDIT_NOISE, CREDIT_ORACLE, CREDIT_KALMAN = 0, 1, 2, 3, 4

#: Position of the discount in ``layout`` / ``base`` (after the ``HP_*`` settings).
GAMMA = N_HP
N_SETTINGS = N_HP + 1

FIRST, LAST = 1, 2
D_CREDIT, D_SHARED, D_TERMINAL, D_RESET, D_ROWS, D_A, D_NACT = range(7)


def pack_steps(d: ReplayData, A: int) -> tuple[np.ndarray, np.ndarray, int]:
    """One subject's :class:`ReplayData` as ``steps`` and ``rewards`` (above) and the row count.

    ``A`` is the largest action count (the length of a table row).
    """
    T, M = d.active.shape
    starts = d.episode_starts()
    ends = np.ones(T, dtype=bool)
    ends[:-1] = starts[1:]
    steps = np.empty((T, 1 + 2 * M), dtype=np.int64)
    steps[:, 0] = np.where(starts, FIRST, 0) | np.where(ends, LAST, 0)
    key = np.where(d.active, np.maximum(d.states, 0) * M + np.arange(M)[None, :], -1)
    visited, row = np.unique(key[d.active], return_inverse=True)
    rows = np.full((T, M), -1, dtype=np.int64)
    rows[d.active] = row.reshape(-1) * A
    steps[:, 1 : 1 + M] = rows
    steps[:, 1 + M :] = np.where(d.active, d.actions, -1)
    rewards = np.empty((T, 1 + M))
    rewards[:, 0] = d.reward
    rewards[:, 1:] = d.module_rewards
    return steps, rewards, max(1, visited.shape[0])


def make_dims(credit: int, shared: bool, terminal: bool, reset_each: bool, n_rows: int, A: int,
              n_actions: np.ndarray) -> np.ndarray:
    """The ``dims`` array of the kernels."""
    head = [credit, int(shared), int(terminal), int(reset_each), n_rows, A]
    return np.array(head + [int(n) for n in n_actions], dtype=np.int64)


@njit(cache=True, nogil=True, inline="always")
def settings_from(theta, layout, base):
    """The settings at ``theta``: ``theta[layout[j]]``, or ``base[j]`` where ``layout[j]`` is
    -1 (the agent's ``HP_*`` order, then ``GAMMA``; a bandit variant's ``S_*`` order)."""
    hp = np.empty(layout.shape[0])
    for j in range(layout.shape[0]):
        hp[j] = theta[layout[j]] if layout[j] >= 0 else base[j]
    return hp


@njit(cache=True, nogil=True, inline="always")
def unit_rows(which, layout, n_params):
    """``units[j, k] = 1`` when requested parameter ``k`` is setting ``j`` (forward-mode seeds)."""
    K = which.shape[0]
    units = np.zeros((N_SETTINGS, K))
    for k in range(K):
        if which[k] < 0 or which[k] >= n_params:
            raise ValueError("loglik_grad: a position in `which` is outside the parameter vector")
        for j in range(N_SETTINGS):
            if layout[j] >= 0 and layout[j] == which[k]:
                units[j, k] = 1.0
    return units


@njit(cache=True, nogil=True)
def replay_loglik_grad(theta, which, layout, base, dims, steps, rewards, logp_out, grad_out):
    """Log-likelihood of one subject's actions and its gradient wrt ``theta[which]``.

    ``grad_out`` (size ``K``) receives the gradient; ``logp_out`` (size ``T``,
    or 0 to skip) each step's log-probability. Returns the log-likelihood.
    """
    hp = settings_from(theta, layout, base)
    alpha, beta, tau = hp[HP_ALPHA], hp[HP_BETA], hp[HP_TAU]
    sigma2, qn, gam = hp[HP_SIGMA_OBS2], hp[HP_Q], hp[GAMMA]
    units = unit_rows(which, layout, theta.shape[0])
    d_alpha, d_beta, d_tau = units[HP_ALPHA], units[HP_BETA], units[HP_TAU]
    d_sigma2, d_qn, d_gam = units[HP_SIGMA_OBS2], units[HP_Q], units[GAMMA]
    credit, shared = dims[D_CREDIT], dims[D_SHARED] == 1
    terminal, reset_each = dims[D_TERMINAL] == 1, dims[D_RESET] == 1
    A = dims[D_A]
    T = steps.shape[0]
    M = (steps.shape[1] - 1) // 2
    K = which.shape[0]
    n = dims[D_ROWS] * A
    Q, R, P = np.empty(n), np.empty(n), np.empty(n)
    dQ, dR, dP = np.empty((n, K)), np.empty((n, K)), np.empty((n, K))
    pend = np.full(M, -1, dtype=np.int64)
    here = np.empty(M, dtype=np.int64)
    u, p = np.empty(A), np.empty(A)
    du = np.empty((A, K))
    scratch, scratch2, db = np.empty(K), np.empty(K), np.empty(K)
    for k in range(K):
        grad_out[k] = 0.0
    total = 0.0
    keep_logp = logp_out.shape[0] == T
    for t in range(T):
        flags = steps[t, 0]
        if t == 0 or (reset_each and (flags & FIRST) != 0):
            Q[:] = hp[HP_Q0]
            R[:] = hp[HP_R0]
            P[:] = hp[HP_P0]
            for e in range(n):
                for k in range(K):
                    dQ[e, k] = units[HP_Q0, k]
                    dR[e, k] = units[HP_R0, k]
                    dP[e, k] = units[HP_P0, k]
            pend[:] = -1
        for i in range(M):
            row = steps[t, 1 + i]
            here[i] = row + steps[t, 1 + M + i] if row >= 0 else -1

        # 1. eq. 10: the action(s)' log-probability and its derivative
        lp = 0.0
        for i in range(M):
            if here[i] < 0:
                continue
            nA = dims[D_NACT + i]
            for a in range(nA):
                u[a] = 0.0
                for k in range(K):
                    du[a, k] = 0.0
            lo, hi = (0, M) if shared else (i, i + 1)
            for j in range(lo, hi):
                if here[j] >= 0:
                    row = steps[t, 1 + j]
                    for a in range(nA):
                        u[a] += Q[row + a]
                        for k in range(K):
                            du[a, k] += dQ[row + a, k]
            top = -np.inf
            for a in range(nA):
                u[a] /= tau
                for k in range(K):
                    du[a, k] = (du[a, k] - d_tau[k] * u[a]) / tau
                if u[a] > top:
                    top = u[a]
            z = 0.0
            for a in range(nA):
                p[a] = np.exp(u[a] - top)
                z += p[a]
            chosen = steps[t, 1 + M + i]
            lp += u[chosen] - top - np.log(z)
            for k in range(K):
                mean = 0.0
                for a in range(nA):
                    mean += p[a] * du[a, k]
                grad_out[k] += du[chosen, k] - mean / z
            if shared:
                break
        if keep_logp:
            logp_out[t] = lp
        total += lp

        # 2. eqs. 17-18: complete each active module's pending SARSA update
        for i in range(M):
            if here[i] >= 0 and pend[i] >= 0:
                e, nxt = pend[i], here[i]
                target = R[e] + gam * Q[nxt]
                for k in range(K):
                    d_target = dR[e, k] + d_gam[k] * Q[nxt] + gam * dQ[nxt, k]
                    dQ[e, k] += d_alpha[k] * (target - Q[e]) + alpha * (d_target - dQ[e, k])
                Q[e] += alpha * (target - Q[e])
                pend[i] = -1

        # 3. eqs. 14-16, 20: credit assignment, one prediction error for all
        G = rewards[t, 0]
        if credit == CREDIT_FIXED or credit == CREDIT_VARIANCE:
            pred, psum = 0.0, 0.0
            for k in range(K):
                scratch[k] = 0.0  # d pred
                scratch2[k] = 0.0  # d psum
            for i in range(M):
                e = here[i]
                if e >= 0:
                    pred += R[e]
                    psum += P[e]
                    for k in range(K):
                        scratch[k] += dR[e, k]
                        scratch2[k] += dP[e, k]
            delta = G - pred
            for i in range(M):
                e = here[i]
                if e < 0:
                    continue
                if credit == CREDIT_FIXED:
                    for k in range(K):
                        dR[e, k] += d_beta[k] * delta - beta * scratch[k]
                    R[e] += beta * delta
                    continue
                denom = psum + sigma2
                if denom > 0.0:
                    b = P[e] / denom
                    for k in range(K):
                        db[k] = dP[e, k] / denom - P[e] * (scratch2[k] + d_sigma2[k]) / denom**2
                else:
                    b = 0.0
                    for k in range(K):
                        db[k] = 0.0
                for k in range(K):
                    dR[e, k] += db[k] * delta - b * scratch[k]
                    dP[e, k] = -db[k] * P[e] + (1.0 - b) * dP[e, k] + d_qn[k]
                R[e] += b * delta
                P[e] = (1.0 - b) * P[e] + qn
        else:
            for i in range(M):
                e = here[i]
                if e < 0:
                    continue
                target = G if credit == CREDIT_NOISE else rewards[t, 1 + i]
                for k in range(K):
                    dR[e, k] = d_beta[k] * (target - R[e]) + (1.0 - beta) * dR[e, k]
                R[e] += beta * (target - R[e])

        # 4. the step's (s, a) becomes pending, or is completed at once
        done = gam == 0.0 or (terminal and (flags & LAST) != 0)
        for i in range(M):
            e = here[i]
            if e < 0:
                continue
            if done:
                for k in range(K):
                    dQ[e, k] += d_alpha[k] * (R[e] - Q[e]) + alpha * (dR[e, k] - dQ[e, k])
                Q[e] += alpha * (R[e] - Q[e])
            else:
                pend[i] = e
    return total


@njit(cache=True, nogil=True)
def replay_loglik_rows(thetas, layout, base, dims, steps, rewards):
    """The log-likelihood alone (no parameter carried) at each row of ``thetas``."""
    none = np.empty(0, dtype=np.int64)
    no_logp, no_grad = np.empty(0), np.empty(0)
    out = np.empty(thetas.shape[0])
    for r in range(thetas.shape[0]):
        out[r] = replay_loglik_grad(
            thetas[r], none, layout, base, dims, steps, rewards, no_logp, no_grad
        )
    return out
