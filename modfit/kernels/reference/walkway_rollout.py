"""Plain-Python reference of :mod:`modfit.kernels.walkway_rollout`, from the public geometry."""

from __future__ import annotations

import math

import numpy as np

from modfit.kernels.walkway_rollout import OBSTACLE, PATH
from modfit.models.expert import distances_after_turns
from modfit.tasks.walkway_geometry import nearest_path_point


def rollout_reference(walker, scene, start, heading0: float, speed: float,
                      n_steps: int, uniforms, greedy: bool, stop=None, stop_radius: float = 0.0):
    """Plain-Python reference of :func:`rollout_kernel` (same arguments, same returns + xy)."""
    from scipy.special import softmax

    from modfit.tasks.walkway_geometry import nearest_object, segment_hits

    t_alive = np.ones(len(scene.targets), dtype=bool)
    o_alive = np.ones(len(scene.obstacles), dtype=bool)
    pos = np.array(start, dtype=float)
    heading = float(heading0)
    xy = [pos.copy()]
    n_t = n_o = taken = 0
    for t in range(n_steps):
        if stop_radius > 0 and np.hypot(*(pos - np.asarray(stop, float))) <= stop_radius:
            break
        D = np.full((len(walker.kinds), len(walker.turns_deg)), np.nan)
        for m, kind in enumerate(walker.kinds):
            if kind == PATH:
                _, _, d, a = nearest_path_point(pos, heading, scene.waypoints, walker.half_width,
                                                walker.lookahead)
                D[m] = distances_after_turns([d], [a], walker.turns_deg, walker.feature_step,
                                             path=True, half_width=walker.half_width,
                                             lookahead=walker.lookahead)[0]
                continue
            objs, alive, r = ((scene.obstacles, o_alive, walker.obstacle_radius)
                              if kind == OBSTACLE else
                              (scene.targets, t_alive, walker.target_radius))
            k, d, a = nearest_object(pos, heading, objs, r, alive)
            if k >= 0:
                D[m] = distances_after_turns([d], [a], walker.turns_deg, walker.feature_step,
                                             radius=r)[0]
        U = walker.kappa * walker.costurn + np.nansum(
            (walker.w * walker.sign)[:, None] * np.exp(D * walker.log_gamma[:, None]), axis=0)
        if greedy:
            choice = int(np.argmax(U))
        else:
            cdf = np.cumsum(softmax(U))
            choice = min(int(np.searchsorted(cdf, uniforms[t] * cdf[-1], side="right")),
                         len(U) - 1)
        heading += walker.turns_deg[choice]
        new = pos + speed * np.array([math.cos(math.radians(heading)),
                                      math.sin(math.radians(heading))])
        hit = segment_hits(pos, new, scene.targets, walker.target_radius, t_alive)
        n_t += int(hit.sum())
        t_alive &= ~hit
        hit = segment_hits(pos, new, scene.obstacles, walker.obstacle_radius, o_alive)
        n_o += int(hit.sum())
        o_alive &= ~hit
        pos = new
        taken += 1
        xy.append(pos.copy())
    xy += [pos.copy()] * (n_steps - taken)
    return taken, n_t, n_o, np.array(xy)
