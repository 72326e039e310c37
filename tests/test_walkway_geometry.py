"""Hand-worked checks of the walkway geometry (modfit.tasks.walkway_geometry)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from modfit.kernels.reference.tasks import geometry as reference
from modfit.tasks import walkway_geometry as g


def test_constants():
    assert g.N_STATES == 442 and g.ABSENT_STATE == 441 and g.N_GRID_STATES == 441
    assert g.DIST_EDGES.shape == (20,) and g.ANGLE_EDGES.shape == (20,)
    assert np.all(np.diff(g.DIST_EDGES) > 0)
    # the chapter: the edge is the boundary between the first and the second bin
    assert g.EDGE_BIN == 1 and g.DIST_EDGES[0] == 0.0
    assert g.DIST_EDGES[-1] == 4.0
    assert g.DIST_CENTRES.shape == (21,) and np.all(np.diff(g.DIST_CENTRES) > 0)
    assert g.ANGLE_CENTRES[10] == pytest.approx(0.0, abs=1e-12)
    for k in range(21):  # every centre falls into its own bin
        assert g.distance_bin(g.DIST_CENTRES[k]) == k
        assert g.angle_bin(g.ANGLE_CENTRES[k]) == k
        assert g.angle_bin(g.PATH_ANGLE_CENTRES[k], 180.0) == k


def test_distance_bins_hand_worked():
    assert g.distance_bin(-0.15) == 0  # deep inside
    assert g.distance_bin(-1e-9) == 0  # just inside the edge: still the first bin
    assert g.distance_bin(0.0) == 1  # at the edge: the second bin
    assert g.distance_bin(0.04) == 1
    assert g.distance_bin(0.05) == 2
    # geometric from 0.05 to 4 m in 18 bins: ratio (4 / 0.05) ** (1 / 18) = 1.2757...
    ratio = (4.0 / 0.05) ** (1 / 18)
    assert g.distance_bin(0.05 * ratio - 1e-9) == 2 and g.distance_bin(0.05 * ratio) == 3
    assert g.distance_bin(3.99) == 19
    assert g.distance_bin(4.0) == 20 and g.distance_bin(50.0) == 20
    assert g.distance_bin(np.nan) == -1
    r = g.DIST_EDGES[2:] / g.DIST_EDGES[1:-1]
    np.testing.assert_allclose(r, ratio)


def test_angle_bins_hand_worked():
    w = 100.0 / 21
    assert g.angle_bin(0.0) == 10
    assert g.angle_bin(w / 2 - 1e-9) == 10 and g.angle_bin(w / 2 + 1e-9) == 11
    assert g.angle_bin(49.9) == 20 and g.angle_bin(-49.9) == 0
    assert g.angle_bin(120.0) == 20 and g.angle_bin(-120.0) == 0  # clipped
    assert g.angle_bin(360.0) == 10  # wrapped
    assert g.angle_bin(90.0, 180.0) == 15
    assert g.angle_bin(-180.0, 180.0) == 20  # -180 is +180
    assert list(g.angle_bin([-10.0, 10.0])) == [8, 12]


def test_state_index():
    assert g.state_index(0.0, 0.0) == 1 * 21 + 10
    assert g.state_index(10.0, -90.0) == 20 * 21 + 0
    assert g.state_index(np.nan, np.nan) == g.ABSENT_STATE
    s = g.state_index(np.array([0.0, np.nan, 5.0]), np.array([0.0, 0.0, 49.0]))
    assert s.tolist() == [31, 441, 440]


def test_compiled_equals_reference_and_vector():
    rng = np.random.default_rng(3)
    d = np.r_[rng.uniform(-0.5, 6.0, 300), g.DIST_EDGES, np.nan]
    a = np.r_[rng.uniform(-400.0, 400.0, 300), g.ANGLE_EDGES + 0.01, np.nan]
    for half in (50.0, 180.0):
        vec = g.state_index(d, a, half)
        for di, ai, v in zip(d, a, vec, strict=True):
            assert g.state_index_scalar(di, ai, half) == v
            ref = reference.state_index(di, ai, half, g.DIST_EDGES.tolist(), g.ABSENT_STATE)
            assert ref == v
    for ai in a[:-1]:
        assert g.wrap_deg_scalar(ai) == pytest.approx(g.wrap_deg(ai), abs=1e-9)
        assert reference.wrap_deg(ai) == pytest.approx(g.wrap_deg(ai), abs=1e-9)


def test_nearest_object_and_angle_convention():
    objs = np.array([[1.0, 1.0], [2.0, 0.0], [0.0, -0.5]])
    k, d, a = g.nearest_object([0.0, 0.0], 0.0, objs, 0.1)
    assert k == 2 and d == pytest.approx(0.4) and a == pytest.approx(-90.0)  # right
    k, d, a = g.nearest_object([0.0, 0.0], 0.0, objs, 0.1, alive=[True, True, False])
    assert k == 0 and d == pytest.approx(math.sqrt(2) - 0.1) and a == pytest.approx(45.0)  # left
    k, d, a = g.nearest_object([0.0, 0.0], 90.0, objs[:2], 0.1)  # heading +z
    assert a == pytest.approx(-45.0)
    assert g.nearest_object([0, 0], 0, np.zeros((0, 2)), 0.1)[0] == -1


def test_nearest_path_point():
    wp = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    seg, s, d, a = g.nearest_path_point([0.5, 0.3], 0.0, wp, half_width=0.1)
    assert seg == 0 and s == pytest.approx(0.5) and d == pytest.approx(0.2)
    assert a == pytest.approx(-90.0)
    seg, s, d, a = g.nearest_path_point([1.2, 0.5], 90.0, wp, 0.1, lookahead=0.5)
    assert seg == 1 and s == pytest.approx(1.5) and d == pytest.approx(0.1)
    assert a == pytest.approx(math.degrees(math.atan2(0.5, -0.2)) - 90.0)
    # lookahead clipped at the path's end
    seg, s, d, a = g.nearest_path_point([0.5, 0.0], 0.0, wp, 0.1, lookahead=100.0)
    assert a == pytest.approx(math.degrees(math.atan2(1.0, 0.5)))


def test_segment_hits():
    objs = np.array([[0.5, 0.05], [0.5, 0.5], [1.3, 0.0]])
    hits = g.segment_hits([0.0, 0.0], [1.0, 0.0], objs, 0.1)
    assert hits.tolist() == [True, False, False]


def test_distance_after_move_law_of_cosines():
    assert g.distance_after_move(1.0, 0.0, 0.0, 0.2) == pytest.approx(0.8)
    assert g.distance_after_move(1.0, 0.0, 180.0, 0.2) == pytest.approx(1.2)
    assert g.distance_after_move(1.0, 90.0, 0.0, 0.2) == pytest.approx(math.sqrt(1.04))
    turns = np.array([-15.0, -7.5, 0.0, 7.5, 15.0])
    out = g.distance_after_move(
        np.array([1.0, 2.0])[:, None], np.array([30.0, -20.0])[:, None], turns, 0.2
    )
    assert out.shape == (2, 5)
    # agrees with moving a point and measuring
    for i, (d, a) in enumerate([(1.0, 30.0), (2.0, -20.0)]):
        obj = d * np.array([math.cos(math.radians(a)), math.sin(math.radians(a))])
        for j, t in enumerate(turns):
            p = 0.2 * np.array([math.cos(math.radians(t)), math.sin(math.radians(t))])
            assert out[i, j] == pytest.approx(np.hypot(*(obj - p)))
