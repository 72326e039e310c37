"""Plain-Python reference of :mod:`modfit.kernels.walkway_rollout`, from the reference geometry.

The geometry is :mod:`modfit.kernels.reference.tasks.geometry`'s (the plain-Python
reference of the compiled geometry), and a module's distance after each candidate
turn is the law of cosines written out, as the expert models state it.
"""

from __future__ import annotations

import math

import numpy as np

from modfit.kernels.reference.tasks.geometry import nearest_object, nearest_path, segment_hits
from modfit.kernels.walkway_rollout import OBSTACLE, PATH


def _after_turns(centre: float, angle_deg: float, turns_deg, step: float, radius: float):
    """Edge distance to a point at polar ``(centre, angle)`` after a step in each turn's
    direction, floored at 0."""
    rel = np.radians(angle_deg - np.asarray(turns_deg, dtype=float))
    d2 = centre * centre + step * step - 2.0 * centre * step * np.cos(rel)
    return np.maximum(np.sqrt(np.maximum(d2, 0.0)) - radius, 0.0)


def _point(p) -> tuple[float, float]:
    return float(p[0]), float(p[1])


def _points(a) -> list[tuple[float, float]]:
    return [_point(p) for p in np.asarray(a, dtype=float).reshape(-1, 2)]


def rollout_reference(walker, scene, start, heading0: float, speed: float,
                      n_steps: int, uniforms, greedy: bool, stop=None, stop_radius: float = 0.0):
    """Plain-Python reference of :func:`rollout_kernel` (same arguments, same returns + xy)."""
    from scipy.special import softmax

    targets, obstacles, waypoints = (_points(scene.targets), _points(scene.obstacles),
                                     _points(scene.waypoints))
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
                _, _, d, a = nearest_path(_point(pos), heading, waypoints, walker.half_width,
                                          walker.lookahead)
                centre = math.hypot(max(d + walker.half_width, 0.0), walker.lookahead)
                D[m] = _after_turns(centre, a, walker.turns_deg, walker.feature_step, 0.0)
                continue
            objs, alive, r = ((obstacles, o_alive, walker.obstacle_radius)
                              if kind == OBSTACLE else
                              (targets, t_alive, walker.target_radius))
            k, d, a = nearest_object(_point(pos), heading, objs, list(alive), r)
            if k >= 0:
                D[m] = _after_turns(max(d + r, 0.0), a, walker.turns_deg, walker.feature_step,
                                    r)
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
        hit = np.asarray(segment_hits(_point(pos), _point(new), targets, list(t_alive),
                                      walker.target_radius), dtype=np.bool_)
        n_t += int(hit.sum())
        t_alive &= ~hit
        hit = np.asarray(segment_hits(_point(pos), _point(new), obstacles, list(o_alive),
                                      walker.obstacle_radius), dtype=np.bool_)
        n_o += int(hit.sum())
        o_alive &= ~hit
        pos = new
        taken += 1
        xy.append(pos.copy())
    xy += [pos.copy()] * (n_steps - taken)
    return taken, n_t, n_o, np.array(xy)
