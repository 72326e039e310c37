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
Distance goes into 21 log-scaled bins (:data:`DIST_EDGES`): bins 0 and 1 are
inside the object (more than :data:`D_INSIDE` inside the edge, and within
it), the edge itself is the boundary between bins 1 and 2
(:data:`EDGE_BIN` = 2), bins 2..19 are geometrically spaced from the edge to
:data:`D_FAR` = 4 m and bin 20 holds every distance of 4 m and beyond.
The signed angle goes into 21 equal bins over ``(-50, 50)`` degrees, the
chapter's field of view; angles outside it are clipped into the outermost
bins (0 = far right, 20 = far left). The path module's angle covers the full
circle ``(-180, 180]`` instead (the chapter: "all possible walking
directions"). The state index is ``dist_bin * 21 + angle_bin`` (441 grid
states) and :data:`ABSENT_STATE` = 441 is the state of a module with no
object (all litter collected): :data:`N_STATES` = 442. A NaN distance means
"no object" and maps to :data:`ABSENT_STATE`.

Every kernel is a ``numba.njit`` function on scalars; ``kernel.py_func`` is
its plain-Python reference. The public array functions are vectorised numpy.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "ABSENT_STATE",
    "ANGLE_CENTRES",
    "ANGLE_EDGES",
    "D_FAR",
    "D_INSIDE",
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
    "distance_after_move",
    "distance_bin",
    "nearest_object",
    "nearest_path_point",
    "segment_hits",
    "state_index",
    "wrap_deg",
]

N_DIST_BINS = 21
N_ANGLE_BINS = 21
N_GRID_STATES = N_DIST_BINS * N_ANGLE_BINS  # 441
ABSENT_STATE = N_GRID_STATES  # 441: the module has no object
N_STATES = N_GRID_STATES + 1  # 442

EDGE_BIN = 2
"""Index of the first distance bin outside the object (the edge lies between bins 1 and 2)."""
D_INSIDE = 0.1
"""Metres inside the edge where bin 0 ends and bin 1 begins (ours)."""
D_NEAR = 0.05
"""Upper end of bin 2, the first bin outside the edge, in metres (ours)."""
D_FAR = 4.0
"""Distance from the edge where the last bin (20) begins, in metres (chapter)."""
FOV_HALF_DEG = 50.0
"""Half the field of view: angles in (-50, 50) degrees are binned (chapter)."""
PATH_ANGLE_HALF_DEG = 180.0
"""The path module bins the full circle (chapter: all walking directions)."""

DIST_EDGES = np.concatenate(
    ([-D_INSIDE, 0.0], np.geomspace(D_NEAR, D_FAR, N_DIST_BINS - EDGE_BIN - 1))
)
"""The 20 inner boundaries of the 21 distance bins (metres from the edge).

Bin ``k`` holds ``DIST_EDGES[k-1] <= d < DIST_EDGES[k]``.
"""
ANGLE_EDGES = np.linspace(-FOV_HALF_DEG, FOV_HALF_DEG, N_ANGLE_BINS + 1)[1:-1]
"""The 20 inner boundaries of the 21 angle bins over the field of view (degrees)."""
PATH_ANGLE_EDGES = np.linspace(-PATH_ANGLE_HALF_DEG, PATH_ANGLE_HALF_DEG, N_ANGLE_BINS + 1)[1:-1]
"""The 20 inner boundaries of the path module's 21 angle bins (degrees)."""


def _centres(edges: np.ndarray, *, log_tail: bool) -> np.ndarray:
    inner = 0.5 * (edges[1:] + edges[:-1])
    if log_tail:  # geometric bins: geometric mean, and one more ratio past 4 m
        pos = edges[EDGE_BIN:]
        inner[EDGE_BIN:] = np.sqrt(pos[1:] * pos[:-1])
        last = edges[-1] * math.sqrt(edges[-1] / edges[-2])
    else:
        last = edges[-1] + 0.5 * (edges[-1] - edges[-2])
    first = edges[0] - 0.5 * (edges[1] - edges[0])
    return np.concatenate(([first], inner, [last]))


