"""Plain-Python walkway geometry, written from the definitions (not from the kernels).

Points are ``(x, z)`` tuples; headings and angles are in degrees, counter-
clockwise from ``+x``; distances are to an object's edge.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Point = tuple[float, float]


def wrap_deg(a: float) -> float:
    """The angle equal to ``a`` modulo 360 in ``(-180, 180]``."""
    while a > 180.0:
        a -= 360.0
    while a <= -180.0:
        a += 360.0
    return a


def distance_bin(d_edge: float, edges: Sequence[float]) -> int:
    """How many bin boundaries lie at or below ``d_edge`` (-1 for NaN)."""
    if math.isnan(d_edge):
        return -1
    return sum(1 for e in edges if d_edge >= e)


def angle_bin(angle: float, half_range: float, n_bins: int = 21) -> int:
    """Which of ``n_bins`` equal bins over ``(-half_range, half_range)`` holds the angle.

    Angles beyond the range go into the outermost bin on their side; -1 for NaN.
    """
    if math.isnan(angle):
        return -1
    a = wrap_deg(angle)
    width = 2.0 * half_range / n_bins
    for k in range(n_bins):
        if a < -half_range + (k + 1) * width:
            return k
    return n_bins - 1


def state_index(d_edge: float, angle: float, half_range: float, edges: Sequence[float],
                absent: int, n_angle_bins: int = 21) -> int:
    """``distance_bin * n_angle_bins + angle_bin``; ``absent`` for NaN distance.

    An undefined angle (object at the walker's own position) counts as ahead.
    """
    if math.isnan(d_edge):
        return absent
    ab = angle_bin(angle, half_range, n_angle_bins)
    if ab < 0:
        ab = n_angle_bins // 2
    return distance_bin(d_edge, edges) * n_angle_bins + ab


def bearing(pos: Point, heading: float, target: Point) -> float:
    """Signed angle from the heading to the direction of ``target`` (0 if on it)."""
    dx, dz = target[0] - pos[0], target[1] - pos[1]
    if dx == 0.0 and dz == 0.0:
        return 0.0
    return wrap_deg(math.degrees(math.atan2(dz, dx)) - heading)


def nearest_object(pos: Point, heading: float, objects: Sequence[Point],
                   alive: Sequence[bool], radius: float) -> tuple[int, float, float]:
    """``(index, edge distance, bearing)`` of the nearest alive object; ``(-1, nan, nan)``."""
    candidates = [(math.dist(pos, o), k) for k, o in enumerate(objects) if alive[k]]
    if not candidates:
        return -1, math.nan, math.nan
    d, k = min(candidates)
    return k, d - radius, bearing(pos, heading, objects[k])


def closest_point_on_segment(p: Point, a: Point, b: Point) -> tuple[Point, float]:
    """The point of segment ``a-b`` closest to ``p`` and its fraction along the segment."""
    sx, sz = b[0] - a[0], b[1] - a[1]
    length2 = sx * sx + sz * sz
    t = 0.0 if length2 == 0.0 else ((p[0] - a[0]) * sx + (p[1] - a[1]) * sz) / length2
    t = min(1.0, max(0.0, t))
    return (a[0] + t * sx, a[1] + t * sz), t


def point_at_arc_length(waypoints: Sequence[Point], s: float) -> Point:
    """The centre-line point at arc length ``s`` (clipped to the path's ends)."""
    walked = 0.0
    for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
        length = math.dist(a, b)
        if length > 0.0 and walked + length >= s:
            t = (s - walked) / length
            return a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
        walked += length
    return waypoints[-1]


def nearest_path(pos: Point, heading: float, waypoints: Sequence[Point], half_width: float,
                 lookahead: float) -> tuple[int, float, float, float]:
    """``(segment, arc length, edge distance, bearing of the look-ahead point)``.

    The nearest centre-line point (first segment on ties), its arc length,
    its distance minus ``half_width``, and the bearing of the point
    ``lookahead`` metres further along the path.
    """
    best = None
    walked = 0.0
    for k, (a, b) in enumerate(zip(waypoints[:-1], waypoints[1:], strict=True)):
        q, t = closest_point_on_segment(pos, a, b)
        d = math.dist(pos, q)
        if best is None or d < best[0]:
            best = (d, k, walked + t * math.dist(a, b))
        walked += math.dist(a, b)
    if best is None:
        raise ValueError("a path needs at least two waypoints")
    d, k, s = best
    target = point_at_arc_length(waypoints, min(s + lookahead, walked))
    return k, s, d - half_width, bearing(pos, heading, target)


def segment_hits(p0: Point, p1: Point, objects: Sequence[Point], alive: Sequence[bool],
                 radius: float) -> list[bool]:
    """For each object: alive and its disc touches the straight segment ``p0 -> p1``."""
    return [
        bool(alive[k]) and math.dist(closest_point_on_segment(o, p0, p1)[0], o) <= radius
        for k, o in enumerate(objects)
    ]
