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
:mod:`modfit.kernels.tasks.geometry`'s. The compiled walk is
:mod:`modfit.kernels.walkway_rollout`; its plain-Python reference, built from
the public geometry functions, is :mod:`modfit.kernels.reference.walkway_rollout`;
the tests compare the two.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modfit.kernels.walkway_rollout import (
    OBSTACLE,
    PATH,
    TARGET,
    rollout_kernel,
    rollout_many_kernel,
)
from modfit.models.expert import (
    ExpertModel,
    geometry_settings,
    module_sign,
)
from modfit.tasks.walkway_geometry import nearest_path_point

__all__ = ["OBSTACLE", "PATH", "TARGET", "Scene", "Walker", "rollout", "rollouts",
           "walker_from_params"]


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
