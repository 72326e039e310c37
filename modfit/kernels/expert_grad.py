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
from numba import njit

from modfit.kernels.expert import _logsumexp, table_utilities_at, utilities_at


@njit(cache=True, nogil=True)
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
def _add_persistence_grad(kappa, costurn, dcost, M, need, prob, action, grad):
    """The kappa and nu terms of ``d log p(action) / dtheta``."""
    A = prob.shape[0]
    if need[2 * M]:
        expected = 0.0
        for a in range(A):
            expected += prob[a] * costurn[a]
        grad[2 * M] += costurn[action] - expected
    if need.shape[0] > 2 * M + 1 and need[2 * M + 1]:
        expected = 0.0
        for a in range(A):
            expected += prob[a] * dcost[a]
        grad[2 * M + 1] += kappa * (dcost[action] - expected)


@njit(cache=True, nogil=True)
def add_step_grad(w, log_gamma, sign, kappa, D, G, t, active_t, costurn, dcost, need, prob,
                  action, grad):
    """Add step ``t``'s ``d log p(action) / dtheta = dU[action] - sum_a p(a) dU[a]`` to ``grad``.

    ``prob`` is the step's softmax; ``G`` the powers ``gamma ** D``
    (:func:`modfit.kernels.expert.module_powers`), 0 where the module has no object.
    """
    M = D.shape[1]
    A = D.shape[2]
    _add_persistence_grad(kappa, costurn, dcost, M, need, prob, action, grad)
    for m in range(M):
        if active_t[m]:
            if need[m]:  # dU/dw_m = u_m G
                expected = 0.0
                for a in range(A):
                    expected += prob[a] * G[t, m, a]
                grad[m] += sign[m] * (G[t, m, action] - expected)
            if need[M + m]:  # dU/dgamma_m = w_m u_m D G / gamma_m
                expected = 0.0
                for a in range(A):
                    if G[t, m, a] != 0.0:
                        expected += prob[a] * D[t, m, a] * G[t, m, a]
                own = D[t, m, action] * G[t, m, action] if G[t, m, action] != 0.0 else 0.0
                grad[M + m] += w[m] * sign[m] * np.exp(-log_gamma[m]) * (own - expected)


@njit(cache=True, nogil=True)
def expert_loglik_grad(w, log_gamma, sign, kappa, D, G, active, costurn, dcost, actions, need):
    """Log-likelihood of the observed actions (given active sets) and its gradient."""
    T, M, A = D.shape
    u = np.empty(A)
    prob = np.empty(A)
    grad = np.zeros(need.shape[0])
    total = 0.0
    for t in range(T):
        utilities_at(w, sign, kappa, G, t, active[t], costurn, u)
        total += u[actions[t]] - _softmax(u, prob)
        add_step_grad(
            w, log_gamma, sign, kappa, D, G, t, active[t], costurn, dcost, need, prob,
            actions[t], grad,
        )
    return total, grad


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
    T, M, A = D.shape
    Z = sets.shape[0]
    P = need.shape[0]
    L = np.zeros((n_ep, Z))
    dL = np.zeros((n_ep, Z, P))
    u = np.empty(A)
    prob = np.empty(A)
    for z in range(Z):
        for t in range(T):
            e = episode[t]
            utilities_at(w, sign, kappa, G, t, sets[z], costurn, u)
            L[e, z] += u[actions[t]] - _softmax(u, prob)
            add_step_grad(
                w, log_gamma, sign, kappa, D, G, t, sets[z], costurn, dcost, need, prob,
                actions[t], dL[e, z],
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
                grad[k] += post * dL[e, z, k]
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
    grad = np.zeros(need.shape[0])
    total = 0.0
    for t in range(T):
        table_utilities_at(w, sign, kappa, Qunit, states, t, active[t], costurn, u)
        action = actions[t]
        total += u[action] - _softmax(u, prob)
        _add_persistence_grad(kappa, costurn, dcost, M, need, prob, action, grad)
        for m in range(M):
            if active[t, m]:
                s = states[t, m]
                if need[m]:
                    expected = 0.0
                    for a in range(A):
                        expected += prob[a] * Qunit[m, s, a]
                    grad[m] += sign[m] * (Qunit[m, s, action] - expected)
                if need[M + m]:
                    expected = 0.0
                    for a in range(A):
                        expected += prob[a] * dQunit[m, s, a]
                    grad[M + m] += w[m] * sign[m] * (dQunit[m, s, action] - expected)
    return total, grad
