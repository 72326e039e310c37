"""Compiled drifting Bernoulli payoffs (:mod:`modfit.tasks.bandit`, :mod:`modfit.tasks.bimanual`).

World: ``(probs float64 [K], offsets int64 [M], floats float64 [3] =
(drift s.d., lower bound, upper bound))``. Module ``j``'s action ``a``
chooses option ``offsets[j] + a`` (the bandit: one module, offset 0; the
bimanual task: two hands, offsets 0 and 2). Every module has the one state 0.
"""

from __future__ import annotations

import numpy as np

from modfit.kernels.episode import episode_loop
from modfit.kernels.jit import njit

RAW_STEP: tuple[tuple[str, str], ...] = ()


@njit(cache=True)
def reflect(x, lo, hi):
    """Reflect ``x`` into ``[lo, hi]`` (repeatedly, as a mirror at each bound)."""
    w = hi - lo
    if w <= 0.0:
        return lo
    y = (x - lo) % (2.0 * w)
    if y > w:
        y = 2.0 * w - y
    return lo + y


@njit(cache=True)
def drift_payoff_step(rng, probs, chosen, payoffs, sd, lo, hi):
    """Pay the chosen options, then let every option's probability drift.

    ``chosen[j]`` is chooser ``j``'s option (-1: none, pays 0 and draws
    nothing); ``payoffs[j]`` gets 1.0 with the probability before the drift
    (one ``rng.random()`` per chooser, in order), else 0.0. Then, when
    ``sd > 0``, each probability takes a normal step of s.d. ``sd`` (one
    ``rng.normal()`` per option, in order) reflected into ``[lo, hi]``.
    """
    for j in range(chosen.shape[0]):
        payoffs[j] = 0.0
        if chosen[j] >= 0 and rng.random() < probs[chosen[j]]:
            payoffs[j] = 1.0
    if sd > 0.0:
        for i in range(probs.shape[0]):
            probs[i] = reflect(probs[i] + sd * rng.normal(), lo, hi)


@njit(cache=True)
def observe(world, obs):
    """Every module is in its one state 0."""
    for i in range(obs.shape[0]):
        obs[i] = 0


@njit(cache=True)
def step(world, actions, active, t, rng, rewards, raw):
    """Each active module's payoff for its chosen option; the probabilities then drift."""
    probs, offsets, floats = world
    chosen = np.empty(offsets.shape[0], dtype=np.int64)
    for j in range(offsets.shape[0]):
        chosen[j] = offsets[j] + actions[j] if active[j] else -1
    drift_payoff_step(rng, probs, chosen, rewards, floats[0], floats[1], floats[2])
    return False


@njit(cache=True)
def raw_state(world, t, raw):
    """The payoff probabilities that generate this step's payoffs."""
    probs = world[0]
    for i in range(probs.shape[0]):
        raw[i] = probs[i]


@njit(cache=True)
def run_episode(agent, flags, rng, task_rng, world, agent_active, task_active, task_n_actions,
                rec, stats):
    """:func:`modfit.kernels.episode.episode_loop` on this task's kernels (cached)."""
    return episode_loop(observe, step, raw_state, agent, flags, rng, task_rng, world,
                        agent_active, task_active, task_n_actions, rec, stats)
