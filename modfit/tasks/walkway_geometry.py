"""Walkway geometry: the chapter's (distance, angle) state grid and its helpers.

Shared by the walkway task (:mod:`modfit.tasks.walkway`), the VR reader
(:mod:`modfit.formats.walkway_vr`) and the expert (inverse-RL) model.

Conventions (used everywhere in modfit)
---------------------------------------
- Positions are ``(x, z)`` on the floor plane, in metres.
- A heading is in degrees, counter-clockwise from the ``+x`` axis:
  heading 0 walks along ``+x``, heading 90 along ``+z``.
- A relative (signed) angle is the direction to a point minus the heading,
  wrapped to ``(-180, 180]``: 0 is straight ahead, positive is to the left
  (counter-clockwise seen from above), negative to the right.
- A distance ``d_edge`` is measured from the object's edge: centre distance
  minus the object's radius (for the path: distance to the centre line minus
  half the path width), so it is negative inside the object.

The state grid (Rothkopf & Ballard 2013, section 6.3)
-----------------------------------------------------
Distance goes into 21 log-scaled bins (:data:`DIST_EDGES`). As in the
chapter, the object's edge is the boundary between the first and the second
bin (:data:`EDGE_BIN` = 1): bin 0 is inside the object, bin 1 runs from the
edge to :data:`D_NEAR` = 0.05 m (ours), bins 2..19 are geometrically spaced
from there to :data:`D_FAR` = 4 m and bin 20 (the chapter's "state 21")
holds every distance of 4 m and beyond.
The signed angle goes into 21 equal bins over ``(-50, 50)`` degrees, the
chapter's field of view; angles outside it are clipped into the outermost
bins (0 = far right, 20 = far left). The path module's angle covers the full
circle ``(-180, 180]`` instead (the chapter: "all possible walking
directions"). The state index is ``dist_bin * 21 + angle_bin`` (441 grid
states) and :data:`ABSENT_STATE` = 441 is the state of a module with no
object (all litter collected): :data:`N_STATES` = 442. A NaN distance means
"no object" and maps to :data:`ABSENT_STATE`.

The compiled scalar kernels live in :mod:`modfit.kernels.tasks.geometry`
(re-exported here), with plain-Python references in
:mod:`modfit.kernels.reference.tasks.geometry`. The public array functions
here are vectorised numpy.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "ABSENT_STATE",
    "ANGLE_CENTRES",
    "ANGLE_EDGES",
    "D_FAR",
    "D_NEAR",
    "DIST_CENTRES",
    "DIST_EDGES",
    "EDGE_BIN",
    "FOV_HALF_DEG",
    "N_ANGLE_BINS",
    "N_DIST_BINS",
    "N_GRID_STATES",
    "N_STATES",
    "PATH_ANGLE_CENTRES",
    "PATH_ANGLE_EDGES",
    "PATH_ANGLE_HALF_DEG",
    "angle_bin",
    "angle_bin_scalar",
    "distance_after_move",
    "distance_bin",
    "distance_bin_scalar",
    "nearest_object",
    "nearest_object_kernel",
    "nearest_path_kernel",
    "nearest_path_point",
    "segment_hits",
    "segment_hits_kernel",
    "state_index",
    "state_index_scalar",
    "wrap_deg",
    "wrap_deg_scalar",
]

from modfit.kernels.tasks.geometry import (
    ABSENT_STATE,
    ANGLE_CENTRES,
    ANGLE_EDGES,
    D_FAR,
    D_NEAR,
    DIST_CENTRES,
    DIST_EDGES,
    EDGE_BIN,
    FOV_HALF_DEG,
    N_ANGLE_BINS,
    N_DIST_BINS,
    N_GRID_STATES,
    N_STATES,
    PATH_ANGLE_CENTRES,
    PATH_ANGLE_EDGES,
    PATH_ANGLE_HALF_DEG,
    angle_bin_scalar,
    distance_bin_scalar,
    nearest_object_kernel,
    nearest_path_kernel,
    segment_hits_kernel,
    state_index_scalar,
    wrap_deg_scalar,
)

# ---------------------------------------------------------------------------
# public vectorised functions
# ---------------------------------------------------------------------------


def wrap_deg(a):
    """Wrap angles in degrees to ``(-180, 180]`` (scalar or array)."""
    a = np.asarray(a, dtype=float)
    r = np.mod(a + 180.0, 360.0) - 180.0
    r = np.where(r == -180.0, 180.0, r)
    return r if r.ndim else float(r)


def distance_bin(d_edge):
    """Distance bin of edge distances in metres.

    Parameters
    ----------
    d_edge : float or array_like
        Distance from the object's edge (negative inside the object).

    Returns
    -------
    int or ndarray of int64
        Bin 0..20 (see :data:`DIST_EDGES`); -1 where ``d_edge`` is NaN.
    """
    d = np.asarray(d_edge, dtype=float)
    out = np.searchsorted(DIST_EDGES, d, side="right").astype(np.int64)
    out = np.where(np.isnan(d), -1, out)
    return out if out.ndim else int(out)


def angle_bin(angle_deg, half_range: float = FOV_HALF_DEG):
    """Angle bin of signed angles in degrees.

    Parameters
    ----------
    angle_deg : float or array_like
        Signed angle (0 ahead, positive left); wrapped to ``(-180, 180]`` first.
    half_range : float
        Half of the binned range: 50 (field of view, default) or 180 (path).
        Angles outside ``(-half_range, half_range)`` go into bin 0 (right)
        or bin 20 (left).

    Returns
    -------
    int or ndarray of int64
        Bin 0..20; -1 where the angle is NaN.
    """
    a = np.asarray(wrap_deg(angle_deg), dtype=float)
    width = 2.0 * half_range / N_ANGLE_BINS
    with np.errstate(invalid="ignore"):
        k = np.floor((a + half_range) / width)
    k = np.clip(np.nan_to_num(k, nan=-1.0), 0, N_ANGLE_BINS - 1).astype(np.int64)
    out = np.where(np.isnan(a), -1, k)
    return out if out.ndim else int(out)


def state_index(d_edge, angle_deg, half_range: float = FOV_HALF_DEG):
    """Module state ``dist_bin * 21 + angle_bin``, :data:`ABSENT_STATE` where ``d_edge`` is NaN.

    Parameters
    ----------
    d_edge : float or array_like
        Edge distance in metres; NaN for "no object".
    angle_deg : float or array_like
        Signed angle in degrees (broadcast against ``d_edge``). NaN with a
        finite distance (object at the walker's own position) counts as
        straight ahead.
    half_range : float
        50 for obstacles and litter, 180 for the path.

    Returns
    -------
    int or ndarray of int64
        0..440, or 441 for an absent object.
    """
    d = np.asarray(d_edge, dtype=float)
    a = np.asarray(angle_deg, dtype=float)
    d, a = np.broadcast_arrays(d, a)
    db = np.asarray(distance_bin(d))
    ab = np.asarray(angle_bin(a, half_range))
    ab = np.where(ab < 0, N_ANGLE_BINS // 2, ab)
    out = np.where(np.isnan(d), ABSENT_STATE, db * N_ANGLE_BINS + ab).astype(np.int64)
    return out if out.ndim else int(out)


def nearest_object(pos, heading_deg: float, objects, radius: float, alive=None):
    """The nearest object to a walker, as edge distance and signed angle.

    Parameters
    ----------
    pos : array_like [2]
        Walker position ``(x, z)``.
    heading_deg : float
        Walker heading (degrees counter-clockwise from ``+x``).
    objects : array_like [K, 2]
        Object centres.
    radius : float
        Object radius (metres).
    alive : array_like of bool [K], optional
        Objects still present; all by default.

    Returns
    -------
    index : int
        Row of the nearest object, -1 when there is none.
    d_edge : float
        Centre distance minus ``radius``; NaN when there is none.
    signed_angle_deg : float
        Direction to its centre minus the heading, in ``(-180, 180]``.
    """
    obj = np.asarray(objects, dtype=float).reshape(-1, 2)
    al = np.ones(obj.shape[0], dtype=bool) if alive is None else np.asarray(alive, dtype=bool)
    k, d, a = nearest_object_kernel(
        float(pos[0]), float(pos[1]), float(heading_deg), obj, al, float(radius)
    )
    return int(k), float(d), float(a)


def nearest_path_point(
    pos, heading_deg: float, waypoints, half_width: float = 0.0, lookahead: float = 0.0
):
    """The nearest point of the path polyline, as edge distance and signed angle.

    Parameters
    ----------
    pos : array_like [2]
        Walker position ``(x, z)``.
    heading_deg : float
        Walker heading (degrees counter-clockwise from ``+x``).
    waypoints : array_like [N, 2]
        Path centre line, in walking order.
    half_width : float
        Half the path width: ``d_edge`` is negative on the path.
    lookahead : float
        The angle is to the point this many metres further along the path
        than the nearest point (0: the nearest point itself, whose angle is
        undefined on the centre line; the walkway task uses
        ``WalkwayTask.path_lookahead``).

    Returns
    -------
    segment : int
        Index ``k`` of the segment ``waypoints[k] -> waypoints[k+1]`` holding the nearest point.
    arc_length : float
        Arc length of the nearest point from the first waypoint.
    d_edge : float
        Distance to the centre line minus ``half_width``.
    signed_angle_deg : float
        Signed angle to the (look-ahead) point.
    """
    wp = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    seg, s, d, a, _, _ = nearest_path_kernel(
        float(pos[0]), float(pos[1]), float(heading_deg), wp, float(half_width), float(lookahead)
    )
    return int(seg), float(s), float(d), float(a)


def segment_hits(p0, p1, objects, radius: float, alive=None) -> np.ndarray:
    """Boolean [K]: objects whose disc the straight step ``p0 -> p1`` touches."""
    obj = np.asarray(objects, dtype=float).reshape(-1, 2)
    al = np.ones(obj.shape[0], dtype=bool) if alive is None else np.asarray(alive, dtype=bool)
    return segment_hits_kernel(
        float(p0[0]), float(p0[1]), float(p1[0]), float(p1[1]), obj, al, float(radius)
    )


def distance_after_move(d, angle_deg, turn_deg, step_len: float):
    """Centre distance to an object after one step (law of cosines).

    An object lies at polar ``(d, angle_deg)`` relative to the walker's
    heading; the walker steps ``step_len`` metres in the relative direction
    ``turn_deg``. The new distance is
    ``sqrt(d**2 + L**2 - 2 d L cos(angle - turn))``.

    Parameters
    ----------
    d : float or array_like
        Distance to the object's centre (for an edge distance add the radius
        first and subtract it after).
    angle_deg : float or array_like
        Signed angle to the object.
    turn_deg : float or array_like
        Relative direction(s) of the step; broadcast against ``d`` and
        ``angle_deg`` (e.g. pass ``d[:, None]``, ``angle[:, None]`` and the
        candidate turns ``[A]`` to get ``[T, A]``).
    step_len : float
        Step length in metres.

    Returns
    -------
    float or ndarray
        Distance after the step (the expert model's ``d_i(s, a)``).
    """
    d = np.asarray(d, dtype=float)
    rel = np.radians(np.asarray(angle_deg, dtype=float) - np.asarray(turn_deg, dtype=float))
    d2 = d * d + step_len * step_len - 2.0 * d * step_len * np.cos(rel)
    out = np.sqrt(np.maximum(d2, 0.0))
    return out if out.ndim else float(out)
