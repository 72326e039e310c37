"""Plain-numpy reference of :mod:`modfit.kernels.expert_grad`, written as the equations.

Parameter order of every gradient: ``(w_1..w_M, gamma_1..gamma_M, kappa[, nu])``;
``nu`` is present when ``nu`` is given. Every entry is computed here (no ``need``).
"""

from __future__ import annotations

import numpy as np
from scipy.special import logsumexp, softmax

from modfit.kernels.reference.expert import turn_term, utilities


def utility_gradients(w, gamma, sign, kappa, D, active, turns_deg, nu=None) -> np.ndarray:
    """``dU[T, A, P]``: the derivative of each utility by each parameter."""
    T, M, A = D.shape
    present = ~np.isnan(D) & active[:, :, None]
    unit = np.where(present, np.power(gamma[None, :, None], np.nan_to_num(D)), 0.0)
    d_w = sign[None, :, None] * unit  # dU/dw_m, [T, M, A]
    d_gamma = (w * sign)[None, :, None] * np.nan_to_num(D) * unit / gamma[None, :, None]
    cos = np.cos(np.radians(turns_deg))
    d_kappa = np.broadcast_to(turn_term(turns_deg, nu), (T, A))
    columns = [d_w.transpose(0, 2, 1), d_gamma.transpose(0, 2, 1), d_kappa[:, :, None]]
    if nu is not None:
        d_nu = kappa * (cos - 1.0) * turn_term(turns_deg, nu)
        columns.append(np.broadcast_to(d_nu, (T, A))[:, :, None])
    return np.concatenate(columns, axis=2)


def step_logp_grad(U, dU, actions) -> tuple[np.ndarray, np.ndarray]:
    """Per-step ``log p(a_t)`` and its gradient ``dU[t, a_t] - sum_a p_t(a) dU[t, a]``."""
    rows = np.arange(len(actions))
    logp = U[rows, actions] - logsumexp(U, axis=1)
    expected = np.einsum("ta,tap->tp", softmax(U, axis=1), dU)
    return logp, dU[rows, actions] - expected


def loglik_grad(w, gamma, sign, kappa, D, active, turns_deg, actions, nu=None):
    """Total log-likelihood of the observed actions and its gradient (given active sets)."""
    U = utilities(w, gamma, sign, kappa, D, active, turns_deg, nu)
    dU = utility_gradients(w, gamma, sign, kappa, D, active, turns_deg, nu)
    logp, g = step_logp_grad(U, dU, actions)
    return logp.sum(), g.sum(axis=0)


def latent_loglik_grad(
    w, gamma, sign, kappa, D, sets, turns_deg, actions, episode, log_prior, nu=None
):
    """Marginal log-likelihood over each episode's active set and its gradient.

    ``ll = sum_e logsumexp_z(L[e, z] + log_prior_z)``; the gradient is
    ``sum_e sum_z post[e, z] * dL[e, z]``.
    """
    n_ep = int(episode.max()) + 1
    Z = len(sets)
    L, dL = np.zeros((n_ep, Z)), None
    for z, s in enumerate(sets):
        act = np.broadcast_to(np.asarray(s, bool), (D.shape[0], D.shape[1]))
        U = utilities(w, gamma, sign, kappa, D, act, turns_deg, nu)
        dU = utility_gradients(w, gamma, sign, kappa, D, act, turns_deg, nu)
        logp, g = step_logp_grad(U, dU, actions)
        if dL is None:
            dL = np.zeros((n_ep, Z, g.shape[1]))
        np.add.at(L[:, z], episode, logp)
        np.add.at(dL[:, z, :], episode, g)
    joint = L + log_prior[None, :]
    post = softmax(joint, axis=1)
    return logsumexp(joint, axis=1).sum(), np.einsum("ez,ezp->p", post, dL)


def unit_values_grad(next_state, reach, terminal, gamma, tol=1e-10, max_iter=10000):
    """Value iteration with its derivative by ``gamma``, both vectorised.

    ``Q = reach + gamma (1 - terminal) V[next]``,
    ``dQ = (1 - terminal) (V[next] + gamma dV[next])``, ``V`` and ``dV`` read at
    each state's first greedy action.
    """
    S = next_state.shape[0]
    Q, dQ = np.zeros(next_state.shape), np.zeros(next_state.shape)
    go_on = ~terminal
    for _ in range(max_iter):
        best = Q.argmax(axis=1)
        V, dV = Q[np.arange(S), best], dQ[np.arange(S), best]
        new = reach + gamma * np.where(go_on, V[next_state], 0.0)
        dQ = np.where(go_on, V[next_state] + gamma * dV[next_state], 0.0)
        done = np.abs(new - Q).max() < tol
        Q = new
        if done:
            break
    return Q, dQ


def table_loglik_grad(w, sign, kappa, Qunit, dQunit, states, active, turns_deg, actions):
    """Log-likelihood with tabular values and its gradient (``dQunit[m] = dQunit_m/dgamma_m``)."""
    T, M = states.shape
    A = Qunit.shape[2]
    cos = np.cos(np.radians(turns_deg))
    on = active.astype(float)[:, :, None]
    unit = np.stack([Qunit[m][states[:, m]] for m in range(M)], axis=1) * on  # [T, M, A]
    d_unit = np.stack([dQunit[m][states[:, m]] for m in range(M)], axis=1) * on
    U = kappa * cos[None, :] + np.einsum("m,tma->ta", w * sign, unit)
    dU = np.concatenate(
        [
            (sign[None, :, None] * unit).transpose(0, 2, 1),
            ((w * sign)[None, :, None] * d_unit).transpose(0, 2, 1),
            np.broadcast_to(cos, (T, A))[:, :, None],
        ],
        axis=2,
    )
    logp, g = step_logp_grad(U, dU, actions)
    return logp.sum(), g.sum(axis=0)
