"""Plain-Python reference of :mod:`modfit.kernels.agent_predictive`: each step's
choice probabilities, replaying the reference agent along the observed steps."""

from __future__ import annotations

import numpy as np

from modfit.agent.config import AgentConfig
from modfit.kernels.reference.agent import ReferenceAgent


def reference_choice_probs(config: AgentConfig, n_states, n_actions, shared: bool,
                           data) -> np.ndarray:
    """``[T, C, A]`` probabilities (``C = 1`` shared, else one row per module; NaN where
    a module is inactive or has fewer actions), from ``ReplayData`` ``data``."""
    agent = ReferenceAgent(config, n_states, n_actions, shared)
    T, M = data.n_steps, len(n_states)
    out = np.full((T, 1 if shared else M, max(n_actions)), np.nan)
    for t in range(T):
        if t > 0 and config.reset_each_episode and data.episode[t] != data.episode[t - 1]:
            agent.reset()
        last = t == T - 1 or data.episode[t + 1] != data.episode[t]
        rows = ([0] if shared else [i for i in range(M) if data.active[t][i]]) \
            if any(data.active[t]) else []
        probs = agent.action_probabilities(data.states[t], data.active[t]) if rows else []
        for row, p in zip(rows, probs, strict=True):
            out[t, row, : len(p)] = p
        agent.learn(data.states[t], data.actions[t], data.active[t], data.reward[t],
                    data.module_rewards[t], last)
    return out
