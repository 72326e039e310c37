"""Compiled likelihood of the expert (non-learning) modular model, MODEL.md section 6.

Utility of candidate action ``a`` at step ``t``::

    U[t, a] = sum_{m active} w_m * u_m * gamma_m ** D[t, m, a] + kappa * cos(turn_a)

with ``D`` the module's distance to its object after the action (NaN when
the module has no object: no contribution), ``u_m = +1`` (approach) or ``-1``
(avoid), and ``kappa`` a heading-persistence weight. The kernels take the
persistence term per unit ``kappa`` as a vector ``costurn[a]``: ``cos(turn_a)``,
or the von Mises bump ``exp(nu * (cos(turn_a) - 1))`` of ``walkway-expert-vm``.
``P(a) = softmax(U)``: the temperature is fixed at 1, so weights are in units of the temperature
(the identifiability convention). The plain-Python reference of each kernel is
in :mod:`modfit.kernels.reference.expert`.

The likelihood kernels read the module powers ``G = gamma ** D`` computed once
per parameter vector by :func:`module_powers` (``powers_*``), so a caller that
holds the discounts fixed can reuse them; ``expert_step_logp`` and
``latent_episode_loglik`` compute them first.
"""

from __future__ import annotations

import numpy as np

from modfit.kernels.jit import njit


@njit(cache=True, nogil=True)
def module_powers(log_gamma, D, G):
    """``G[t, m, a] = gamma_m ** D[t, m, a]``, 0 where the module has no object (NaN)."""
    T, M, A = D.shape
    for t in range(T):
        for m in range(M):
            for a in range(A):
                d = D[t, m, a]
                G[t, m, a] = np.exp(d * log_gamma[m]) if d == d else 0.0


@njit(cache=True, nogil=True, inline="always")
def utilities_at(w, sign, kappa, G, t, active_t, costurn, out):
    """``out[a] = kappa * costurn[a] + sum_{m active} w_m u_m G[t, m, a]``."""
    A = out.shape[0]
    for a in range(A):
        out[a] = kappa * costurn[a]
    for m in range(G.shape[1]):
        if active_t[m]:
            c = w[m] * sign[m]
            for a in range(A):
                out[a] += c * G[t, m, a]


@njit(cache=True, nogil=True)
def expert_utilities(w, log_gamma, sign, kappa, D, active_t, costurn, t, out):
    """``U[t, :]`` into ``out`` (one step, as the simulator needs it)."""
    G = np.empty((1, D.shape[1], D.shape[2]))
    module_powers(log_gamma, D[t : t + 1], G)
    utilities_at(w, sign, kappa, G, 0, active_t, costurn, out)


@njit(cache=True, nogil=True, inline="always")
def _logsumexp(u):
    m = u[0]
    for a in range(1, u.shape[0]):
        if u[a] > m:
            m = u[a]
    s = 0.0
    for a in range(u.shape[0]):
        s += np.exp(u[a] - m)
    return m + np.log(s)


@njit(cache=True, nogil=True)
def powers_step_logp(w, sign, kappa, G, active, costurn, actions, logp_out):
    """Per-step log-probability of the observed actions from the powers ``G``; their sum."""
    T = G.shape[0]
    u = np.empty(G.shape[2])
    total = 0.0
    for t in range(T):
        utilities_at(w, sign, kappa, G, t, active[t], costurn, u)
        lp = u[actions[t]] - _logsumexp(u)
        logp_out[t] = lp
        total += lp
    return total


@njit(cache=True, nogil=True)
def expert_step_logp(w, log_gamma, sign, kappa, D, active, costurn, actions, logp_out):
    """Per-step log-probability of the observed actions; returns their sum."""
    G = np.empty(D.shape)
    module_powers(log_gamma, D, G)
    return powers_step_logp(w, sign, kappa, G, active, costurn, actions, logp_out)


@njit(cache=True, nogil=True)
def powers_episode_loglik(w, sign, kappa, G, sets, costurn, actions, episode, n_ep):
    """``L[e, z]``: log-likelihood of episode ``e``'s actions if set ``z`` were active."""
    T = G.shape[0]
    Z = sets.shape[0]
    L = np.zeros((n_ep, Z))
    u = np.empty(G.shape[2])
    for z in range(Z):
        for t in range(T):
            utilities_at(w, sign, kappa, G, t, sets[z], costurn, u)
            L[episode[t], z] += u[actions[t]] - _logsumexp(u)
    return L


@njit(cache=True, nogil=True)
def latent_episode_loglik(w, log_gamma, sign, kappa, D, sets, costurn, actions, episode, n_ep):
    """``L[e, z]`` from the distances (see :func:`powers_episode_loglik`)."""
    G = np.empty(D.shape)
    module_powers(log_gamma, D, G)
    return powers_episode_loglik(w, sign, kappa, G, sets, costurn, actions, episode, n_ep)


def latent_loglik(L: np.ndarray, log_prior: np.ndarray) -> tuple[float, np.ndarray]:
    """Marginal log-likelihood over active sets and the per-episode posterior."""
    joint = L + log_prior[None, :]
    top = joint.max(axis=1, keepdims=True)
    norm = top[:, 0] + np.log(np.exp(joint - top).sum(axis=1))
    return float(norm.sum()), np.exp(joint - norm[:, None])


@njit(cache=True, nogil=True)
def unit_values(next_state, reach, terminal, gamma, tol, max_iter):
    """``Qunit[S, A]`` of one module's discretised MDP by value iteration.

    ``reach[s, a]`` is the unit reward of the transition, ``next_state[s, a]``
    its (deterministic) next state, ``terminal[s, a]`` whether it ends the
    module's task (an object picked up or hit).
    """
    S, A = next_state.shape
    Q = np.zeros((S, A))
    V = np.zeros(S)
    for _ in range(max_iter):
        delta = 0.0
        for s in range(S):
            for a in range(A):
                q = reach[s, a]
                if not terminal[s, a]:
                    q += gamma * V[next_state[s, a]]
                d = abs(q - Q[s, a])
                if d > delta:
                    delta = d
                Q[s, a] = q
        for s in range(S):
            best = Q[s, 0]
            for a in range(1, A):
                if Q[s, a] > best:
                    best = Q[s, a]
            V[s] = best
        if delta < tol:
            break
    return Q


@njit(cache=True, nogil=True, inline="always")
def table_utilities_at(w, sign, kappa, Qunit, states, t, active_t, costurn, out):
    """``out[a] = kappa * costurn[a] + sum_{m active} w_m u_m Qunit[m, states[t, m], a]``."""
    A = out.shape[0]
    for a in range(A):
        out[a] = kappa * costurn[a]
    for m in range(states.shape[1]):
        if active_t[m]:
            c = w[m] * sign[m]
            s = states[t, m]
            for a in range(A):
                out[a] += c * Qunit[m, s, a]


@njit(cache=True, nogil=True)
def expert_table_logp(w, sign, kappa, Qunit, states, active, costurn, actions, logp_out):
    """Per-step log-probability with tabular module values ``Qunit[M, S, A]``."""
    T = states.shape[0]
    u = np.empty(Qunit.shape[2])
    total = 0.0
    for t in range(T):
        table_utilities_at(w, sign, kappa, Qunit, states, t, active[t], costurn, u)
        lp = u[actions[t]] - _logsumexp(u)
        logp_out[t] = lp
        total += lp
    return total
