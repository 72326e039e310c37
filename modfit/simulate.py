"""Run a modular agent in a task and record its behaviour.

(Whole simulated logs, for any model: :func:`modfit.simulation.simulate_log`.)

:func:`run_agent` is the generative model's loop: scheduler, action choice and
learning are the compiled kernels the likelihood replays, so a simulated log
scored at its generating parameters gives back the log-probabilities recorded
here (``info_logp``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd

from modfit.agent.adapters import SameModules
from modfit.agent.agent import ModularAgent
from modfit.agent.config import AgentConfig
from modfit.agent.spec import ReplayData, index_within_runs
from modfit.trajectory import Trajectory

__all__ = [
    "TASK_AGENT_DEFAULTS",
    "TASK_EPISODES",
    "Trajectory",
    "run_agent",
    "trajectory_frame",
]


def _as_int_seed(seq: np.random.SeedSequence) -> int:
    return int(seq.generate_state(1, dtype=np.uint32)[0])


def run_agent(
    task,
    config: AgentConfig,
    n_episodes: int,
    seed: np.random.SeedSequence | int | None,
    *,
    adapter=None,
    record: bool = True,
    on_episode: Callable | None = None,
) -> Trajectory:
    """Simulate one subject for ``n_episodes`` episodes of ``task``.

    Parameters
    ----------
    task : ModularTask
        A Gymnasium-shaped modular task.
    config : AgentConfig
        The agent's settings.
    n_episodes : int
        Episodes to run (each at most ``task.episode_len`` steps).
    seed : SeedSequence or int
        Seeds the task and the agent through two child seeds.
    adapter : optional
        Maps the task's modules to the agent's (default: the same modules).
    record : bool
        Keep every step (False for long studies that only need ``on_episode``).
    on_episode : callable, optional
        ``on_episode(episode, agent, summary)`` after each episode, with
        ``summary`` a dict of the episode's total and per-module rewards, the
        active mask and the relevant mask.
    """
    adapter = adapter or SameModules()
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    task_seq, agent_seq = seq.spawn(2)
    rng = np.random.default_rng(agent_seq)
    modules, shared = adapter.agent_modules(task.modules, task.shared_actions)
    agent = ModularAgent(config, modules, shared)
    feedback_separate = task.settings.get("feedback", "separate") == "separate"

    M = len(task.modules)
    cap = n_episodes * task.episode_len if record else 0
    episode = np.empty(cap, dtype=np.int64)
    active_log = np.empty((cap, M), dtype=bool)
    states_log = np.empty((cap, M), dtype=np.int64)
    actions_log = np.empty((cap, M), dtype=np.int64)
    reward_log = np.empty(cap)
    own_log = np.empty((cap, M))
    logp_log = np.empty(cap)
    raw: dict[str, list] = {}
    t_all = 0

    for e in range(n_episodes):
        obs, info = task.reset(seed=_as_int_seed(task_seq) if e == 0 else None)
        agent_active = agent.begin_episode(
            adapter.agent_obs(obs), _agent_info(info, adapter), e, n_episodes, rng
        )
        task_active = agent_active if adapter.name == "same" else np.ones(M, dtype=bool)
        task.activate(task_active)
        ep_reward = 0.0
        ep_module = np.zeros(M)
        for t in range(task.episode_len):
            agent_obs = adapter.agent_obs(obs)
            agent_actions, logp = agent.act(agent_obs, agent_active, rng)
            step_arg, logged_actions = adapter.task_action(agent_actions, task_active, shared)
            next_obs, G, terminated, truncated, step_info = task.step(step_arg)
            last = bool(terminated or truncated or t == task.episode_len - 1)
            module_rewards = np.asarray(step_info["module_rewards"], dtype=float)
            own = adapter.own_rewards(G, module_rewards, feedback_separate)
            timed_out = last and not terminated  # the final state, for episode_end="timeout"
            final_obs = adapter.agent_obs(next_obs) if timed_out else None
            agent.learn(agent_obs, agent_actions, agent_active, G, own, last, final_obs)
            ep_reward += G
            ep_module += module_rewards
            if record:
                episode[t_all] = e
                active_log[t_all] = task_active
                states_log[t_all] = np.where(task_active, obs, -1)
                actions_log[t_all] = np.where(task_active, logged_actions, -1)
                reward_log[t_all] = G
                own_log[t_all] = module_rewards
                logp_log[t_all] = logp
                for key, value in step_info.get("raw", {}).items():
                    raw.setdefault(key, []).append(value)
                t_all += 1
            obs = next_obs
            if last:
                break
        if on_episode is not None:
            on_episode(
                e,
                agent,
                {
                    "reward": ep_reward,
                    "module_rewards": ep_module,
                    "active": task_active,
                    "relevant": np.asarray(info["relevant"], dtype=bool),
                    "steps": t + 1,
                },
            )

    data = ReplayData(
        episode=episode[:t_all],
        active=active_log[:t_all],
        states=states_log[:t_all],
        actions=actions_log[:t_all],
        reward=reward_log[:t_all],
        module_rewards=own_log[:t_all],
    )
    raw_arrays = {k: np.asarray(v) for k, v in raw.items()}
    return Trajectory(data=data, logp=logp_log[:t_all], raw=raw_arrays, agent=agent)


def _agent_info(info: dict, adapter) -> dict:
    if adapter.name == "same":
        return info
    return {"relevant": np.ones(1, dtype=bool), "given_active": np.ones(1, dtype=bool)}


def trajectory_frame(
    traj: Trajectory,
    module_names,
    shared: bool,
    subject: str,
    *,
    condition: str | None = None,
    module_rewards: bool = True,
) -> pd.DataFrame:
    """A simulated subject's steps as canonical log columns (``docs/log-format.md``)."""
    d = traj.data
    T = d.n_steps
    names = list(module_names)
    step = index_within_runs(d.episode_starts())
    active_str = np.array(
        ["|".join(n for n, a in zip(names, row, strict=True) if a) for row in d.active]
    )
    cols: dict[str, Any] = {
        "subject": np.full(T, str(subject), dtype=object),
        "episode": d.episode,
        "step": step,
    }
    if condition is not None:
        cols["condition"] = np.full(T, condition, dtype=object)
    cols["active"] = active_str
    if shared:
        first = np.argmax(d.active, axis=1)
        cols["action"] = d.actions[np.arange(T), first]
    cols["reward"] = d.reward
    for i, n in enumerate(names):
        cols[f"state_{n}"] = pd.array(np.where(d.active[:, i], d.states[:, i], 0), dtype="Int64")
        cols[f"state_{n}"][~d.active[:, i]] = pd.NA
        if not shared:
            a = pd.array(np.where(d.active[:, i], d.actions[:, i], 0), dtype="Int64")
            a[~d.active[:, i]] = pd.NA
            cols[f"action_{n}"] = a
        if module_rewards:
            cols[f"reward_{n}"] = d.module_rewards[:, i]
    cols["info_logp"] = traj.logp
    for key, values in traj.raw.items():
        cols[f"info_{key}"] = values
    return pd.DataFrame(cols)


#: Agent settings each task's simulations use unless a parameter overrides them
#: (modfit's defaults; the chapter's studies in ``sims/`` set their own).
TASK_AGENT_DEFAULTS = {
    "gridworld": {"gamma": 0.9, "scheduler": "given", "tau": 0.5},
    "foraging": {"gamma": 0.9, "scheduler": "softmax", "n_active": 4, "tau": 0.2},
    "walkway": {"gamma": 0.9, "scheduler": "random", "n_active": 2, "tau": 0.5},
    "bimanual": {"scheduler": "given", "tau": 0.2, "alpha": 0.3},
    "bandit": {"scheduler": "given", "tau": 0.2, "alpha": 0.3},
}

#: Episodes per simulated subject unless ``n_episodes`` is given.
TASK_EPISODES = {"gridworld": 100, "foraging": 200, "walkway": 50, "bimanual": 1, "bandit": 4}