DIST_CENTRES = _centres(DIST_EDGES, log_tail=True)
"""A representative distance of each of the 21 bins, for plotting (metres)."""
ANGLE_CENTRES = _centres(ANGLE_EDGES, log_tail=False)
"""The centre of each of the 21 field-of-view angle bins, for plotting (degrees)."""
PATH_ANGLE_CENTRES = _centres(PATH_ANGLE_EDGES, log_tail=False)
"""The centre of each of the path module's 21 angle bins, for plotting (degrees)."""

for _a in (
    DIST_EDGES,
    ANGLE_EDGES,
    PATH_ANGLE_EDGES,
    DIST_CENTRES,
    ANGLE_CENTRES,
    PATH_ANGLE_CENTRES,
):
    _a.setflags(write=False)
del _a


# ---------------------------------------------------------------------------
# compiled scalar kernels (``.py_func`` is the plain-Python reference)
# ---------------------------------------------------------------------------


@numba.njit(cache=True)
def wrap_deg_scalar(a: float) -> float:
    """Wrap an angle in degrees to ``(-180, 180]``."""
    r = a + 180.0
    r = r - 360.0 * math.floor(r / 360.0) - 180.0
    if r == -180.0:
        r = 180.0
    return r


@numba.njit(cache=True)
def _bin_scalar(v: float, edges: np.ndarray) -> int:
    k = 0
    for e in edges:
        if v >= e:
            k += 1
        else:
            break
    return k


@numba.njit(cache=True)
def distance_bin_scalar(d_edge: float) -> int:
    """Distance bin (0..20) of one edge distance in metres; -1 for NaN."""
    if math.isnan(d_edge):
        return -1
    return _bin_scalar(d_edge, DIST_EDGES)


@numba.njit(cache=True)
def angle_bin_scalar(angle_deg: float, half_range: float = FOV_HALF_DEG) -> int:
    """Angle bin (0..20) of one signed angle; outside ``half_range`` clipped; -1 for NaN."""
    if math.isnan(angle_deg):
        return -1
    a = wrap_deg_scalar(angle_deg)
    width = 2.0 * half_range / N_ANGLE_BINS
    k = int(math.floor((a + half_range) / width))
    if k < 0:
        k = 0
    elif k > N_ANGLE_BINS - 1:
        k = N_ANGLE_BINS - 1
    return k


@numba.njit(cache=True)
def state_index_scalar(d_edge: float, angle_deg: float, half_range: float = FOV_HALF_DEG) -> int:
    """State index ``dist_bin * 21 + angle_bin``; :data:`ABSENT_STATE` for a NaN distance."""
    if math.isnan(d_edge):
        return ABSENT_STATE
    db = distance_bin_scalar(d_edge)
    ab = angle_bin_scalar(angle_deg, half_range)
    if ab < 0:  # object exactly at the walker: angle undefined, call it ahead
        ab = N_ANGLE_BINS // 2
    return db * N_ANGLE_BINS + ab


@numba.njit(cache=True)
def _rel_angle(x: float, z: float, heading_deg: float, tx: float, tz: float) -> float:
    dx = tx - x
    dz = tz - z
    if dx == 0.0 and dz == 0.0:
        return 0.0
    return wrap_deg_scalar(math.degrees(math.atan2(dz, dx)) - heading_deg)


@numba.njit(cache=True)
def nearest_object_kernel(x, z, heading_deg, objects, alive, radius):
    """Nearest alive object: ``(index, d_edge, signed_angle_deg)``; ``(-1, nan, nan)`` if none."""
    best = -1
    best_d2 = np.inf
    for k in range(objects.shape[0]):
        if not alive[k]:
            continue
        dx = objects[k, 0] - x
        dz = objects[k, 1] - z
        d2 = dx * dx + dz * dz
        if d2 < best_d2:
            best_d2 = d2
            best = k
    if best < 0:
        return -1, np.nan, np.nan
    d = math.sqrt(best_d2) - radius
    return best, d, _rel_angle(x, z, heading_deg, objects[best, 0], objects[best, 1])


