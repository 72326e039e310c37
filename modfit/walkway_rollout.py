"""Walk a fitted expert walker through a recorded walkway scene.

The expert models (:mod:`modfit.models.expert`) score candidate turns from
each module's distance and angle to its nearest object. To judge them by
where people walk, the walker is stepped forward through the scene the
person saw: at every step the module features are recomputed from the
walker's own position and walking direction (nearest alive target and
obstacle, the path's look-ahead point), the same utilities as the likelihood
give a softmax over the candidate turns, one turn is drawn (or the most
probable one taken), and the walker moves one step at a given speed.
Targets and obstacles whose disc a step touches are gone from then on, as in
the recordings.

One definition of the model: the utilities come from the likelihood's own
kernel (:func:`modfit.kernels.expert.expert_utilities`), the distances after
a candidate turn follow :func:`modfit.models.expert.distances_after_turns`
(with the model's step length, as fitted) and the geometry is
:mod:`modfit.tasks.walkway_geometry`'s. :func:`rollout_reference` is the
plain-Python reference of :func:`rollout_kernel`, built from those public
functions; the tests compare the two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from modfit.kernels.expert import expert_utilities
from modfit.kernels.tasks.geometry import (
    nearest_object_kernel,
    nearest_path_kernel,
    segment_hits_kernel,
)
from modfit.models.expert import (
    ExpertModel,
    distances_after_turns,
    geometry_settings,
    module_sign,
)
from modfit.tasks.walkway_geometry import nearest_path_point

TARGET, OBSTACLE, PATH = 0, 1, 2
"""Module kinds of the rollout: which objects a module looks at."""


@dataclass(frozen=True)
class Scene:
    """What the walker sees: object centres and the path, oriented the way it is walked."""

    targets: np.ndarray  # [K, 2]
    obstacles: np.ndarray  # [J, 2]
    waypoints: np.ndarray  # [W, 2], in walking order


@dataclass(frozen=True)
class Walker:
    """A fitted expert model in the arrays the rollout kernel reads.

    Build it with :func:`walker_from_params`.
    """

    kinds: np.ndarray  # [M] int64: TARGET, OBSTACLE or PATH
    w: np.ndarray  # [M]
    log_gamma: np.ndarray  # [M]
    sign: np.ndarray  # [M]
    kappa: float
    costurn: np.ndarray  # [A] persistence term per unit kappa
    turns_deg: np.ndarray  # [A]
    feature_step: float  # the model's step length (m) in d_m(s, a)
    target_radius: float
    obstacle_radius: float
    half_width: float
    lookahead: float


def module_kind(name: str) -> int:
    """``PATH`` for ``path``, ``OBSTACLE`` for ``obstacle*``, ``TARGET`` otherwise."""
    if name == "path":
        return PATH
    return OBSTACLE if name.startswith("obstacle") else TARGET


def walker_from_params(model: ExpertModel, params: dict, meta) -> Walker:
    """The walker of ``model`` at ``params`` on a log with metadata ``meta``.

    Parameters
    ----------
    model : ExpertModel
        A non-latent expert model with closed-form values.
    params : dict
        Every model parameter by name (``w_<m>``, ``gamma_<m>``, ``kappa``, ``nu``).
    meta : LogMeta
        The log's metadata (modules and geometry settings).

    Returns
    -------
    Walker
    """
    if model.latent or model.values != "closed-form":
        raise ValueError(f"model {model.name!r}: the rollout needs given active sets and "
                         "closed-form module values")
    modules = model.module_names(meta)
    geo = geometry_settings(meta)
    w = np.array([float(params[f"w_{m}"]) for m in modules])
    g = np.array([float(params[f"gamma_{m}"]) for m in modules])
    kappa = float(params.get("kappa", 0.0))
    return Walker(
        kinds=np.array([module_kind(m) for m in modules], dtype=np.int64),
        w=w,
        log_gamma=np.log(g),
        sign=np.array([module_sign(m) for m in modules]),
        kappa=float(kappa),
        costurn=np.asarray(model.turn_utility(geo["turns"], params.get("nu")), dtype=float),
        turns_deg=np.asarray(geo["turns"], dtype=float),
        feature_step=float(geo["step_len"]),
        target_radius=float(geo["radii"]["target"]),
        obstacle_radius=float(geo["radii"]["obstacle"]),
        half_width=float(geo["half_width"]),
        lookahead=float(geo["lookahead"]),
    )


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


def rollouts(walker: Walker, scene: Scene, start, heading0: float, speed: float, n_steps: int,
             uniforms, *, greedy: bool = False, stop=None, stop_radius: float = 0.0):
    """``K`` walks of ``walker`` through ``scene``, one per row of ``uniforms[K, n_steps]``.

    Arguments as :func:`rollout`; with ``greedy`` every walk takes the most
    probable turn (pass ``uniforms`` of shape ``[1, n_steps]``).

    Returns
    -------
    xy : ndarray [K, n_steps + 1, 2]
    counts : ndarray [K, 3] of int64
        Steps taken, targets collected, obstacles touched.
    """
    U = np.ascontiguousarray(np.asarray(uniforms, dtype=float).reshape(-1, int(n_steps)))
    sx, sz = (0.0, 0.0) if stop is None else (float(stop[0]), float(stop[1]))
    xy = np.empty((U.shape[0], n_steps + 1, 2))
    counts = np.empty((U.shape[0], 3), dtype=np.int64)
    rollout_many_kernel(
        float(start[0]), float(start[1]), float(heading0), float(speed), int(n_steps),
        as_points(scene.targets), as_points(scene.obstacles), as_points(scene.waypoints),
        walker.kinds, walker.w, walker.log_gamma, walker.sign, walker.kappa, walker.costurn,
        walker.turns_deg, walker.feature_step, walker.target_radius, walker.obstacle_radius,
        walker.half_width, walker.lookahead, U, bool(greedy),
        sx, sz, float(stop_radius if stop is not None else 0.0), xy, counts)
    return xy, counts


def rollout_reference(walker: Walker, scene: Scene, start, heading0: float, speed: float,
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


def rollout(walker: Walker, scene: Scene, start, heading0: float, speed: float, n_steps: int,
            *, uniforms=None, greedy: bool = False, stop=None, stop_radius: float = 0.0):
    """One walk of ``walker`` through ``scene``.

    Parameters
    ----------
    walker : Walker
    scene : Scene
    start : array_like [2]
        Start position ``(x, z)``.
    heading0 : float
        Walking direction at the start (degrees, counter-clockwise from ``+x``).
    speed : float
        Step length of every step (m).
    n_steps : int
        Steps to walk (at most, with ``stop``).
    uniforms : array_like [n_steps], optional
        Uniform numbers in [0, 1) that draw the turns; needed unless ``greedy``.
    greedy : bool
        Take the most probable turn at every step.
    stop : array_like [2], optional
        Stop within ``stop_radius`` of this point.
    stop_radius : float
        See ``stop``.

    Returns
    -------
    xy : ndarray [n_steps + 1, 2]
        Positions (after an early stop, the last one repeated).
    steps : int
        Steps taken.
    targets, obstacles : int
        Targets collected and obstacles touched.
    """
    if uniforms is None:
        if not greedy:
            raise ValueError("rollout: pass uniforms (or greedy=True)")
        uniforms = np.zeros(n_steps)
    sx, sz = (0.0, 0.0) if stop is None else (float(stop[0]), float(stop[1]))
    xy = np.empty((n_steps + 1, 2))
    taken, n_t, n_o = rollout_kernel(
        float(start[0]), float(start[1]), float(heading0), float(speed), int(n_steps),
        as_points(scene.targets), as_points(scene.obstacles), as_points(scene.waypoints),
        walker.kinds, walker.w, walker.log_gamma, walker.sign, walker.kappa, walker.costurn,
        walker.turns_deg, walker.feature_step, walker.target_radius, walker.obstacle_radius,
        walker.half_width, walker.lookahead, np.asarray(uniforms, dtype=float), bool(greedy),
        sx, sz, float(stop_radius if stop is not None else 0.0), xy)
    return xy, int(taken), int(n_t), int(n_o)


def as_points(a) -> np.ndarray:
    """``a`` as a C-contiguous float array of ``(x, z)`` rows ``[N, 2]``."""
    return np.ascontiguousarray(np.asarray(a, dtype=float).reshape(-1, 2))


def point_along_path(waypoints, pos, distance: float) -> np.ndarray:
    """The centre-line point ``distance`` metres further along the path than ``pos``'s nearest.

    Clipped at the path's last waypoint.
    """
    wp = as_points(waypoints)
    _, s0, _, _ = nearest_path_point(pos, 0.0, wp)
    seg = np.hypot(*np.diff(wp, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = min(s0 + float(distance), cum[-1])
    return np.array([np.interp(s, cum, wp[:, 0]), np.interp(s, cum, wp[:, 1])])


def centre_line_distance(xy, waypoints) -> np.ndarray:
    """Distance of each point ``xy[N, 2]`` to the path's centre line (polyline ``waypoints``)."""
    p = np.asarray(xy, dtype=float).reshape(-1, 2)[:, None, :]
    wp = as_points(waypoints)
    a, b = wp[:-1][None], wp[1:][None]
    ab = b - a
    L2 = np.maximum((ab**2).sum(-1), 1e-300)
    t = np.clip(((p - a) * ab).sum(-1) / L2, 0.0, 1.0)
    close = a + t[..., None] * ab
    return np.sqrt(((p - close) ** 2).sum(-1)).min(axis=1)
