"""Run a modular agent in a task and record its behaviour.

(Whole simulated logs, for any model: :func:`modfit.simulation.simulate_log`.)

:func:`run_agent` is the generative model's loop: scheduler, action choice and
learning are the compiled kernels the likelihood replays, so a simulated log
scored at its generating parameters gives back the log-probabilities recorded
here (``info_logp``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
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


@dataclass
class EpisodeBuffers:
    """Where :class:`EpisodeRunner` writes: per-step records and per-entry statistics.

    Attributes
    ----------
    record : tuple or None
        ``(states, actions, reward, module_rewards, logp, raw)`` arrays of
        :func:`modfit.kernels.episode.episode_loop` with room for every step,
        or None to keep no steps.
    stats : tuple
        ``(episode_module_reward [M], visits, reward_sum, reward_sq)``.
    keep_stats : bool
        Update the ``[M, S, A]`` statistics (``visits`` ...).
    """

    record: tuple | None
    stats: tuple
    keep_stats: bool

    @classmethod
    def make(cls, task, agent, n_steps: int, *, keep_stats: bool = False) -> EpisodeBuffers:
        """Buffers for ``n_steps`` recorded steps (0: record nothing) of ``task``."""
        K = task.n_modules
        n_raw = len(task.raw_field_kinds)
        record = None
        if n_steps > 0:
            record = (
                np.empty((n_steps, K), dtype=np.int64), np.empty((n_steps, K), dtype=np.int64),
                np.empty(n_steps), np.empty((n_steps, K)), np.empty(n_steps),
                np.empty((n_steps, n_raw)),
            )
        shape = agent.Q.shape if keep_stats else (0, 0, 0)
        stats = (
            np.zeros(K), np.zeros(shape, dtype=np.int64), np.zeros(shape), np.zeros(shape),
        )
        return cls(record, stats, keep_stats)


def _array_key(world: tuple) -> tuple:
    return tuple((a.dtype.str, a.ndim, a.flags.c_contiguous, a.flags.writeable) for a in world)


class EpisodeRunner:
    """Plays episodes of one task with one agent in the compiled loop.

    The one act -> step -> learn loop,
    :func:`modfit.kernels.episode.episode_loop`, on the task's compiled world
    (through the task's cached ``kernels.run_episode``).
    The runner resolves the loop's compiled version once (numba's argument
    typing costs milliseconds a call, the loop itself microseconds) and again
    only when the world's array types change.

    Parameters
    ----------
    task : ModularTask
        The task.
    agent : ModularAgent
        The agent (its tables are updated in place).
    adapter : SameModules or JointModule
        How the agent's modules map onto the task's.
    buffers : EpisodeBuffers
        Where steps and statistics are written.
    """

    def __init__(self, task, agent, adapter, buffers: EpisodeBuffers) -> None:
        from modfit.kernels.episode import JOINT_MODULE, SAME_MODULES

        self.task = task
        self.buffers = buffers
        feedback_separate = task.settings.get("feedback", "separate") == "separate"
        probe = np.zeros(task.n_modules)
        own_is_global = bool(np.all(adapter.own_rewards(1.0, probe, feedback_separate) == 1.0))
        record = buffers.record
        if record is None:
            n_raw = len(task.raw_field_kinds)
            record = (
                np.empty((0, 0), np.int64), np.empty((0, 0), np.int64), np.empty(0),
                np.empty((0, 0)), np.empty(0), np.empty((0, n_raw)),
            )
        self._agent = (agent.Q, agent.R, agent.P, agent.C, agent.pend_s, agent.pend_a, agent.hp,
                       agent.gamma, agent.n_actions)
        self._flags = np.array([
            agent.credit, agent.terminal, agent.shared,
            SAME_MODULES if adapter.name == "same" else JOINT_MODULE, own_is_global,
            0, buffers.record is not None, 0, len(task.raw_state_fields), buffers.keep_stats,
            agent.timeout,
        ], dtype=np.int64)
        self._n_actions = np.array([m.n_actions for m in task.modules], dtype=np.int64)
        self._record = record
        self._loop = task.kernels.run_episode
        self._entry = None
        self._world: tuple | None = None
        self._key: tuple | None = None

    def play(self, rng, agent_active, task_active, offset: int = 0) -> tuple[float, int]:
        """Play the task's current episode (after ``reset`` and ``activate``) to its end.

        Returns
        -------
        total : float
            The episode's summed ``G``.
        steps : int
            Steps taken; step ``t`` is written to row ``offset + t``.
        """
        task = self.task
        world = task.world
        self._flags[5] = task.episode_len - task.t
        self._flags[7] = offset
        args = (
            self._agent, self._flags, rng, task.np_random, world,
            np.asarray(agent_active, dtype=np.bool_), np.asarray(task_active, dtype=np.bool_),
            self._n_actions, self._record, self.buffers.stats,
        )
        if world is not self._world:  # a new world (the walkway's scenes): check its types
            key = _array_key(world)
            if key != self._key:
                self._entry = None
            self._world, self._key = world, key
        if self._entry is None:
            total, steps, ended = self._loop(*args)
            signature = tuple(self._loop.typeof_pyval(a) for a in args)
            self._entry = self._loop.overloads[signature].entry_point
        else:
            total, steps, ended = self._entry(*args)
        task.advance(steps, ended)
        return float(total), int(steps)


def play_episodes(task, agent, adapter, runner: EpisodeRunner, rng, task_seq, n_episodes: int):
    """Play ``n_episodes`` episodes; yield ``(episode, info, task_active, total, steps, offset)``.

    Each episode: ``task.reset`` (seeded from ``task_seq`` at the first
    reset only), the agent's scheduler (eq. 13), ``task.activate`` and the
    compiled steps (``runner.play``), written from row ``offset`` of the
    runner's records. The episode driver of :func:`run_agent` and of the
    chapter studies (``sims/fast_loop.py``).
    """
    M = len(task.modules)
    offset = 0
    for e in range(n_episodes):
        obs, info = task.reset(seed=_as_int_seed(task_seq) if e == 0 else None)
        agent_active = agent.begin_episode(
            adapter.agent_obs(obs), _agent_info(info, adapter), e, n_episodes, rng
        )
        task_active = agent_active if adapter.name == "same" else np.ones(M, dtype=bool)
        task.activate(task_active)
        total, steps = runner.play(rng, agent_active, task_active, offset)
        yield e, info, task_active, total, steps, offset
        if runner.buffers.record is not None:
            offset += steps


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
        A modular task (a ``gymnasium.Env`` with compiled kernels).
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

    Notes
    -----
    Episodes are played by :func:`play_episodes`: each episode's steps run
    in :class:`EpisodeRunner` (compiled); episode starts are ``task.reset``
    (the task seeded once, at the first reset, from the first child seed),
    the agent's scheduler (eq. 13) and ``task.activate``.
    """
    adapter = adapter or SameModules()
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    task_seq, agent_seq = seq.spawn(2)
    rng = np.random.default_rng(agent_seq)
    modules, shared = adapter.agent_modules(task.modules, task.shared_actions)
    agent = ModularAgent(config, modules, shared)

    M = len(task.modules)
    cap = n_episodes * task.episode_len if record else 0
    buffers = EpisodeBuffers.make(task, agent, cap)
    runner = EpisodeRunner(task, agent, adapter, buffers)
    episode = np.empty(cap, dtype=np.int64)
    active_log = np.empty((cap, M), dtype=bool)

    n_steps = 0
    for e, info, task_active, ep_reward, steps, t_all in play_episodes(
        task, agent, adapter, runner, rng, task_seq, n_episodes
    ):
        n_steps += steps
        if record:
            episode[t_all : t_all + steps] = e
            active_log[t_all : t_all + steps] = task_active
        if on_episode is not None:
            on_episode(
                e,
                agent,
                {
                    "reward": ep_reward,
                    "module_rewards": buffers.stats[0].copy(),
                    "active": task_active,
                    "relevant": np.asarray(info["relevant"], dtype=bool),
                    "steps": steps,
                },
            )

    if buffers.record is None:
        states = actions = np.empty((0, M), dtype=np.int64)
        reward, own, logp, raw_rows = np.empty(0), np.empty((0, M)), np.empty(0), None
    else:
        states, actions, reward, own, logp, raw_rows = (a[:n_steps] for a in buffers.record)
    data = ReplayData(
        episode=episode[: len(reward)],
        active=active_log[: len(reward)],
        states=states,
        actions=actions,
        reward=reward,
        module_rewards=own,
    )
    raw_arrays = {}
    if raw_rows is not None:
        for f, (name, kind) in enumerate(task.raw_field_kinds):
            raw_arrays[name] = raw_rows[:, f].astype({"f": float, "i": np.int64, "b": bool}[kind])
    return Trajectory(data=data, logp=logp, raw=raw_arrays, agent=agent)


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
