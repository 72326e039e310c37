"""Compiled log-likelihoods of the expert walkers with their exact gradients, in one pass.

The utility of candidate action ``a`` at step ``t`` is the one of
:mod:`modfit.kernels.expert`::

    U[t, a] = sum_{m active} w_m * u_m * gamma_m ** D[t, m, a] + kappa * h(turn_a)

with ``h = cos(turn)``, or the von Mises bump ``exp(nu * (cos(turn) - 1))``.
Its derivatives are

    dU/dw_m     = u_m * gamma_m ** D
    dU/dgamma_m = w_m * u_m * D * gamma_m ** D / gamma_m
    dU/dkappa   = h(turn_a)
    dU/dnu      = kappa * (cos(turn_a) - 1) * h(turn_a)

and a step's log-probability ``log p(a*) = U[a*] - logsumexp(U)`` has the
derivative ``dU[a*] - sum_a p(a) dU[a]``.

Gradients are over the full parameter vector in declared order
``(w_1..w_M, gamma_1..gamma_M, kappa[, nu])`` (``P`` entries); ``need[k]``
says which entries to compute (the others stay 0). ``dcost[a]`` is
``dh/dnu`` per unit ``kappa``; it is read only when ``P = 2M + 2``. The
closed-form kernels read the powers ``G = gamma ** D`` from
:func:`modfit.kernels.expert.module_powers` beside the distances ``D``.

The latent mixture's gradient is the posterior-weighted sum of each candidate
set's gradient, episode by episode. With tabular values (value iteration,
``walkway-expert-vi``) ``dQunit/dgamma`` is carried forward through the
iterations beside ``Qunit`` (:func:`unit_values_grad`), so it is the exact
derivative of the values the likelihood uses. The plain-numpy reference of each
kernel is in :mod:`modfit.kernels.reference.expert_grad`.
"""

from __future__ import annotations

import numpy as np

from modfit.kernels.expert import _logsumexp, table_utilities_at, utilities_at
from modfit.kernels.jit import njit


@njit(cache=True, nogil=True, inline="always")
def _softmax(u, prob):
    """``prob = softmax(u)``; returns ``logsumexp(u)``."""
    A = u.shape[0]
    top = u[0]
    for a in range(1, A):
        if u[a] > top:
            top = u[a]
    total = 0.0
    for a in range(A):
        prob[a] = np.exp(u[a] - top)
        total += prob[a]
    inv = 1.0 / total
    for a in range(A):
        prob[a] *= inv
    return top + np.log(total)


@njit(cache=True, nogil=True)
def episode_loglik_grad(
    w, log_gamma, sign, kappa, D, G, act, per_step, n_passes, costurn, dcost, actions, episode,
    n_ep, need,
):
    """``L[e, z]`` and ``dL[e * Z + z, k]``: episode ``e``'s log-likelihood in pass ``z``, and
    its derivative by ``theta_k`` (needed ``k``).

    Pass ``z`` reads step ``t``'s active modules from ``act[t]`` (``per_step``: the
    log's sets, one pass) or ``act[z]`` (a candidate set of the latent model). ``G``
    holds the powers ``gamma ** D`` (:func:`modfit.kernels.expert.module_powers`), 0
    where the module has no object. Each step adds
    ``d log p(a*) = dU[a*] - sum_a p(a) dU[a]``, the derivatives ``dU`` written out
    in the loop (a helper call per step costs more than its arithmetic).
    """
    T, M, A = D.shape
    Z = n_passes
    P = need.shape[0]
    inv_gamma = np.exp(-log_gamma)
    L = np.zeros((n_ep, Z))
    dL = np.zeros((n_ep * Z, P))
    u = np.empty(A)
    prob = np.empty(A)
    for z in range(Z):
        for t in range(T):
            r = t if per_step else z
            row = episode[t] * Z + z
            action = actions[t]
            utilities_at(w, sign, kappa, G, t, act[r], costurn, u)
            L[episode[t], z] += u[action] - _softmax(u, prob)
            if need[2 * M]:  # dU/dkappa = h(turn)
                expected = 0.0
                for a in range(A):
                    expected += prob[a] * costurn[a]
                dL[row, 2 * M] += costurn[action] - expected
            if P > 2 * M + 1 and need[2 * M + 1]:  # dU/dnu = kappa dh/dnu
                expected = 0.0
                for a in range(A):
                    expected += prob[a] * dcost[a]
                dL[row, 2 * M + 1] += kappa * (dcost[action] - expected)
            for m in range(M):
                if not act[r, m]:
                    continue
                if need[m]:  # dU/dw_m = u_m G
                    expected = 0.0
                    for a in range(A):
                        expected += prob[a] * G[t, m, a]
                    dL[row, m] += sign[m] * (G[t, m, action] - expected)
                if need[M + m]:  # dU/dgamma_m = w_m u_m D G / gamma_m
                    expected = 0.0
                    for a in range(A):
                        if G[t, m, a] != 0.0:
                            expected += prob[a] * D[t, m, a] * G[t, m, a]
                    own = D[t, m, action] * G[t, m, action] if G[t, m, action] != 0.0 else 0.0
                    dL[row, M + m] += w[m] * sign[m] * inv_gamma[m] * (own - expected)
    return L, dL