@numba.njit(cache=True)
def nearest_path_kernel(x, z, heading_deg, waypoints, half_width, lookahead):
    """Nearest point on the polyline ``waypoints``.

    Returns ``(segment, arc_length, d_edge, signed_angle_deg, tx, tz)``: the
    segment index of the nearest point, its arc length from the first
    waypoint, the distance to the centre line minus ``half_width``, and the
    signed angle to the point ``(tx, tz)`` that lies ``lookahead`` metres
    further along the path (clipped at its end).
    """
    n = waypoints.shape[0]
    best_seg = 0
    best_d2 = np.inf
    best_s = 0.0
    cum = 0.0
    if n == 1:
        dx = waypoints[0, 0] - x
        dz = waypoints[0, 1] - z
        return (
            0,
            0.0,
            math.sqrt(dx * dx + dz * dz) - half_width,
            _rel_angle(x, z, heading_deg, waypoints[0, 0], waypoints[0, 1]),
            waypoints[0, 0],
            waypoints[0, 1],
        )
    for k in range(n - 1):
        ax = waypoints[k, 0]
        az = waypoints[k, 1]
        sx = waypoints[k + 1, 0] - ax
        sz = waypoints[k + 1, 1] - az
        seg2 = sx * sx + sz * sz
        t = 0.0
        if seg2 > 0.0:
            t = ((x - ax) * sx + (z - az) * sz) / seg2
            if t < 0.0:
                t = 0.0
            elif t > 1.0:
                t = 1.0
        px = ax + t * sx - x
        pz = az + t * sz - z
        d2 = px * px + pz * pz
        seglen = math.sqrt(seg2)
        if d2 < best_d2:
            best_d2 = d2
            best_seg = k
            best_s = cum + t * seglen
        cum += seglen
    # the point `lookahead` further along the path
    target = best_s + lookahead
    if target > cum:
        target = cum
    acc = 0.0
    tx = waypoints[n - 1, 0]
    tz = waypoints[n - 1, 1]
    for k in range(n - 1):
        sx = waypoints[k + 1, 0] - waypoints[k, 0]
        sz = waypoints[k + 1, 1] - waypoints[k, 1]
        seglen = math.sqrt(sx * sx + sz * sz)
        if acc + seglen >= target and seglen > 0.0:
            t = (target - acc) / seglen
            tx = waypoints[k, 0] + t * sx
            tz = waypoints[k, 1] + t * sz
            break
        acc += seglen
    d = math.sqrt(best_d2) - half_width
    return best_seg, best_s, d, _rel_angle(x, z, heading_deg, tx, tz), tx, tz


@numba.njit(cache=True)
def segment_hits_kernel(x0, z0, x1, z1, objects, alive, radius):
    """Boolean [K]: alive objects whose disc of ``radius`` the segment p0->p1 touches."""
    k_n = objects.shape[0]
    out = np.zeros(k_n, dtype=np.bool_)
    sx = x1 - x0
    sz = z1 - z0
    seg2 = sx * sx + sz * sz
    r2 = radius * radius
    for k in range(k_n):
        if not alive[k]:
            continue
        t = 0.0
        if seg2 > 0.0:
            t = ((objects[k, 0] - x0) * sx + (objects[k, 1] - z0) * sz) / seg2
            if t < 0.0:
                t = 0.0
            elif t > 1.0:
                t = 1.0
        px = x0 + t * sx - objects[k, 0]
        pz = z0 + t * sz - objects[k, 1]
        if px * px + pz * pz <= r2:
            out[k] = True
    return out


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
