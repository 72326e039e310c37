"""Compiled study loops: :func:`modfit.simulate.run_agent` with its step loop in numba.

The chapter's studies run millions of steps. ``run_agent`` steps the task and
the agent from Python (a few microseconds per step plus the task's Python
``step``); here each episode's steps run inside one ``numba.njit`` function
that calls the *same* compiled pieces:

- the agent's kernels :func:`modfit.kernels.agent.act` and
  :func:`modfit.kernels.agent.learn_step` (eq. 10, eqs. 14-20, 17-18);
- the tasks' own compiled transitions
  (:func:`modfit.tasks.gridworld.grid_transition`,
  :func:`modfit.tasks.foraging.forage_transition`,
  :func:`modfit.tasks.walkway.walk_step_kernel` and
  :func:`modfit.tasks.walkway.observe_kernel`).

Episode starts stay in Python and are ``run_agent``'s: ``task.reset`` (same
seeding: ``SeedSequence(seed).spawn(2)`` for task and agent, the task seeded
once at the first reset), ``ModularAgent.begin_episode`` (the schedulers of
eq. 13) and ``task.activate``. Random draws happen in the same order from the
same generators, so for the same seed :func:`run_fast` gives the same actions,
rewards and tables as ``run_agent`` (``tests/test_reproduce_quick.py`` checks
it on short runs of every task).

Beyond ``run_agent``, :func:`run_fast` keeps per-episode arrays (reward,
steps, per-module reward, active and relevant masks), per-entry statistics
of each module's true reward at the ``(s, a)`` entries it visited while active
(for the walkway's reward summaries) and calls ``on_checkpoint`` every
``checkpoint_every`` episodes (for the learning curves of Q and ``rhat``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

from modfit.agent.agent import ModularAgent
from modfit.agent.config import HP_TAU, AgentConfig
from modfit.kernels.agent import act, learn_step, timeout_update
from modfit.simulate import _as_int_seed
from modfit.tasks.foraging import ABSENT as FORAGE_ABSENT
from modfit.tasks.foraging import MOVES as FORAGE_MOVES
from modfit.tasks.foraging import N_CELLS as FORAGE_CELLS
from modfit.tasks.foraging import ForagingTask, forage_transition
from modfit.tasks.gridworld import MOVES as GRID_MOVES
from modfit.tasks.gridworld import GridworldTask, grid_transition
from modfit.tasks.walkway import WalkwayTask, observe_kernel, walk_step_kernel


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


# ---------------------------------------------------------------------------
# compiled episodes
# ---------------------------------------------------------------------------


@njit(cache=True)
def _record(visits, rsum, rsq, states, actions, active, own):
    for i in range(active.shape[0]):
        if active[i]:
            s = states[i]
            a = actions[i]
            visits[i, s, a] += 1
            rsum[i, s, a] += own[i]
            rsq[i, s, a] += own[i] * own[i]


@njit(cache=True)
def _active_sum(rewards, active):
    g = 0.0
    for i in range(active.shape[0]):
        if active[i]:
            g += rewards[i]
    return g


@njit(cache=True)
def grid_episode(
    Q, R, P, C, pend_s, pend_a, hp, gamma, credit, terminal, timeout, n_actions, rng,
    pos, active, episode_len, special_from, special_to, special_reward, wall_penalty,
    moves, ep_module, visits, rsum, rsq,
):
    """One gridworld episode (separate actions); returns ``(G_total, steps)``."""
    M = active.shape[0]
    actions = np.empty(M, dtype=np.int64)
    work = np.empty(Q.shape[2])
    rewards = np.zeros(M)
    obs = np.empty(M, dtype=np.int64)
    total = 0.0
    for i in range(M):
        ep_module[i] = 0.0
    for t in range(episode_len):
        obs[:] = pos
        act(Q, obs, active, n_actions, hp[HP_TAU], False, rng, actions, work)
        grid_transition(
            pos, actions, active, special_from, special_to, special_reward, wall_penalty,
            moves, rewards,
        )
        G = _active_sum(rewards, active)
        last = t == episode_len - 1
        learn_step(
            Q, R, P, C, pend_s, pend_a, obs, actions, active, G, rewards, hp, gamma,
            credit, last, terminal,
        )
        if last and timeout:
            timeout_update(Q, R, pend_s, pend_a, pos, active, n_actions, hp, gamma)
        _record(visits, rsum, rsq, obs, actions, active, rewards)
        total += G
        for i in range(M):
            ep_module[i] += rewards[i]
    return total, episode_len


@njit(cache=True)
def forage_episode(
    Q, R, P, C, pend_s, pend_a, hp, gamma, credit, terminal, timeout, n_actions, rng, task_rng,
    agent_cell, objects, is_pred, object_module, active, episode_len, predator_period,
    food_reward, safe_reward, respawn_dist, moves, absent, n_cells, ep_module,
    visits, rsum, rsq,
):
    """One foraging episode (shared action); returns ``(G_total, steps, agent_cell)``."""
    M = active.shape[0]
    K = objects.shape[0]
    actions = np.empty(M, dtype=np.int64)
    work = np.empty(Q.shape[2])
    obj_rewards = np.zeros(K)
    rewards = np.zeros(M)
    obs = np.empty(M, dtype=np.int64)
    total = 0.0
    for i in range(M):
        ep_module[i] = 0.0
    for t in range(episode_len):
        for i in range(M):
            obs[i] = absent
        for k in range(K):
            obs[object_module[k]] = agent_cell * n_cells + objects[k]
        act(Q, obs, active, n_actions, hp[HP_TAU], True, rng, actions, work)
        first = -1
        for i in range(M):
            if active[i]:
                first = i
                break
        move_pred = (t + 1) % predator_period == 0
        agent_cell = forage_transition(
            task_rng, agent_cell, objects, is_pred, actions[first], move_pred, food_reward,
            safe_reward, respawn_dist, moves, obj_rewards,
        )
        for i in range(M):
            rewards[i] = 0.0
        for k in range(K):
            rewards[object_module[k]] = obj_rewards[k]
        G = _active_sum(rewards, active)
        last = t == episode_len - 1
        learn_step(
            Q, R, P, C, pend_s, pend_a, obs, actions, active, G, rewards, hp, gamma,
            credit, last, terminal,
        )
        if last and timeout:
            final = np.full(M, absent, dtype=np.int64)
            for k in range(K):
                final[object_module[k]] = agent_cell * n_cells + objects[k]
            timeout_update(Q, R, pend_s, pend_a, final, active, n_actions, hp, gamma)
        _record(visits, rsum, rsq, obs, actions, active, rewards)
        total += G
        for i in range(M):
            ep_module[i] += rewards[i]
    return total, episode_len, agent_cell


@njit(cache=True)
def walk_episode(
    Q, R, P, C, pend_s, pend_a, hp, gamma, credit, terminal, timeout, n_actions, rng, task_rng,
    state, obstacles, obstacle_alive, targets, target_alive, waypoints, half_width,
    lookahead, obstacle_radius, target_radius, remove_hit, turns, noise_sd, step_len,
    end_x, end_z, end_radius, task_rewards, active, episode_len, ep_module,
    visits, rsum, rsq,
):
    """One walkway episode (shared action); returns ``(G_total, steps)``.

    ``state`` is ``[x, z, heading]``, updated in place.
    """
    M = active.shape[0]
    actions = np.empty(M, dtype=np.int64)
    work = np.empty(Q.shape[2])
    rewards = np.zeros(M)
    total = 0.0
    x = state[0]
    z = state[1]
    h = state[2]
    for i in range(M):
        ep_module[i] = 0.0
    steps = 0
    for t in range(episode_len):
        obs, _ = observe_kernel(
            x, z, h, obstacles, obstacle_alive, targets, target_alive, waypoints,
            half_width, lookahead, obstacle_radius, target_radius,
        )
        act(Q, obs, active, n_actions, hp[HP_TAU], True, rng, actions, work)
        first = -1
        for i in range(M):
            if active[i]:
                first = i
                break
        noise = task_rng.normal(0.0, noise_sd) if noise_sd > 0.0 else 0.0
        turn = turns[actions[first]] + noise
        x, z, h, n_hit, n_got, on_path = walk_step_kernel(
            x, z, h, turn, step_len, obstacles, obstacle_alive, targets, target_alive,
            waypoints, half_width, obstacle_radius, target_radius, remove_hit,
        )
        done = math.hypot(end_x - x, end_z - z) <= end_radius
        rewards[0] = task_rewards[0] if on_path else 0.0
        rewards[1] = task_rewards[1] if n_hit == 0 else 0.0
        rewards[2] = task_rewards[2] * n_got
        G = _active_sum(rewards, active)
        last = done or t == episode_len - 1
        learn_step(
            Q, R, P, C, pend_s, pend_a, obs, actions, active, G, rewards, hp, gamma,
            credit, last, terminal or (timeout and done),
        )
        if last and timeout and not done:
            final, _ = observe_kernel(
                x, z, h, obstacles, obstacle_alive, targets, target_alive, waypoints,
                half_width, lookahead, obstacle_radius, target_radius,
            )
            timeout_update(Q, R, pend_s, pend_a, final, active, n_actions, hp, gamma)
        _record(visits, rsum, rsq, obs, actions, active, rewards)
        total += G
        for i in range(M):
            ep_module[i] += rewards[i]
        steps = t + 1
        if last:
            break
    state[0] = x
    state[1] = z
    state[2] = h
    return total, steps


# ---------------------------------------------------------------------------
# the driver
# ---------------------------------------------------------------------------


def _agent_args(agent: ModularAgent):
    return (
        agent.Q, agent.R, agent.P, agent.C, agent.pend_s, agent.pend_a, agent.hp,
        agent.gamma, agent.credit, agent.terminal, agent.timeout, agent.n_actions,
    )


def _step_episode(task, agent, rng, ep_module, visits, rsum, rsq) -> tuple[float, int]:
    """Run the current episode of ``task`` (after reset and activate) in numba."""
    base = _agent_args(agent)
    active = np.asarray(task._active, dtype=np.bool_)
    stats = (ep_module, visits, rsum, rsq)
    if isinstance(task, GridworldTask):
        total, steps = grid_episode(
            *base, rng, task._pos, active, task.episode_len, task.special_from,
            task.special_to, task.special_reward, task.wall_penalty, GRID_MOVES, *stats,
        )
    elif isinstance(task, ForagingTask):
        total, steps, cell = forage_episode(
            *base, rng, task.np_random, task._agent, task._objects, task._is_pred,
            task._object_module, active, task.episode_len, task.predator_period,
            task.food_reward, task.safe_reward, task.predator_respawn_dist, FORAGE_MOVES,
            FORAGE_ABSENT, FORAGE_CELLS, *stats,
        )
        task._agent = int(cell)
    elif isinstance(task, WalkwayTask):
        scene = task.scene
        state = np.array([task._x, task._z, task._h])
        total, steps = walk_episode(
            *base, rng, task.np_random, state, scene.obstacles, task._obstacle_alive,
            scene.targets, task._target_alive, scene.waypoints, scene.path_width / 2.0,
            task.path_lookahead, scene.obstacle_radius, scene.target_radius,
            task.remove_hit_obstacles, task.turns, math.sqrt(task.noise_var), task.step_len,
            float(scene.waypoints[-1, 0]), float(scene.waypoints[-1, 1]), task._end_radius,
            task.rewards, active, task.episode_len, *stats,
        )
        task._x, task._z, task._h = (float(v) for v in state)
    else:
        raise TypeError(f"run_fast: no compiled loop for {type(task).__name__}")
    task._t = int(steps)
    task._needs_reset = True
    return float(total), int(steps)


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
    task : GridworldTask, ForagingTask or WalkwayTask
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
    M, S, A = agent.Q.shape
    reward = np.zeros(n_episodes)
    steps = np.zeros(n_episodes, dtype=np.int64)
    module_reward = np.zeros((n_episodes, M))
    active_log = np.zeros((n_episodes, M), dtype=bool)
    relevant_log = np.zeros((n_episodes, M), dtype=bool)
    visits = np.zeros((M, S, A), dtype=np.int64)
    rsum = np.zeros((M, S, A))
    rsq = np.zeros((M, S, A))
    ep_module = np.zeros(M)
    if on_checkpoint is not None:
        on_checkpoint(0, agent, visits)
    for e in range(n_episodes):
        obs, info = task.reset(seed=_as_int_seed(task_seq) if e == 0 else None)
        mask = agent.begin_episode(obs, info, e, n_episodes, rng)
        task.activate(mask)
        reward[e], steps[e] = _step_episode(task, agent, rng, ep_module, visits, rsum, rsq)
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
