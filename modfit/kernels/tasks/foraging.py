"""Compiled foraging transitions (:mod:`modfit.tasks.foraging`).

World: ``(ints int64 [3] = (agent cell, predator period, respawn distance),
objects int64 [K] (present objects' cells), is_pred bool [K],
object_module int64 [K] (their module indices), floats float64 [2] =
(food reward, safe reward))``. A present module's state is
``agent_cell * 25 + object_cell``; an absent one's is :data:`ABSENT`.
"""

from __future__ import annotations

import numpy as np

from modfit.kernels.episode import episode_loop
from modfit.kernels.jit import njit

SIZE = 5
N_CELLS = SIZE * SIZE
N_PAIR_STATES = N_CELLS * N_CELLS
ABSENT = N_PAIR_STATES  # state of a module whose object is absent
#: Row and column change of the 8 moves, in action order N, NE, E, SE, S, SW, W, NW.
MOVES = np.array(
    [[-1, 0], [-1, 1], [0, 1], [1, 1], [1, 0], [1, -1], [0, -1], [-1, -1]], dtype=np.int64
)
MOVES.setflags(write=False)
RAW_STEP: tuple[tuple[str, str], ...] = ()


def raw_state_fields(n_objects: int) -> tuple[tuple[str, str], ...]:
    """Names and kinds of the raw fields of a world with ``n_objects`` objects."""
    fields = [("agent_cell", "i"), ("predator_moves", "i")]
    for k in range(n_objects):
        fields += [(f"object{k}_module", "i"), (f"object{k}_cell", "i")]
    return tuple(fields)


@njit(cache=True)
def move_agent(agent, action):
    """The agent's cell after ``action``; a move off the grid leaves it in place."""
    r = agent // SIZE + MOVES[action, 0]
    c = agent % SIZE + MOVES[action, 1]
    if r < 0 or r >= SIZE or c < 0 or c >= SIZE:
        return agent
    return r * SIZE + c


@njit(cache=True)
def chase(pred, agent):
    """The predator's cell after one step toward ``agent``.

    Along the axis with the larger difference; diagonally when the
    differences are equal; no move when already on the agent's cell.
    """
    pr = pred // SIZE
    pc = pred % SIZE
    dr = agent // SIZE - pr
    dc = agent % SIZE - pc
    sr = 0 if dr == 0 else (1 if dr > 0 else -1)
    sc = 0 if dc == 0 else (1 if dc > 0 else -1)
    if abs(dr) > abs(dc):
        sc = 0
    elif abs(dc) > abs(dr):
        sr = 0
    return (pr + sr) * SIZE + (pc + sc)


@njit(cache=True)
def chebyshev(a, b):
    """Chebyshev (king-move) distance between two cells."""
    return max(abs(a // SIZE - b // SIZE), abs(a % SIZE - b % SIZE))


@njit(cache=True)
def forage_transition(rng, agent, objects, is_pred, action, move_pred, food_reward, safe_reward,
                      respawn_dist, rewards):
    """One step of the foraging world; returns the agent's new cell.

    In order: the agent moves; if ``move_pred`` every predator steps toward
    it; a food on the agent's cell pays ``food_reward`` and reappears on a
    uniform cell free of the agent and the other objects; a predator off the
    agent's cell pays ``safe_reward``, one on it pays 0 and reappears on a
    uniform cell at Chebyshev distance >= ``respawn_dist`` holding no food
    (at the largest distance there is, when no cell is that far).
    ``objects`` is updated in place and ``rewards[k]`` is object ``k``'s
    module reward.
    """
    k_obj = objects.shape[0]
    agent = move_agent(agent, action)
    if move_pred:
        for k in range(k_obj):
            if is_pred[k]:
                objects[k] = chase(objects[k], agent)
    cand = np.empty(N_CELLS, dtype=np.int64)
    for k in range(k_obj):
        rewards[k] = 0.0
        if is_pred[k] or objects[k] != agent:
            continue
        rewards[k] = food_reward
        n = 0
        for c in range(N_CELLS):
            free = c != agent
            for j in range(k_obj):
                if j != k and objects[j] == c:
                    free = False
            if free:
                cand[n] = c
                n += 1
        objects[k] = cand[int(rng.random() * n)]
    for k in range(k_obj):
        if not is_pred[k]:
            continue
        if objects[k] != agent:
            rewards[k] = safe_reward
            continue
        # cells holding no food, at distance >= respawn_dist (or the farthest there are)
        far = 0
        for c in range(N_CELLS):
            free = True
            for j in range(k_obj):
                if not is_pred[j] and objects[j] == c:
                    free = False
            if free:
                far = max(far, chebyshev(c, agent))
        need = min(respawn_dist, far)
        n = 0
        for c in range(N_CELLS):
            free = chebyshev(c, agent) >= need
            for j in range(k_obj):
                if not is_pred[j] and objects[j] == c:
                    free = False
            if free:
                cand[n] = c
                n += 1
        objects[k] = cand[int(rng.random() * n)]
    return agent


@njit(cache=True)
def observe(world, obs):
    """``agent_cell * 25 + object_cell`` for present modules, ``ABSENT`` for the others."""
    ints, objects, _, object_module, _ = world
    for i in range(obs.shape[0]):
        obs[i] = ABSENT
    for k in range(objects.shape[0]):
        obs[object_module[k]] = ints[0] * N_CELLS + objects[k]


@njit(cache=True)
def step(world, actions, active, t, rng, rewards, raw):
    """One step for the shared action ``actions[0]``; predators move every ``period``-th step."""
    ints, objects, is_pred, object_module, floats = world
    obj_rewards = np.empty(objects.shape[0])
    ints[0] = forage_transition(
        rng, ints[0], objects, is_pred, actions[0], (t + 1) % ints[1] == 0, floats[0], floats[1],
        ints[2], obj_rewards,
    )
    for i in range(rewards.shape[0]):
        rewards[i] = 0.0
    for k in range(objects.shape[0]):
        rewards[object_module[k]] = obj_rewards[k]
    return False


@njit(cache=True)
def raw_state(world, t, raw):
    """Agent cell, whether the predators move on this step, each object's module and cell."""
    ints, objects, _, object_module, _ = world
    raw[0] = ints[0]
    raw[1] = 1.0 if (t + 1) % ints[1] == 0 else 0.0
    for k in range(objects.shape[0]):
        raw[2 + 2 * k] = object_module[k]
        raw[3 + 2 * k] = objects[k]


@njit(cache=True)
def run_episode(agent, flags, rng, task_rng, world, agent_active, task_active, task_n_actions,
                rec, stats):
    """:func:`modfit.kernels.episode.episode_loop` on this task's kernels (cached)."""
    return episode_loop(observe, step, raw_state, agent, flags, rng, task_rng, world,
                        agent_active, task_active, task_n_actions, rec, stats)
