"""Compiled walkway walker (:mod:`modfit.tasks.walkway`).

World: ``(pose float64 [3] = (x, z, heading), obstacles float64 [K, 2],
obstacle_alive bool [K], targets float64 [L, 2], target_alive bool [L],
waypoints float64 [N, 2], turns float64 [A], floats float64 [13])`` with
``floats`` indexed by the ``F_*`` constants below. Geometry conventions are
those of :mod:`modfit.tasks.walkway_geometry`.
"""

from __future__ import annotations

import math

import numpy as np

from modfit.kernels.episode import episode_loop
from modfit.kernels.jit import njit
from modfit.kernels.tasks.geometry import (
    FOV_HALF_DEG,
    PATH_ANGLE_HALF_DEG,
    nearest_object_kernel,
    nearest_path_kernel,
    segment_hits_kernel,
    state_index_scalar,
)

(F_HALF_WIDTH, F_LOOKAHEAD, F_OBSTACLE_RADIUS, F_TARGET_RADIUS, F_NOISE_SD, F_STEP_LEN, F_END_X,
 F_END_Z, F_END_RADIUS, F_REMOVE_HIT, F_REWARD_PATH, F_REWARD_OBSTACLE, F_REWARD_LITTER) = range(13)
N_FLOATS = 13

RAW_STATE = (
    ("x", "f"), ("z", "f"), ("heading", "f"), ("d_path", "f"), ("angle_path", "f"),
    ("d_obstacle", "f"), ("angle_obstacle", "f"), ("d_litter", "f"), ("angle_litter", "f"),
    ("arc_length", "f"), ("n_obstacles_left", "i"), ("n_litter_left", "i"),
)
RAW_STEP = (("turn", "f"), ("n_obstacles_hit", "i"), ("n_litter_picked", "i"), ("on_path", "b"))


@njit(cache=True)
def walk_step_kernel(x, z, heading, turn, step_len, obstacles, obstacle_alive, targets,
                     target_alive, waypoints, half_width, obstacle_radius, target_radius,
                     remove_hit_obstacles):
    """One step of the walker; removes collected litter (and hit obstacles if asked).

    Returns ``(x1, z1, heading1, n_obstacles_hit, n_litter_picked, on_path)``:
    the walker turns by ``turn`` degrees (noise included), moves ``step_len``
    along the new heading, and the straight segment from the old to the new
    position is tested against every object's disc. ``on_path`` is whether
    the new position lies on the walkway.
    """
    h1 = heading + turn
    r = math.radians(h1)
    x1 = x + step_len * math.cos(r)
    z1 = z + step_len * math.sin(r)
    h1 = h1 - 360.0 * math.floor((h1 + 180.0) / 360.0)
    hit = segment_hits_kernel(x, z, x1, z1, obstacles, obstacle_alive, obstacle_radius)
    n_hit = 0
    for k in range(hit.shape[0]):
        if hit[k]:
            n_hit += 1
            if remove_hit_obstacles:
                obstacle_alive[k] = False
    got = segment_hits_kernel(x, z, x1, z1, targets, target_alive, target_radius)
    n_got = 0
    for k in range(got.shape[0]):
        if got[k]:
            n_got += 1
            target_alive[k] = False
    res = nearest_path_kernel(x1, z1, h1, waypoints, half_width, 0.0)
    on_path = res[2] <= 0.0
    return x1, z1, h1, n_hit, n_got, on_path


