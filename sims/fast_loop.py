"""The chapter studies' runs: :func:`modfit.simulate.run_agent` plus study statistics.

The chapter's studies run millions of steps. Each episode's steps run in
:class:`modfit.simulate.EpisodeRunner`, the one compiled act -> step -> learn
loop (:func:`modfit.kernels.episode.episode_loop`) that ``run_agent`` uses
too, on the task's compiled world (:mod:`modfit.kernels.tasks`). Episodes are
played by ``run_agent``'s driver :func:`modfit.simulate.play_episodes`
(``task.reset`` with the same seeding: ``SeedSequence(seed).spawn(2)`` for
task and agent, the task seeded once at the first reset;
``ModularAgent.begin_episode``, the schedulers of eq. 13; ``task.activate``).
So for the same seed :func:`run_fast` gives the same actions, rewards and
tables as ``run_agent`` (``tests/test_reproduce_quick.py`` checks it on short
runs of every task).

Beyond ``run_agent``, :func:`run_fast` keeps per-episode arrays (reward,
steps, per-module reward, active and relevant masks), per-entry statistics
of each module's true reward at the ``(s, a)`` entries it visited while active
(for the walkway's reward summaries) and calls ``on_checkpoint`` every
``checkpoint_every`` episodes (for the learning curves of Q and ``rhat``); it
records no steps.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from modfit.agent.adapters import SameModules
from modfit.agent.agent import ModularAgent
from modfit.agent.config import AgentConfig
from modfit.simulate import EpisodeBuffers, EpisodeRunner, play_episodes


@dataclass
class FastRun:
    """One simulated subject of a study.

    Attributes
    ----------
    reward : float64 [E]
        Each episode's summed global reward ``G``.
    steps : int64 [E]
        Steps of each episode.
    module_reward : float64 [E, M]
        Each module's own (true) reward summed over the episode.
    active, relevant : bool [E, M]
        The episode's active set and the task's relevant modules.
    visits, reward_sum, reward_sq : [M, S, A]
        Per ``(s, a)`` entry of each module, over the steps it was active:
        visit count, sum and sum of squares of its true own reward.
    agent : ModularAgent
        The agent after the run (its tables ``Q``, ``R``, ``P``).
    """

    reward: np.ndarray
    steps: np.ndarray
    module_reward: np.ndarray
    active: np.ndarray
    relevant: np.ndarray
    visits: np.ndarray
    reward_sum: np.ndarray
    reward_sq: np.ndarray
    agent: ModularAgent


def run_fast(
    task,
    config: AgentConfig,
    n_episodes: int,
    seed: np.random.SeedSequence | int | None,
    *,
    checkpoint_every: int | None = None,
    on_checkpoint: Callable | None = None,
    init_tables: Callable | None = None,
) -> FastRun:
    """Simulate one subject like :func:`modfit.simulate.run_agent`, steps compiled.

    Parameters
    ----------
    task : ModularTask
        A freshly built task.
    config : AgentConfig
        The agent's settings.
    n_episodes : int
        Episodes to run.
    seed : SeedSequence or int
        Seeds task and agent exactly as ``run_agent`` does.
    checkpoint_every : int, optional
        Call ``on_checkpoint(episode, agent, visits)`` before episode 0, after
        every ``checkpoint_every``-th episode and after the last one;
        ``visits`` is the ``[M, S, A]`` count of active visits so far.
    on_checkpoint : callable, optional
        See ``checkpoint_every``.
    init_tables : callable, optional
        ``init_tables(agent)`` after the agent is built, to set non-constant
        initial tables (the walkway study's random initial values). Without
        it the tables start at ``config.q0`` / ``config.r0`` as in ``run_agent``.

    Returns
    -------
    FastRun
    """
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    task_seq, agent_seq = seq.spawn(2)
    rng = np.random.default_rng(agent_seq)
    agent = ModularAgent(config, task.modules, task.shared_actions)
    if init_tables is not None:
        init_tables(agent)
    M = agent.Q.shape[0]
    reward = np.zeros(n_episodes)
    steps = np.zeros(n_episodes, dtype=np.int64)
    module_reward = np.zeros((n_episodes, M))
    active_log = np.zeros((n_episodes, M), dtype=bool)
    relevant_log = np.zeros((n_episodes, M), dtype=bool)
    buffers = EpisodeBuffers.make(task, agent, 0, keep_stats=True)
    ep_module, visits, rsum, rsq = buffers.stats
    adapter = SameModules()
    runner = EpisodeRunner(task, agent, adapter, buffers)
    if on_checkpoint is not None:
        on_checkpoint(0, agent, visits)
    for e, info, mask, total, n_steps, _ in play_episodes(
        task, agent, adapter, runner, rng, task_seq, n_episodes
    ):
        reward[e], steps[e] = total, n_steps
        module_reward[e] = ep_module
        active_log[e] = mask
        relevant_log[e] = info["relevant"]
        done = e + 1
        if on_checkpoint is not None and checkpoint_every and (
            done % checkpoint_every == 0 or done == n_episodes
        ):
            on_checkpoint(done, agent, visits)
    return FastRun(
        reward=reward, steps=steps, module_reward=module_reward, active=active_log,
        relevant=relevant_log, visits=visits, reward_sum=rsum, reward_sq=rsq, agent=agent,
    )
