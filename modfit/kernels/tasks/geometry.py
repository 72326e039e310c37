"""The walkway's (distance, angle) state grid and its compiled geometry.

The conventions (positions ``(x, z)`` in metres, headings counter-clockwise
from ``+x`` in degrees, signed angles positive to the left, edge distances
negative inside an object) and the grid itself are described in
:mod:`modfit.tasks.walkway_geometry`, which re-exports these constants and
wraps the kernels for arrays. The plain-Python references are in
:mod:`modfit.kernels.reference.tasks.geometry`.
"""

from __future__ import annotations

import math

import numpy as np

from modfit.kernels.jit import njit

N_DIST_BINS = 21
N_ANGLE_BINS = 21
N_GRID_STATES = N_DIST_BINS * N_ANGLE_BINS  # 441
ABSENT_STATE = N_GRID_STATES  # 441: the module has no object
N_STATES = N_GRID_STATES + 1  # 442

EDGE_BIN = 1
"""Index of the first distance bin outside the object: the edge lies between the
first and the second bin (chapter)."""
D_NEAR = 0.05
"""Upper end of bin 1, the first bin outside the edge, in metres (ours)."""
D_FAR = 4.0
"""Distance from the edge where the last bin (20) begins, in metres (chapter: 4 m)."""
FOV_HALF_DEG = 50.0
"""Half the field of view: angles in (-50, 50) degrees are binned (chapter)."""
PATH_ANGLE_HALF_DEG = 180.0
"""The path module bins the full circle (chapter: all walking directions)."""

DIST_EDGES = np.concatenate(([0.0], np.geomspace(D_NEAR, D_FAR, N_DIST_BINS - EDGE_BIN - 1)))
"""The 20 inner boundaries of the 21 distance bins (metres from the edge).

Bin 0 is inside the object (``d < 0``), bin 1 is ``0 <= d < D_NEAR`` and
bins 2..19 are geometric from ``D_NEAR`` to ``D_FAR``; bin 20 is
``d >= D_FAR``. Bin ``k`` holds ``DIST_EDGES[k-1] <= d < DIST_EDGES[k]``.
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
# compiled scalar kernels
# ---------------------------------------------------------------------------


@njit(cache=True)
def wrap_deg_scalar(a: float) -> float:
    """Wrap an angle in degrees to ``(-180, 180]``."""
    r = a + 180.0
    r = r - 360.0 * math.floor(r / 360.0) - 180.0
    if r == -180.0:
        r = 180.0
    return r


@njit(cache=True)
def _bin_scalar(v: float, edges: np.ndarray) -> int:
    k = 0
    for e in edges:
        if v >= e:
            k += 1
        else:
            break
    return k


@njit(cache=True)
def distance_bin_scalar(d_edge: float) -> int:
    """Distance bin (0..20) of one edge distance in metres; -1 for NaN."""
    if math.isnan(d_edge):
        return -1
    return _bin_scalar(d_edge, DIST_EDGES)


@njit(cache=True)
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


@njit(cache=True)
def state_index_scalar(d_edge: float, angle_deg: float, half_range: float = FOV_HALF_DEG) -> int:
    """State index ``dist_bin * 21 + angle_bin``; :data:`ABSENT_STATE` for a NaN distance."""
    if math.isnan(d_edge):
        return ABSENT_STATE
    db = distance_bin_scalar(d_edge)
    ab = angle_bin_scalar(angle_deg, half_range)
    if ab < 0:  # object exactly at the walker: angle undefined, call it ahead
        ab = N_ANGLE_BINS // 2
    return db * N_ANGLE_BINS + ab


@njit(cache=True)
def _rel_angle(x: float, z: float, heading_deg: float, tx: float, tz: float) -> float:
    dx = tx - x
    dz = tz - z
    if dx == 0.0 and dz == 0.0:
        return 0.0
    return wrap_deg_scalar(math.degrees(math.atan2(dz, dx)) - heading_deg)


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True)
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
