"""Simulate an expert (non-learning) modular walker in the walkway task.

Each step's turn is drawn from the model's own distribution over the
candidate turns (:meth:`~modfit.models.expert.ExpertModel.turn_logprobs`, the
kernel the likelihood uses), so a simulated log scored at its generating
parameters gives back the recorded log-probabilities.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from modfit.agent.spec import ReplayData
from modfit.trajectory import Trajectory


def run_expert(
    task: Any,
    model: Any,
    params: dict,
    n_episodes: int,
    seed: np.random.SeedSequence | int | None,
) -> Trajectory:
    """One subject's walk: ``n_episodes`` episodes of ``task`` under ``params``.

    Parameters
    ----------
    task : WalkwayTask
    model : ExpertModel
        Anything with ``turn_logprobs(values, modules, fields, settings)``.
    params : dict
        Every parameter's value.
    n_episodes : int
    seed : SeedSequence or int
        Seeds the task and the walker's choices through two child seeds.
    """
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    task_seq, agent_seq = seq.spawn(2)
    rng = np.random.default_rng(agent_seq)
    names = tuple(m.name for m in task.modules)
    M = len(names)
    rows: dict[str, list[Any]] = {
        k: [] for k in ("episode", "active", "states", "actions", "reward", "own", "logp")
    }
    raw: dict[str, list] = {}
    for e in range(n_episodes):
        obs, info = task.reset(seed=int(task_seq.generate_state(1)[0]) if e == 0 else None)
        task.activate(np.ones(M, dtype=bool))
        for _ in range(task.episode_len):
            logp = model.turn_logprobs(params, names, task.raw_fields(), task.settings)
            a = int(np.searchsorted(np.cumsum(np.exp(logp)), rng.random()))
            a = min(a, len(logp) - 1)
            obs_next, G, terminated, truncated, step_info = task.step(a)
            rows["episode"].append(e)
            rows["active"].append(np.ones(M, dtype=bool))
            rows["states"].append(np.asarray(obs, dtype=np.int64))
            rows["actions"].append(np.full(M, a, dtype=np.int64))
            rows["reward"].append(G)
            rows["own"].append(np.asarray(step_info["module_rewards"], dtype=float))
            rows["logp"].append(logp[a])
            for key, value in step_info.get("raw", {}).items():
                raw.setdefault(key, []).append(value)
            obs = obs_next
            if terminated or truncated:
                break
    data = ReplayData(
        episode=np.asarray(rows["episode"], dtype=np.int64),
        active=np.asarray(rows["active"]),
        states=np.asarray(rows["states"]),
        actions=np.asarray(rows["actions"]),
        reward=np.asarray(rows["reward"], dtype=float),
        module_rewards=np.asarray(rows["own"]),
    )
    return Trajectory(
        data=data, logp=np.asarray(rows["logp"]), raw={k: np.asarray(v) for k, v in raw.items()}
    )
