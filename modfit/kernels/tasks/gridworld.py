"""Compiled gridworld transitions (:mod:`modfit.tasks.gridworld`).

World: ``(pos int64 [M], given bool [M], special_from int64 [K],
special_to int64 [K], special_reward float64 [K], wall_penalty float64 [1])``.
A cell index is ``row * 5 + col`` (row 0 is the north row).
"""

from __future__ import annotations

import numpy as np

from modfit.kernels.episode import episode_loop
from modfit.kernels.jit import njit

SIZE = 5
#: Row and column change of the four moves, in action order N, E, S, W.
MOVES = np.array([[-1, 0], [0, 1], [1, 0], [0, -1]], dtype=np.int64)
MOVES.setflags(write=False)
RAW_STATE = (("n_given", "i"),)
RAW_STEP: tuple[tuple[str, str], ...] = ()


@njit(cache=True)
def grid_transition(pos, actions, active, special_from, special_to, special_reward, wall_penalty,
                    rewards):
    """Move every active agent one step; write the new cells into ``pos``, rewards into ``rewards``.

    An agent on a special cell jumps to its target for any action and earns
    that cell's reward; a move into the wall earns ``wall_penalty`` and
    leaves the agent in place; any other move earns 0. Inactive agents stay
    and earn 0.
    """
    for i in range(pos.shape[0]):
        rewards[i] = 0.0
        if not active[i]:
            continue
        s = pos[i]
        jumped = False
        for k in range(special_from.shape[0]):
            if s == special_from[k]:
                pos[i] = special_to[k]
                rewards[i] = special_reward[k]
                jumped = True
                break
        if jumped:
            continue
        r = s // SIZE + MOVES[actions[i], 0]
        c = s % SIZE + MOVES[actions[i], 1]
        if r < 0 or r >= SIZE or c < 0 or c >= SIZE:
            rewards[i] = wall_penalty
        else:
            pos[i] = r * SIZE + c


@njit(cache=True)
def observe(world, obs):
    """Each agent's state is its cell."""
    pos = world[0]
    for i in range(pos.shape[0]):
        obs[i] = pos[i]


@njit(cache=True)
def step(world, actions, active, t, rng, rewards, raw):
    """One step of every active agent; no terminal states."""
    pos, _, special_from, special_to, special_reward, wall = world
    grid_transition(pos, actions, active, special_from, special_to, special_reward, wall[0],
                    rewards)
    return False


@njit(cache=True)
def raw_state(world, t, raw):
    """``n_given``: the size of the episode's given subset."""
    raw[0] = float(np.sum(world[1]))


@njit(cache=True)
def run_episode(agent, flags, rng, task_rng, world, agent_active, task_active, task_n_actions,
                rec, stats):
    """:func:`modfit.kernels.episode.episode_loop` on this task's kernels (cached)."""
    return episode_loop(observe, step, raw_state, agent, flags, rng, task_rng, world,
                        agent_active, task_active, task_n_actions, rec, stats)