@njit(cache=True)
def observe_kernel(x, z, heading, obstacles, obstacle_alive, targets, target_alive, waypoints,
                   half_width, lookahead, obstacle_radius, target_radius):
    """Every module's state and continuous view.

    Returns ``(states int64 [3], cont float64 [7])`` with ``cont`` =
    ``d_path, angle_path, d_obstacle, angle_obstacle, d_litter, angle_litter,
    arc_length`` (NaN for an absent object; ``arc_length`` is the path
    position of the walker's nearest path point).
    """
    states = np.empty(3, dtype=np.int64)
    cont = np.empty(7, dtype=np.float64)
    res = nearest_path_kernel(x, z, heading, waypoints, half_width, lookahead)
    cont[0] = res[2]
    cont[1] = res[3]
    cont[6] = res[1]
    states[0] = state_index_scalar(res[2], res[3], PATH_ANGLE_HALF_DEG)
    ob = nearest_object_kernel(x, z, heading, obstacles, obstacle_alive, obstacle_radius)
    cont[2] = ob[1]
    cont[3] = ob[2]
    states[1] = state_index_scalar(ob[1], ob[2], FOV_HALF_DEG)
    tg = nearest_object_kernel(x, z, heading, targets, target_alive, target_radius)
    cont[4] = tg[1]
    cont[5] = tg[2]
    states[2] = state_index_scalar(tg[1], tg[2], FOV_HALF_DEG)
    return states, cont


@njit(cache=True)
def _observe_world(world):
    pose, obstacles, obstacle_alive, targets, target_alive, waypoints, _, f = world
    return observe_kernel(
        pose[0], pose[1], pose[2], obstacles, obstacle_alive, targets, target_alive, waypoints,
        f[F_HALF_WIDTH], f[F_LOOKAHEAD], f[F_OBSTACLE_RADIUS], f[F_TARGET_RADIUS],
    )


@njit(cache=True)
def observe(world, obs):
    """States of path, obstacle and litter at the walker's pose."""
    states, _ = _observe_world(world)
    for i in range(3):
        obs[i] = states[i]


@njit(cache=True)
def step(world, actions, active, t, rng, rewards, raw):
    """Steer by ``turns[actions[0]]`` plus noise, move, collect the modules' rewards.

    Rewards: path if the step ends on the walkway; obstacle if the step
    touches no obstacle; litter per litter object touched. Returns True
    (terminal) within the end radius of the last waypoint.
    """
    pose, obstacles, obstacle_alive, targets, target_alive, waypoints, turns, f = world
    noise = rng.normal(0.0, f[F_NOISE_SD]) if f[F_NOISE_SD] > 0.0 else 0.0
    turn = turns[actions[0]] + noise
    x, z, h, n_hit, n_got, on_path = walk_step_kernel(
        pose[0], pose[1], pose[2], turn, f[F_STEP_LEN], obstacles, obstacle_alive, targets,
        target_alive, waypoints, f[F_HALF_WIDTH], f[F_OBSTACLE_RADIUS], f[F_TARGET_RADIUS],
        f[F_REMOVE_HIT] != 0.0,
    )
    pose[0] = x
    pose[1] = z
    pose[2] = h
    rewards[0] = f[F_REWARD_PATH] if on_path else 0.0
    rewards[1] = f[F_REWARD_OBSTACLE] if n_hit == 0 else 0.0
    rewards[2] = f[F_REWARD_LITTER] * n_got
    raw[0] = turn
    raw[1] = n_hit
    raw[2] = n_got
    raw[3] = 1.0 if on_path else 0.0
    return math.hypot(f[F_END_X] - x, f[F_END_Z] - z) <= f[F_END_RADIUS]


@njit(cache=True)
def raw_state(world, t, raw):
    """Pose, each module's edge distance and angle, arc length, objects left."""
    pose = world[0]
    _, cont = _observe_world(world)
    raw[0] = pose[0]
    raw[1] = pose[1]
    raw[2] = pose[2]
    for k in range(7):
        raw[3 + k] = cont[k]
    raw[10] = float(np.sum(world[2]))
    raw[11] = float(np.sum(world[4]))


@njit(cache=True)
def run_episode(agent, flags, rng, task_rng, world, agent_active, task_active, task_n_actions,
                rec, stats):
    """:func:`modfit.kernels.episode.episode_loop` on this task's kernels (cached)."""
    return episode_loop(observe, step, raw_state, agent, flags, rng, task_rng, world,
                        agent_active, task_active, task_n_actions, rec, stats)
