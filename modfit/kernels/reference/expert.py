"""Plain-numpy reference of :mod:`modfit.kernels.expert`, written as the equations."""

from __future__ import annotations

import numpy as np
from scipy.special import logsumexp


def turn_term(turns_deg, nu=None) -> np.ndarray:
    """Persistence per unit kappa: ``cos(turn)``, or ``exp(nu (cos(turn) - 1))`` given ``nu``."""
    c = np.cos(np.radians(turns_deg))
    return c if nu is None else np.exp(nu * (c - 1.0))


def utilities(w, gamma, sign, kappa, D, active, turns_deg, nu=None) -> np.ndarray:
    """``U[T, A] = sum_m active * w_m u_m gamma_m ** D + kappa * turn_term(turn)``."""
    unit = sign[None, :, None] * np.power(gamma[None, :, None], D)  # Qunit_m(s, a)
    unit = np.where(np.isnan(D), 0.0, unit)
    weighted = (w[None, :, None] * unit * active[:, :, None]).sum(axis=1)
    return weighted + kappa * turn_term(turns_deg, nu)[None, :]


def step_logp(w, gamma, sign, kappa, D, active, turns_deg, actions, nu=None) -> np.ndarray:
    U = utilities(w, gamma, sign, kappa, D, active, turns_deg, nu)
    return U[np.arange(len(actions)), actions] - logsumexp(U, axis=1)


def latent_episode_loglik(w, gamma, sign, kappa, D, sets, turns_deg, actions, episode, nu=None):
    n_ep = int(episode.max()) + 1
    L = np.zeros((n_ep, len(sets)))
    for z, s in enumerate(sets):
        act = np.broadcast_to(np.asarray(s, bool), (D.shape[0], D.shape[1]))
        lp = step_logp(w, gamma, sign, kappa, D, act, turns_deg, actions, nu)
        np.add.at(L[:, z], episode, lp)
    return L


def unit_values(next_state, reach, terminal, gamma, tol=1e-10, max_iter=10000):
    """Value iteration, vectorised: ``Q = reach + gamma * (1 - terminal) * V[next]``."""
    Q = np.zeros(next_state.shape)
    for _ in range(max_iter):
        V = Q.max(axis=1)
        new = reach + gamma * np.where(terminal, 0.0, V[next_state])
        done = np.abs(new - Q).max() < tol
        Q = new
        if done:
            break
    return Q


def table_step_logp(w, sign, kappa, Qunit, states, active, turns_deg, actions) -> np.ndarray:
    M = states.shape[1]
    U = kappa * np.cos(np.radians(turns_deg))[None, :] + sum(
        (w[m] * sign[m] * active[:, m])[:, None] * Qunit[m][states[:, m]] for m in range(M)
    )
    return U[np.arange(len(actions)), actions] - logsumexp(U, axis=1)
