"""Compiled walks of an expert walker through a recorded walkway scene.

:func:`rollout_kernel` steps the walker: module features from its own position
and walking direction (nearest alive target and obstacle, the path's look-ahead
point, :mod:`modfit.kernels.tasks.geometry`), the likelihood's own utilities
(:func:`modfit.kernels.expert.expert_utilities`), one turn drawn from their
softmax (or the most probable one), one step; targets and obstacles a step
touches are gone from then on. The front end is :mod:`modfit.walkway_rollout`;
the plain-Python reference is :mod:`modfit.kernels.reference.walkway_rollout`.
"""

from __future__ import annotations

import math

import numpy as np

from modfit.kernels.expert import expert_utilities
from modfit.kernels.jit import njit
from modfit.kernels.tasks.geometry import (
    nearest_object_kernel,
    nearest_path_kernel,
    segment_hits_kernel,
)

TARGET, OBSTACLE, PATH = 0, 1, 2
"""Module kinds of the rollout: which objects a module looks at."""


@njit(cache=True)
def _module_features(kind, x, z, heading, targets, t_alive, obstacles, o_alive, waypoints,
                     target_radius, obstacle_radius, half_width, lookahead):
    """``(centre distance, object radius, angle_deg)`` of one module; NaN distance if none."""
    if kind == PATH:
        res = nearest_path_kernel(x, z, heading, waypoints, half_width, lookahead)
        d_edge = res[2]
        centre = math.sqrt(max(d_edge + half_width, 0.0) ** 2 + lookahead * lookahead)
        return centre, 0.0, res[3]
    if kind == OBSTACLE:
        k, d_edge, ang = nearest_object_kernel(x, z, heading, obstacles, o_alive, obstacle_radius)
        r = obstacle_radius
    else:
        k, d_edge, ang = nearest_object_kernel(x, z, heading, targets, t_alive, target_radius)
        r = target_radius
    if k < 0:
        return np.nan, r, np.nan
    return max(d_edge + r, 0.0), r, ang


@njit(cache=True)
def rollout_kernel(x0, z0, heading0, speed, n_steps, targets, obstacles, waypoints,
                   kinds, w, log_gamma, sign, kappa, costurn, turns_deg, feature_step,
                   target_radius, obstacle_radius, half_width, lookahead,
                   uniforms, greedy, stop_x, stop_z, stop_radius, out_xy):
    """Walk ``n_steps`` steps of length ``speed``; positions into ``out_xy[n_steps + 1, 2]``.

    ``uniforms[t]`` in [0, 1) draws step ``t``'s turn from the softmax
    (inverse CDF); ``greedy`` takes the most probable turn instead. The walk
    stops early within ``stop_radius`` of ``(stop_x, stop_z)`` (``stop_radius
    <= 0``: never); later rows of ``out_xy`` repeat the last position.

    Returns
    -------
    (steps taken, targets collected, obstacles touched)
    """
    M = kinds.shape[0]
    A = turns_deg.shape[0]
    t_alive = np.ones(targets.shape[0], dtype=np.bool_)
    o_alive = np.ones(obstacles.shape[0], dtype=np.bool_)
    D = np.empty((1, M, A))
    active = np.ones(M, dtype=np.bool_)
    u = np.empty(A)
    x, z, heading = x0, z0, heading0
    out_xy[0, 0] = x
    out_xy[0, 1] = z
    n_t = 0
    n_o = 0
    taken = 0
    for t in range(n_steps):
        if stop_radius > 0.0 and math.hypot(x - stop_x, z - stop_z) <= stop_radius:
            break
        for m in range(M):
            centre, r, ang = _module_features(kinds[m], x, z, heading, targets, t_alive,
                                              obstacles, o_alive, waypoints, target_radius,
                                              obstacle_radius, half_width, lookahead)
            for a in range(A):
                if centre != centre:
                    D[0, m, a] = np.nan
                else:
                    rel = math.radians(ang - turns_deg[a])
                    d2 = centre * centre + feature_step * feature_step \
                        - 2.0 * centre * feature_step * math.cos(rel)
                    D[0, m, a] = max(math.sqrt(max(d2, 0.0)) - r, 0.0)
        expert_utilities(w, log_gamma, sign, kappa, D, active, costurn, 0, u)
        best = 0
        for a in range(1, A):
            if u[a] > u[best]:
                best = a
        if greedy:
            choice = best
        else:
            total = 0.0
            for a in range(A):
                total += math.exp(u[a] - u[best])
            thresh = uniforms[t] * total
            acc = 0.0
            choice = A - 1
            for a in range(A):
                acc += math.exp(u[a] - u[best])
                if acc > thresh:
                    choice = a
                    break
        heading = heading + turns_deg[choice]
        nx = x + speed * math.cos(math.radians(heading))
        nz = z + speed * math.sin(math.radians(heading))
        hit = segment_hits_kernel(x, z, nx, nz, targets, t_alive, target_radius)
        for k in range(hit.shape[0]):
            if hit[k]:
                t_alive[k] = False
                n_t += 1
        hit = segment_hits_kernel(x, z, nx, nz, obstacles, o_alive, obstacle_radius)
        for k in range(hit.shape[0]):
            if hit[k]:
                o_alive[k] = False
                n_o += 1
        x, z = nx, nz
        taken += 1
        out_xy[t + 1, 0] = x
        out_xy[t + 1, 1] = z
    for t in range(taken + 1, n_steps + 1):
        out_xy[t, 0] = x
        out_xy[t, 1] = z
    return taken, n_t, n_o


@njit(cache=True)
def rollout_many_kernel(x0, z0, heading0, speed, n_steps, targets, obstacles, waypoints,
                        kinds, w, log_gamma, sign, kappa, costurn, turns_deg, feature_step,
                        target_radius, obstacle_radius, half_width, lookahead,
                        uniforms, greedy, stop_x, stop_z, stop_radius, out_xy, out_counts):
    """:func:`rollout_kernel` once per row of ``uniforms[K, n_steps]``.

    Positions into ``out_xy[K, n_steps + 1, 2]``; ``out_counts[K, 3]`` gets
    (steps taken, targets collected, obstacles touched) of each walk.
    """
    for k in range(uniforms.shape[0]):
        res = rollout_kernel(x0, z0, heading0, speed, n_steps, targets, obstacles, waypoints,
                             kinds, w, log_gamma, sign, kappa, costurn, turns_deg, feature_step,
                             target_radius, obstacle_radius, half_width, lookahead,
                             uniforms[k], greedy, stop_x, stop_z, stop_radius, out_xy[k])
        out_counts[k, 0] = res[0]
        out_counts[k, 1] = res[1]
        out_counts[k, 2] = res[2]
