"""Plain-Python reference of :func:`modfit.kernels.episode.episode_loop`: the Gymnasium loop.

An agent (anything with ``begin_episode``, ``act`` and ``learn``, such as
:class:`modfit.agent.agent.ModularAgent`) steps a modular task through its
Gymnasium API only (``reset``, ``activate``, ``step``), seeded as
:func:`modfit.simulate.run_agent` seeds it. The agent's modules are the task's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Step:
    """One recorded step: states (-1 inactive), actions, ``G``, module rewards, logp, raw."""

    states: np.ndarray
    actions: np.ndarray
    reward: float
    module_rewards: np.ndarray
    logp: float
    raw: dict = field(default_factory=dict)


def play(task, agent, n_episodes: int, seed: int | np.random.SeedSequence | None) -> list[Step]:
    """Run ``n_episodes`` episodes; return every step.

    Seeds as ``run_agent``: ``SeedSequence(seed).spawn(2)`` gives the task's
    seed (used at the first reset only) and the agent's generator.
    """
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    task_seq, agent_seq = seq.spawn(2)
    rng = np.random.default_rng(agent_seq)
    steps: list[Step] = []
    for e in range(n_episodes):
        first_seed = int(task_seq.generate_state(1, dtype=np.uint32)[0]) if e == 0 else None
        obs, info = task.reset(seed=first_seed)
        active = np.asarray(agent.begin_episode(obs, info, e, n_episodes, rng), dtype=bool)
        task.activate(active)
        while True:
            actions, logp = agent.act(obs, active, rng)
            if task.shared_actions:
                step_arg = int(actions[np.flatnonzero(active)[0]]) if active.any() else 0
            else:
                step_arg = actions
            next_obs, G, terminated, truncated, info = task.step(step_arg)
            own = np.asarray(info["module_rewards"], dtype=float)
            ended = bool(terminated or truncated)
            # under episode_end="timeout" a step limit bootstraps on the state reached
            agent.learn(obs, actions, active, G, own, ended,
                        next_obs if ended and not terminated else None)
            steps.append(Step(
                np.where(active, obs, -1), np.where(active, actions, -1), float(G), own,
                float(logp), dict(info["raw"]),
            ))
            obs = next_obs
            if ended:
                break
    return steps