@njit(cache=True, nogil=True)
def expert_loglik_grad(
    w, log_gamma, sign, kappa, D, G, active, costurn, dcost, actions, episode, n_ep, need
):
    """Log-likelihood of the observed actions (the log's active sets) and its gradient."""
    L, dL = episode_loglik_grad(
        w, log_gamma, sign, kappa, D, G, active, True, 1, costurn, dcost, actions, episode,
        n_ep, need,
    )
    grad = np.zeros(need.shape[0])
    for e in range(n_ep):
        for k in range(need.shape[0]):
            grad[k] += dL[e, k]
    return L.sum(), grad


@njit(cache=True, nogil=True)
def latent_loglik_grad(
    w, log_gamma, sign, kappa, D, G, sets, costurn, dcost, actions, episode, n_ep, log_prior,
    need,
):
    """Marginal log-likelihood over each episode's active set, and its gradient.

    ``ll = sum_e log sum_z prior_z exp(L[e, z])`` with ``L[e, z]`` episode
    ``e``'s log-likelihood under set ``z``; its gradient is
    ``sum_e sum_z post[e, z] dL[e, z]``, the posterior computed from the
    max-shifted joint (stable for very negative ``L``).
    """
    Z = sets.shape[0]
    P = need.shape[0]
    L, dL = episode_loglik_grad(
        w, log_gamma, sign, kappa, D, G, sets, False, Z, costurn, dcost, actions, episode,
        n_ep, need,
    )
    total = 0.0
    grad = np.zeros(P)
    joint = np.empty(Z)
    for e in range(n_ep):
        for z in range(Z):
            joint[z] = L[e, z] + log_prior[z]
        norm = _logsumexp(joint)
        total += norm
        for z in range(Z):
            post = np.exp(joint[z] - norm)
            for k in range(P):
                grad[k] += post * dL[e * Z + z, k]
    return total, grad


@njit(cache=True, nogil=True)
def unit_values_grad(next_state, reach, terminal, gamma, tol, max_iter):
    """``(Qunit[S, A], dQunit/dgamma[S, A])``: value iteration with forward-mode sensitivity.

    The same iterations, order and stopping rule as
    :func:`modfit.kernels.expert.unit_values` (so ``Qunit`` is identical);
    ``dQ = (1 - terminal) * (V[next] + gamma * dV[next])`` with ``dV[s]`` the
    sensitivity of the greedy action (the first maximum), updated beside ``Q``.
    """
    S, A = next_state.shape
    Q = np.zeros((S, A))
    dQ = np.zeros((S, A))
    V = np.zeros(S)
    dV = np.zeros(S)
    for _ in range(max_iter):
        delta = 0.0
        for s in range(S):
            for a in range(A):
                q = reach[s, a]
                dq = 0.0
                if not terminal[s, a]:
                    n = next_state[s, a]
                    q += gamma * V[n]
                    dq = V[n] + gamma * dV[n]
                d = abs(q - Q[s, a])
                if d > delta:
                    delta = d
                Q[s, a] = q
                dQ[s, a] = dq
        for s in range(S):
            best = 0
            for a in range(1, A):
                if Q[s, a] > Q[s, best]:
                    best = a
            V[s] = Q[s, best]
            dV[s] = dQ[s, best]
        if delta < tol:
            break
    return Q, dQ


@njit(cache=True, nogil=True)
def expert_table_loglik_grad(
    w, sign, kappa, Qunit, dQunit, states, active, costurn, dcost, actions, need
):
    """Log-likelihood with tabular module values ``Qunit[M, S, A]`` and its gradient.

    ``dQunit[m]`` is ``dQunit[m] / dgamma_m`` (read only where ``need``):
    ``dU/dw_m = u_m Qunit_m``, ``dU/dgamma_m = w_m u_m dQunit_m``.
    """
    T, M = states.shape
    A = Qunit.shape[2]
    u = np.empty(A)
    prob = np.empty(A)
    grad = np.zeros((1, need.shape[0]))
    total = 0.0
    for t in range(T):
        table_utilities_at(w, sign, kappa, Qunit, states, t, active[t], costurn, u)
        action = actions[t]
        total += u[action] - _softmax(u, prob)
        if need[2 * M]:  # dU/dkappa = h(turn)
            expected = 0.0
            for a in range(A):
                expected += prob[a] * costurn[a]
            grad[0, 2 * M] += costurn[action] - expected
        if need.shape[0] > 2 * M + 1 and need[2 * M + 1]:  # dU/dnu = kappa dh/dnu
            expected = 0.0
            for a in range(A):
                expected += prob[a] * dcost[a]
            grad[0, 2 * M + 1] += kappa * (dcost[action] - expected)
        for m in range(M):
            if active[t, m]:
                s = states[t, m]
                if need[m]:
                    expected = 0.0
                    for a in range(A):
                        expected += prob[a] * Qunit[m, s, a]
                    grad[0, m] += sign[m] * (Qunit[m, s, action] - expected)
                if need[M + m]:
                    expected = 0.0
                    for a in range(A):
                        expected += prob[a] * dQunit[m, s, a]
                    grad[0, M + m] += w[m] * sign[m] * (dQunit[m, s, action] - expected)
    return total, grad[0]
