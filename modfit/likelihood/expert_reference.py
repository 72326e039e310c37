"""Plain-numpy reference of :mod:`modfit.likelihood.expert`, written as the equations."""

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
