"""The walker's compiled kernels against the plain-Python reference, and steps worked by hand.

The reference (:mod:`modfit.kernels.reference.walker`) is written from the
model's equations; every compiled helper, the likelihood (value and exact
gradient) and the walk are compared with it, on random inputs, edge cases and
real trials of the walkway VR data (issue 19).
"""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from walker_toys import later_samples_scrambled

from modfit.kernels import walker as kw
from modfit.kernels.reference import walker as ref
from modfit.models import walker as mw

REPO = Path(__file__).resolve().parents[1]
VR = REPO.parent / "shared" / "data" / "walkway-vr"
needs_data = pytest.mark.skipif(not VR.is_dir(), reason=f"walkway VR data not found at {VR}")
MODEL = mw.WalkerModel()
RADII = mw._radii()
FOV = math.radians(mw.TARGET_FOV_DEG)  # objects_in_view's field, one kind
FOVS = mw.fields_of_view()  # the walk's fields, by kind
FAST = settings(max_examples=40, deadline=None)


def _theta(**params) -> np.ndarray:
    return MODEL.theta(params)


def _path(rng, n=None, dup=0.2):
    """A random walkway: ``n`` waypoints, some repeated (zero-length segments)."""
    n = int(rng.integers(2, 9)) if n is None else n
    wp = [rng.normal(0.0, 2.0, 2)]
    for _ in range(n - 1):
        wp.append(wp[-1].copy() if rng.random() < dup else wp[-1] + rng.normal([1.0, 0.0], 1.0))
    return mw.path_arrays(np.array(wp))


def _random_theta(rng) -> np.ndarray:
    lo = np.array([p.lower for p in mw._PARAMETERS])
    hi = np.array([p.upper for p in mw._PARAMETERS])
    th = lo + rng.uniform(0.0, 1.0, lo.shape) * (hi - lo)
    th[[0, 2, 4, 6]] = rng.uniform(0.0, 10.0, 4)  # weights of a size the softmax can resolve
    return th


def _same_angle(a, b, tol=1e-12):
    return abs(ref.wrap(a - b)) <= tol


def test_constants_and_parameter_order_agree():
    assert (ref.TARGET, ref.OBSTACLE) == (kw.TARGET, kw.OBSTACLE)
    assert kw.N_PARAMS == 20 == len(mw._PARAMETERS)
    for name in ("w_path", "lookahead", "w_target", "gamma_target", "w_obstacle",
                 "gamma_obstacle", "kappa", "rho", "lapse", "v_pref", "relax", "momentum",
                 "stop_dist", "speed_sd", "bend_slow", "plan_step", "lapse_scale", "switch",
                 "attend_temp"):
        assert getattr(ref, name.upper()) == kw.PARAMS.index(name)


# -- (a) each helper against the reference ---------------------------------------------------
@FAST
@given(a=st.floats(-60.0, 60.0))
def test_wrap(a):
    k, r = kw.wrap(a), ref.wrap(a)
    assert -math.pi <= r < math.pi and -math.pi <= k <= math.pi
    assert _same_angle(k, r) and _same_angle(r, a, 1e-12 * max(1.0, abs(a)))


@FAST
@given(seed=st.integers(0, 2**32 - 1), frac=st.floats(-0.3, 1.3))
def test_path_point(seed, frac):
    wx, wz, cum = _path(np.random.default_rng(seed))
    s = frac * cum[-1]
    got, want = kw.path_point(wx, wz, cum, s), ref.path_point(wx, wz, cum, s)
    np.testing.assert_allclose(got[:4], want[:4], rtol=1e-12, atol=1e-12)
    assert got[4] == want[4]


def test_path_point_edges():
    # L-shaped, with a repeated waypoint at the corner and at the start
    wx, wz, cum = mw.path_arrays([[0, 0], [0, 0], [2, 0], [2, 0], [2, 2]])
    cases = {-1.0: (0, 0, False), 0.0: (0, 0, False), 1.0: (1, 0, True), 2.0: (2, 0, True),
             3.0: (2, 1, True), 4.0: (2, 2, False), 9.0: (2, 2, False)}
    for s, (x, z, inside) in cases.items():
        for f in (kw.path_point, ref.path_point):
            got = f(wx, wz, cum, s)
            assert got[:2] == pytest.approx((x, z), abs=1e-12) and got[4] == inside, (f, s)
        assert kw.path_point(wx, wz, cum, s) == pytest.approx(ref.path_point(wx, wz, cum, s))
    assert kw.path_point(wx, wz, cum, 3.0)[2:4] == pytest.approx((0.0, 1.0))  # the tangent


@FAST
@given(seed=st.integers(0, 2**32 - 1), frac=st.floats(-0.3, 1.3), back=st.floats(0.0, 1.0),
       ahead=st.floats(0.0, 3.0), jump=st.sampled_from([0.0, 0.3, 1.0]))
def test_track_progress(seed, frac, back, ahead, jump):
    rng = np.random.default_rng(seed)
    wx, wz, cum = _path(rng)
    x, z = rng.normal([wx.mean(), wz.mean()], 2.0)
    s_prev = frac * cum[-1]
    got = kw.track_progress(wx, wz, cum, x, z, s_prev, back, ahead, jump)
    assert got == pytest.approx(ref.track_progress(wx, wz, cum, x, z, s_prev, back, ahead, jump),
                                rel=1e-12, abs=1e-12)
    assert got >= s_prev


def test_track_progress_edges():
    wx, wz, cum = mw.path_arrays([[0, 0], [2, 0], [2, 0], [2, 2]])  # L, zero-length corner
    for f in (kw.track_progress, ref.track_progress):
        for jump in (0.0, 0.3):
            assert f(wx, wz, cum, 5.0, 5.0, 10.0, 0.3, 2.0, jump) == 10.0  # window past the end
            assert f(wx, wz, cum, 2.0, 3.0, 4.2, 0.3, 2.0, jump) == 4.2  # nearest is the end
            # zero-width window: (1, 0), 8 m away; the corner (2, 0) further on is 7 m away,
            # nearer by more than the jump but not within it of the walker: no jump
            assert f(wx, wz, cum, 9.0, 0.0, 1.0, 0.0, 0.0, jump) == 1.0
            assert f(wx, wz, cum, 2.1, 0.0, 1.0, 0.0, 0.0, jump) == (2.0 if jump else 1.0)
            assert f(wx, wz, cum, 2.0, 0.0, 1.9, 0.3, 2.0, jump) == pytest.approx(2.0)  # corner
        # a window before the path's start: nothing in it; with a jump, the nearest point
        # further on if within the jump, (2, 1) at arc length 3 for the walker at (2.2, 1)
        assert f(wx, wz, cum, 2.2, 1.0, -5.0, 0.3, 2.0, 0.0) == -5.0
        assert f(wx, wz, cum, 2.2, 1.0, -5.0, 0.3, 2.0, 0.3) == pytest.approx(3.0)
        assert f(wx, wz, cum, 2.5, 1.0, -5.0, 0.3, 2.0, 0.3) == -5.0


@FAST
@given(seed=st.integers(0, 2**32 - 1), h=st.floats(-4.0, 4.0), fov=st.floats(0.1, 3.2),
       view=st.floats(0.0, 6.0), nearest=st.booleans())
def test_objects_in_view(seed, h, fov, view, nearest):
    rng = np.random.default_rng(seed)
    objs = rng.uniform(-5.0, 5.0, (int(rng.integers(0, 12)), 2))
    alive = rng.random(len(objs)) < 0.8
    n = len(objs) + 3
    c, phi, kind = np.full(n, -9.0), np.full(n, -9.0), np.full(n, -9, np.int64)
    idx = np.full(n, -9, np.int64)
    c[:3] = [7.0, 8.0, 9.0]  # earlier entries are kept, new ones appended from index 3
    m = kw.objects_in_view(0.3, -0.2, h, objs, alive, fov, view, kw.OBSTACLE, nearest, c, phi,
                           kind, idx, 3)
    rc, rphi, rkind, rrows = ref.objects_in_view(0.3, -0.2, h, objs, alive, fov, view,
                                                 ref.OBSTACLE, nearest)
    assert m == 3 + len(rc) and list(c[:3]) == [7.0, 8.0, 9.0]
    np.testing.assert_allclose(c[3:m], rc, rtol=1e-13)
    np.testing.assert_allclose(phi[3:m], rphi, rtol=1e-12, atol=1e-13)
    assert list(kind[3:m]) == rkind == [kw.OBSTACLE] * len(rc)
    assert list(idx[3:m]) == rrows
    np.testing.assert_allclose(np.hypot(*(objs[rrows] - [0.3, -0.2]).T), rc, rtol=1e-13)


def test_objects_in_view_edges():
    # heading +x, 50 deg either side, 4 m: ahead (kept), behind, 60 deg left, 4.5 m ahead,
    # ahead but gone, exactly 4 m (kept), 40 deg right (kept)
    objs = np.array([[1.0, 0.0], [-1.0, 0.0], [math.cos(1.05), math.sin(1.05)], [4.5, 0.0],
                     [2.0, 0.0], [4.0, 0.0], [math.cos(-0.7), math.sin(-0.7)]])
    alive = np.array([True, True, True, True, False, True, True])
    buf = np.empty(7), np.empty(7), np.empty(7, np.int64), np.empty(7, np.int64)
    n = kw.objects_in_view(0.0, 0.0, 0.0, objs, alive, FOV, 4.0, kw.TARGET, False, *buf, 0)
    rc, rphi, rkind, rrows = ref.objects_in_view(0.0, 0.0, 0.0, objs, alive, FOV, 4.0,
                                                 ref.TARGET, False)
    assert n == 3 and buf[0][:n] == pytest.approx([1.0, 4.0, 1.0])
    assert buf[1][:n] == pytest.approx([0.0, 0.0, -0.7]) and list(buf[2][:n]) == [0, 0, 0]
    assert list(buf[3][:n]) == rrows == [0, 5, 6]
    assert rc == pytest.approx([1.0, 4.0, 1.0]) and rphi == pytest.approx([0.0, 0.0, -0.7])
    assert rkind == [0, 0, 0]
    # the nearest only: two at 1 m (the first kept); the gone one at 2 m would not count
    n = kw.objects_in_view(0.0, 0.0, 0.0, objs, alive, FOV, 4.0, kw.TARGET, True, *buf, 0)
    assert n == 1 and (buf[0][0], buf[1][0], buf[3][0]) == pytest.approx((1.0, 0.0, 0))
    assert ref.objects_in_view(0.0, 0.0, 0.0, objs, alive, FOV, 4.0, ref.TARGET, True) == (
        [pytest.approx(1.0)], [pytest.approx(0.0)], [0], [0])
    none = np.zeros(len(objs), bool)  # every object gone: nothing, nearest or not
    assert kw.objects_in_view(0.0, 0.0, 0.0, objs, none, FOV, 4.0, kw.TARGET, True, *buf, 5) == 5
    assert ref.objects_in_view(0.0, 0.0, 0.0, objs, none, FOV, 4.0, ref.TARGET, True) == (
        [], [], [], [])



@FAST
@given(seed=st.integers(0, 2**32 - 1), frac=st.floats(-0.2, 1.1), look=st.floats(0.2, 6.0),
       h=st.floats(-4.0, 4.0))
def test_path_angle(seed, frac, look, h):
    rng = np.random.default_rng(seed)
    wx, wz, cum = _path(rng)
    x, z = rng.normal([wx[0], wz[0]], 1.0)
    s = frac * cum[-1]
    phi, dphi = kw.path_angle(x, z, h, wx, wz, cum, s, look)
    rphi, rdphi = ref.path_angle(x, z, h, wx, wz, cum, s, look)
    assert _same_angle(phi, rphi) and dphi == pytest.approx(rdphi, rel=1e-10, abs=1e-12)


def test_path_angle_derivative_is_the_finite_difference():
    # L-shaped path, the walker at (1, -1) facing +x; on the second leg and clipped at the end
    wx, wz, cum = mw.path_arrays([[0, 0], [2, 0], [2, 2]])
    for look, clipped in ((2.3, False), (0.7, False), (5.0, True)):
        phi, dphi = kw.path_angle(1.0, -1.0, 0.0, wx, wz, cum, 0.5, look)
        e = 1e-6
        fd = (kw.path_angle(1.0, -1.0, 0.0, wx, wz, cum, 0.5, look + e)[0]
              - kw.path_angle(1.0, -1.0, 0.0, wx, wz, cum, 0.5, look - e)[0]) / (2 * e)
        assert dphi == pytest.approx(fd, abs=1e-7)
        assert (dphi == 0.0) == clipped
    # look-ahead point (2, 1.3): angle atan2(2.3, 1) from +x
    assert kw.path_angle(1.0, -1.0, 0.0, wx, wz, cum, 0.5, 2.8)[0] == pytest.approx(
        math.atan2(2.3, 1.0))


def _objects(rng, k):
    return (rng.uniform(0.0, 5.0, k), rng.uniform(-math.pi, math.pi, k),
            rng.integers(0, 2, k).astype(np.int64))


@FAST
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(0, 6), step=st.floats(0.0, 2.0))
def test_heading_utilities(seed, k, step):
    rng = np.random.default_rng(seed)
    th = _random_theta(rng)
    c, phi, kind = _objects(rng, k)
    radii = rng.uniform(0.01, 0.5, 2)
    r, phi_path = rng.uniform(-math.pi, math.pi, 2)
    U = np.empty(len(mw.GRID))
    kw.heading_utilities(th, mw.GRID, step, r, phi_path, c, phi, kind, k, radii, U)
    want = ref.heading_utilities(th, mw.GRID, step, r, phi_path, c, phi, kind, radii)
    np.testing.assert_allclose(U, want, rtol=1e-10, atol=1e-10)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(0, 6), step=st.floats(0.05, 2.0))
def test_utilities_and_their_derivatives(seed, k, step):
    # the likelihood's one-pass helper: the utilities as the reference's, the derivatives as
    # central differences of the reference's utilities: columns 0-7 in theta[0:8] (lookahead
    # through phi_path' = dphi), column 8 in the planning step
    rng = np.random.default_rng(seed)
    th = _random_theta(rng)
    c, phi, kind = _objects(rng, k)
    radii = rng.uniform(0.01, 0.5, 2)
    r, phi_path, dphi = rng.uniform(-math.pi, math.pi, 3)
    A = len(mw.GRID)
    U, dU = np.empty(A), np.empty((A, kw.N_HEADING))
    kw._utilities_and_grad(th, mw.GRID, step, r, phi_path, dphi, c, phi, kind, radii, U, dU)
    np.testing.assert_allclose(
        U, ref.heading_utilities(th, mw.GRID, step, r, phi_path, c, phi, kind, radii),
        rtol=1e-10, atol=1e-10)
    assert kw.N_HEADING == 9
    for j in range(kw.N_HEADING):
        e = 1e-6 * max(1.0, abs(th[j])) if j < 8 else 1e-7
        args = [[th.copy(), step, phi_path], [th.copy(), step, phi_path]]
        for sign, a in zip((1, -1), args, strict=True):
            if j == 1:
                a[2] += sign * e * dphi
            elif j == 8:
                a[1] += sign * e
            else:
                a[0][j] += sign * e
        up, down = (np.array(ref.heading_utilities(t, mw.GRID, st_, r, pp, c, phi, kind, radii))
                    for t, st_, pp in args)
        np.testing.assert_allclose(dU[:, j], (up - down) / (2 * e), rtol=1e-5, atol=2e-6,
                                   err_msg=str(j))


def test_heading_utilities_at_zero_step_length():
    # a step of 0: every turn ends where the walker stands, so the objects add the same to
    # every turn; inside an object's disc the distance is 0 (gamma ** 0 = 1)
    th = _theta(w_path=0.0, kappa=0.0, w_target=3.0, gamma_target=0.5, w_obstacle=2.0)
    c, phi = np.array([0.1, 1.0 + RADII[kw.OBSTACLE]]), np.array([0.4, -0.3])
    kind = np.array([kw.TARGET, kw.OBSTACLE])
    U = np.empty(len(mw.GRID))
    kw.heading_utilities(th, mw.GRID, 0.0, 0.0, 0.0, c, phi, kind, 2, RADII, U)
    np.testing.assert_allclose(U, 3.0 - 2.0 * 0.5, atol=1e-12)
    np.testing.assert_allclose(
        ref.heading_utilities(th, mw.GRID, 0.0, 0.0, 0.0, c, phi, kind, RADII), U, atol=1e-12)


@FAST
@given(seed=st.integers(0, 2**32 - 1), d_end=st.floats(-1.0, 20.0),
       phi=st.floats(-math.pi, math.pi))
def test_speed_mean(seed, d_end, phi):
    rng = np.random.default_rng(seed)
    th = _random_theta(rng)
    v, v2 = rng.uniform(0.0, 0.5, 2)
    assert kw.speed_mean(th, v, v2, d_end, phi) == pytest.approx(
        ref.speed_mean(th, v, v2, d_end, phi), rel=1e-12, abs=1e-15)


# -- (b, c) the likelihood on real trials ----------------------------------------------------
@pytest.fixture(scope="module")
def trials(walker_trials):
    return walker_trials


@pytest.fixture(scope="module")
def data(trials):
    return mw.walker_data(list(trials), subject="31")


def _compiled(th, d, want_grad=False):
    g = np.empty(kw.N_PARAMS)
    ll = kw.walker_loglik(th, mw.GRID, d.px, d.pz, d.h, d.r, d.ell, d.v, d.v2, d.s, d.d_end,
                          d.act, d.moving, d.trial_of, d.wp_ptr, d.wx, d.wz, d.wcum, d.obj_ptr,
                          d.obj_c, d.obj_phi, d.obj_kind, RADII, mw.MOVE_MIN, want_grad, g)
    return ll, g


def _reference(th, d):
    return ref.walker_loglik(th, mw.GRID, d.px, d.pz, d.h, d.r, d.ell, d.v, d.v2, d.s,
                             d.d_end, d.act, d.moving, d.trial_of, d.wp_ptr, d.wx, d.wz, d.wcum,
                             d.obj_ptr, d.obj_c, d.obj_phi, d.obj_kind, RADII, mw.MOVE_MIN)


def _turn_probs(th, d):
    """Each moving step's length and softmax probability (no lapse) of its turn (reference)."""
    out = []
    for t in np.flatnonzero(d.moving):
        a0, a1 = d.wp_ptr[d.trial_of[t]], d.wp_ptr[d.trial_of[t] + 1]
        phi, _ = ref.path_angle(d.px[t], d.pz[t], d.h[t], d.wx[a0:a1], d.wz[a0:a1],
                                d.wcum[a0:a1], d.s[t], th[1])
        o0, o1 = d.obj_ptr[t], d.obj_ptr[t + 1]
        U = ref.heading_utilities(th, mw.GRID, th[15], d.r[t], phi, d.obj_c[o0:o1],
                                  d.obj_phi[o0:o1], d.obj_kind[o0:o1], RADII)
        U = ref.tempered(U, ref.inverse_temperature(th, d.ell[t]))
        out.append((d.ell[t], ref.turn_probabilities(U, 0.0)[d.act[t]]))
    return out


POINTS = {
    "defaults": {},
    "at lower bounds": dict(lapse=0.0, bend_slow=0.0, w_target=0.0, relax=0.0, rho=-0.5,
                            plan_step=0.05, temp_power=0.0),
    "near bounds": dict(gamma_target=0.002, gamma_obstacle=0.998, momentum=-0.9, rho=1.45,
                        relax=0.99, stop_dist=0.06, lookahead=5.9, kappa=400.0, lapse=0.98,
                        speed_sd=0.45, bend_slow=19.0, v_pref=1.45, plan_step=1.95,
                        lapse_scale=9.9, temp_power=3.9),
    "strong modules": dict(w_path=40.0, lookahead=0.8, w_target=30.0, gamma_target=0.3,
                           w_obstacle=25.0, gamma_obstacle=0.6, kappa=5.0, rho=0.9, lapse=0.02,
                           v_pref=0.25, relax=0.4, momentum=0.3, stop_dist=2.0, speed_sd=0.05,
                           bend_slow=3.0, plan_step=1.0, lapse_scale=0.03),
}


@needs_data
@pytest.mark.parametrize("point", list(POINTS))
def test_loglik_matches_reference_on_real_trials(data, point):
    th = _theta(**POINTS[point])
    assert data.trial_of.max() == 1 and 0 < data.moving.sum() < data.n_obs
    assert np.bincount(data.obj_kind, minlength=2).min() > 0
    want = _reference(th, data)
    for flag in (False, True):
        assert _compiled(th, data, flag)[0] == pytest.approx(want, rel=1e-9)
    assert mw.loglik(th, data) == pytest.approx(want, rel=1e-9)


@needs_data
@pytest.mark.parametrize("point", list(POINTS))
def test_exact_gradient_is_the_finite_difference(data, point):
    th = _theta(**POINTS[point])
    _, g = _compiled(th, data, True)
    fd = np.empty(kw.N_PARAMS)
    for j in range(kw.N_PARAMS):
        e = 1e-6 * max(1.0, abs(th[j]))
        up, down = th.copy(), th.copy()
        up[j] += e
        down[j] -= e
        fd[j] = (_compiled(up, data)[0] - _compiled(down, data)[0]) / (2 * e)
    if th[8] == 0.0:
        # lapse = 0 is the edge of the log's domain (and turns of probability ~1e-14 make the
        # slope ~1e12): its derivative from the equations, sum over moving steps of
        # d/dlapse log((1 - l) p + l / A) at lapse = 0 with l = lapse f, f = exp(-max(ell -
        # move_min, 0) / lapse_scale): (1 / (A p) - 1) f
        A = len(mw.GRID)
        fd[8] = sum((1.0 / (A * p) - 1.0) * math.exp(-max(ell - mw.MOVE_MIN, 0.0) / th[16])
                    for ell, p in _turn_probs(th, data))
    err = np.abs(g - fd) / (1e-6 + 1e-6 * np.abs(fd))  # rounding in fd is ~1e-8 here
    assert np.all(err <= 1.0), dict(zip(kw.PARAMS, g - fd, strict=True))
    ll, sub = mw.loglik_grad(th, data, [1, 14, 15, 16])
    np.testing.assert_array_equal(sub, g[[1, 14, 15, 16]])


# -- (d) worked by hand ----------------------------------------------------------------------
def test_heading_utilities_by_hand():
    # one target 4 m straight ahead (radius 1), one obstacle 4 m to the left (radius 0.5),
    # a 3 m (planning) step; turns 0 (ahead), 90 (left), 180 (back), -90 (right)
    grid = np.array([0.0, math.pi / 2, math.pi, -math.pi / 2])
    radii = np.empty(2)
    radii[kw.TARGET], radii[kw.OBSTACLE] = 1.0, 0.5
    c = np.array([4.0, 4.0])
    phi = np.array([0.0, math.pi / 2])
    kind = np.array([kw.TARGET, kw.OBSTACLE])
    th = _theta(w_path=2.0, kappa=3.0, rho=0.5, w_target=8.0, gamma_target=0.5,
                w_obstacle=256.0, gamma_obstacle=0.25)
    r, phi_path = math.pi / 2, 0.0  # last turn 90 deg: persistence centred on rho r = 45 deg
    # target: edge distance from the step's end (3-4-5 triangles):
    #   ahead 4-3-1 = 0, left/right 5-1 = 4, back 4+3-1 = 6
    # obstacle: the step's closest approach to its centre, minus its radius:
    #   ahead, back and right pass nearest at the start: 4-0.5 = 3.5; left ends 1 m short: 0.5
    # target   8 * 0.5 ** d:    8, 1/2, 1/8, 1/2
    # obstacle 256 * 0.25 ** d: 256 / 2**7 = 2, 256 / 2 = 128, 2, 2
    # path 2 cos(a):            2, 0, -2, 0
    # persistence 3 cos(a - 45 deg): 3/sqrt2, 3/sqrt2, -3/sqrt2, -3/sqrt2
    q = 3.0 / math.sqrt(2.0)
    want = [2 + q + 8 - 2, 0 + q + 0.5 - 128, -2 - q + 0.125 - 2, 0 - q + 0.5 - 2]
    U = np.empty(4)
    kw.heading_utilities(th, grid, 3.0, r, phi_path, c, phi, kind, 2, radii, U)
    np.testing.assert_allclose(U, want, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        ref.heading_utilities(th, grid, 3.0, r, phi_path, c, phi, kind, radii), want,
        rtol=1e-12, atol=1e-12)


def test_a_move_into_an_obstacle_costs_more_the_deeper_it_cuts():
    # an obstacle 1 m ahead (radius 0.5) and a 2 m planned move: straight on passes through
    # its centre (closest approach 0, d = -0.5: 16 * 0.25 ** -0.5 = 32); 30 degrees off it
    # passes sin(30) = 0.5 m from the centre (d = 0, the edge: 16); 90 degrees off, the move
    # starts at its nearest point (d = 1 - 0.5: 8); with targets, reaching the disc is d = 0
    grid = np.array([0.0, math.pi / 6, math.pi / 2])
    radii = np.empty(2)
    radii[kw.TARGET], radii[kw.OBSTACLE] = 0.5, 0.5
    th = _theta(w_path=0.0, kappa=0.0, w_obstacle=16.0, gamma_obstacle=0.25, w_target=16.0,
                gamma_target=0.25)
    U = np.empty(3)
    one = (np.array([1.0]), np.array([0.0]))
    kw.heading_utilities(th, grid, 2.0, 0.0, 0.0, *one, np.array([kw.OBSTACLE]), 1, radii, U)
    np.testing.assert_allclose(U, [-32.0, -16.0, -8.0], rtol=1e-12)
    np.testing.assert_allclose(ref.heading_utilities(th, grid, 2.0, 0.0, 0.0, *one,
                                                     np.array([kw.OBSTACLE]), radii),
                               [-32.0, -16.0, -8.0], rtol=1e-12)
    # the target's end point distance: ahead ends 1 m past its centre (d = 0.5: 8)
    kw.heading_utilities(th, grid, 2.0, 0.0, 0.0, *one, np.array([kw.TARGET]), 1, radii, U)
    assert U[0] == pytest.approx(8.0, rel=1e-12)


@FAST
@given(seed=st.integers(0, 2**32 - 1), ell=st.floats(0.0, 1.0))
def test_lapse_at(seed, ell):
    th = _random_theta(np.random.default_rng(seed))
    assert kw.lapse_at(th, ell, mw.MOVE_MIN) == pytest.approx(
        ref.lapse_at(th, ell, mw.MOVE_MIN), rel=1e-13, abs=0.0)


def test_lapse_at_by_hand():
    # lapse 0.2, scale 0.1: at or below move_min the full 0.2; 0.1 ln 2 past it, half
    th = _theta(lapse=0.2, lapse_scale=0.1)
    for f in (kw.lapse_at, ref.lapse_at):
        assert f(th, 0.01, 0.05) == f(th, 0.05, 0.05) == pytest.approx(0.2)
        assert f(th, 0.05 + 0.1 * math.log(2.0), 0.05) == pytest.approx(0.1)


def test_inverse_temperature_by_hand():
    # temp_power 2: a 0.5 m step's utilities count 4x, a 0.125 m step's 1/4; the 0.25 m
    # reference step's as they are; temp_power 0: every step's as they are
    th = _theta(temp_power=2.0)
    assert kw.inverse_temperature(th, 0.5) == pytest.approx((4.0, math.log(2.0)))
    assert kw.inverse_temperature(th, 0.125) == pytest.approx((0.25, -math.log(2.0)))
    assert kw.inverse_temperature(th, 0.25)[0] == ref.inverse_temperature(th, 0.25) == 1.0
    assert ref.inverse_temperature(th, 0.5) == pytest.approx(4.0)
    assert kw.inverse_temperature(_theta(temp_power=0.0), 0.07)[0] == 1.0
    # two turns of utilities 0 and ln 3 at a 0.5 m step: softmax(4 U) = (1, 81) / 82
    p = ref.turn_probabilities(ref.tempered([0.0, math.log(3.0)], 4.0), 0.0)
    assert p == pytest.approx([1 / 82, 81 / 82])


def test_speed_mean_by_hand():
    # d_end = stop_dist ln 2: 1 - exp(-ln 2) = 1/2; look-ahead 60 deg off and bend_slow 2 ln 2:
    # exp(-2 ln 2 (1 - 1/2)) = 1/2; target speed 0.4 * 1/2 * 1/2 = 0.1
    # mean: 0.3 + 0.5 (0.1 - 0.3) + 0.25 (0.3 - 0.2) = 0.3 - 0.1 + 0.025 = 0.225
    th = _theta(v_pref=0.4, relax=0.5, momentum=0.25, stop_dist=2.0, bend_slow=2 * math.log(2))
    for f in (kw.speed_mean, ref.speed_mean):
        assert f(th, 0.3, 0.2, 2.0 * math.log(2.0), math.pi / 3) == pytest.approx(0.225)
        assert f(th, 0.3, 0.2, -1.0, 0.0) == pytest.approx(0.3 - 0.15 + 0.025)  # at the end


def test_track_progress_on_an_l_shaped_path():
    # (0, 0) -> (2, 0) -> (2, 2): arc length 0..2 along x, 2..4 up the second leg
    wx, wz, cum = mw.path_arrays([[0, 0], [2, 0], [2, 2]])
    for f in (kw.track_progress, ref.track_progress):
        # window [1.2, 3.5]; the first leg's nearest is the corner (d^2 = 0.25 + 1), the
        # second leg's is (2, 1) (d^2 = 0.25), at arc length 2 + 1 = 3
        assert f(wx, wz, cum, 2.5, 1.0, 1.5, 0.3, 2.0, 0.0) == pytest.approx(3.0)
        # (2, 1.9) is past the window's end: the nearest in it is (2, 1.5), arc length 3.5
        assert f(wx, wz, cum, 2.5, 1.9, 1.5, 0.3, 2.0, 0.0) == pytest.approx(3.5)
        # nearest in the window is (1.2, 0) at 1.2 < s_prev: progress never goes back
        assert f(wx, wz, cum, 0.5, 0.5, 1.5, 0.3, 2.0, 0.0) == 1.5
        # a point beside the first leg: its foot (0.7, 0)
        assert f(wx, wz, cum, 0.7, -0.4, 0.5, 0.3, 2.0, 0.0) == pytest.approx(0.7)


def test_track_progress_jumps_across_a_bend():
    # a U: (0, 0) -> (2, 0) -> (2, 2) -> (0, 2), arc lengths 0, 2, 4, 6. The walker at
    # (0.2, 1.8) with s_prev = 0.5 and window [0.2, 1.5]: in the window the nearest point is
    # (0.2, 0) (1.8 m away, arc length 0.2 < s_prev, so progress stays 0.5); further on,
    # [1.5, 6], the nearest is (0.2, 2) at arc length 4 + 1.8 = 5.8, 0.2 m away
    wx, wz, cum = mw.path_arrays([[0, 0], [2, 0], [2, 2], [0, 2]])
    for f in (kw.track_progress, ref.track_progress):
        assert f(wx, wz, cum, 0.2, 1.8, 0.5, 0.3, 1.0, 0.0) == 0.5  # no jumping
        # jump 0.3: 0.2 <= 0.3 and 0.2 + 0.3 < 1.8
        assert f(wx, wz, cum, 0.2, 1.8, 0.5, 0.3, 1.0, 0.3) == pytest.approx(5.8)
        assert f(wx, wz, cum, 0.2, 1.8, 0.5, 0.3, 1.0, 0.1) == 0.5  # 0.2 m is beyond 0.1
        assert f(wx, wz, cum, 0.2, 1.8, 0.5, 0.3, 1.0, 1.7) == 0.5  # 0.2 + 1.7 > 1.8
        # at (0.2, 1.5) the far point is 0.5 m away: beyond a 0.3 m jump although 1.5 m nearer
        assert f(wx, wz, cum, 0.2, 1.5, 0.5, 0.3, 1.0, 0.3) == 0.5


def _walk(fn, th, state, n, targets=None, obstacles=None, waypoints=((0, 0), (10, 0)),
          sampled=False, uniforms=None, normals=None, stop_radius=0.0, nearest=True,
          attend=False, att0=None, att_uniforms=None):
    wx, wz, cum = mw.path_arrays(waypoints)
    targets = np.zeros((0, 2)) if targets is None else np.asarray(targets, float)
    obstacles = np.zeros((0, 2)) if obstacles is None else np.asarray(obstacles, float)
    xy, hh = np.full((n + 1, 2), np.nan), np.full(n + 1, np.nan)
    res = fn(th, mw.GRID, *state, targets, obstacles, wx, wz, cum, n, sampled,
             np.zeros(n) if uniforms is None else uniforms,
             np.zeros(n) if normals is None else normals, FOVS, mw.VIEW_RANGE, nearest, RADII,
             mw.PROGRESS_BACK, mw.PROGRESS_AHEAD, mw.PROGRESS_JUMP, mw.MOVE_MIN, mw.HEADING_MIN,
             stop_radius, attend, np.zeros(len(targets) + 1) if att0 is None else att0,
             np.zeros((max(n, 1), 3)) if att_uniforms is None else att_uniforms, xy, hh)
    return res, xy, hh


def test_expected_step_on_a_straight_path_by_hand():
    # on the centre line, heading down the path, last turn 0: every utility is symmetric in
    # the turn (path pull at 0, persistence at rho * 0), so the circular mean turn is 0; the
    # look-ahead angle is 0, so no slowing for the bend; d_end = 10:
    # mu = 0.2 + 0.1 (0.3 (1 - exp(-10)) - 0.2) + 0.2 (0.2 - 0.15)
    th = _theta(v_pref=0.3, relax=0.1, momentum=0.2, stop_dist=1.0, bend_slow=2.0)
    mu = 0.2 + 0.1 * (0.3 * (1 - math.exp(-10.0)) - 0.2) + 0.2 * 0.05
    for fn in (kw.walker_walk, ref.walker_walk):
        res, xy, hh = _walk(fn, th, (0.0, 0.0, 0.0, 0.0, 0.2, 0.15, 0.0), 1)
        assert res == (1, 0, 0)
        np.testing.assert_allclose(xy, [[0.0, 0.0], [mu, 0.0]], atol=1e-12)
        assert abs(hh[1]) < 1e-12


def test_a_move_shorter_than_heading_min_keeps_the_heading():
    # as in the recordings (trial_states): the same carried turn as the next test, but a
    # walker slowing from 0.01 m per step (relax 1, v_pref ~0) moves 5 deg left of its
    # heading and keeps the heading; its next last turn is 0
    th = _theta(w_path=0.0, kappa=5.0, rho=0.5, lapse=0.1, v_pref=0.011, relax=1.0,
                momentum=0.0, stop_dist=0.05, bend_slow=0.0, lookahead=1.5)
    ten = math.radians(10.0)
    for fn in (kw.walker_walk, ref.walker_walk):
        res, xy, hh = _walk(fn, th, (0.0, 0.0, ten, 0.0, 0.01, 0.01, 0.0), 2)
        ell = np.hypot(*(xy[1] - xy[0]))
        assert ell < mw.HEADING_MIN
        assert math.atan2(xy[1, 1], xy[1, 0]) == pytest.approx(math.radians(15.0), abs=1e-9)
        assert hh[1] == pytest.approx(ten, abs=1e-12) and hh[2] == pytest.approx(ten, abs=1e-12)


def test_expected_step_carries_the_last_turn_by_hand():
    # no path pull, no objects: U(a) = kappa cos(a - rho r); with r = 10 deg and rho = 0.5 the
    # distribution is symmetric about the grid turn 5 deg, so the circular mean turn is 5 deg
    # and the heading goes 10 -> 15 deg. The look-ahead point (1.5, 0) is 10 deg right of the
    # heading: the target speed is 0.2 (1 - exp(-10)) exp(-0.5 (1 - cos 10 deg))
    th = _theta(w_path=0.0, kappa=5.0, rho=0.5, lapse=0.1, v_pref=0.2, relax=0.1,
                momentum=0.0, stop_dist=1.0, bend_slow=0.5, lookahead=1.5)
    ten = math.radians(10.0)
    target = 0.2 * (1 - math.exp(-10.0)) * math.exp(-0.5 * (1 - math.cos(ten)))
    mu = 0.2 + 0.1 * (target - 0.2)
    h1 = math.radians(15.0)
    for fn in (kw.walker_walk, ref.walker_walk):
        res, xy, hh = _walk(fn, th, (0.0, 0.0, ten, 0.0, 0.2, 0.2, 0.0), 1)
        np.testing.assert_allclose(xy[1], [mu * math.cos(h1), mu * math.sin(h1)], atol=1e-12)
        assert hh[1] == pytest.approx(h1, abs=1e-12)


# -- (e) the walk against the reference ------------------------------------------------------
@needs_data
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_walk_matches_reference_on_a_real_scene(trials, seed):
    nearest = seed != 1
    trial = trials[0]
    st_ = mw.trial_states(trial)
    rng = np.random.default_rng(seed)
    th = _random_theta(rng) if seed else _theta()
    th[9] = rng.uniform(0.1, 0.3)  # a walking speed: the walk gets through the scene
    o, n = 2 + 10 * seed, 80
    state = MODEL.start_state(trial, o, st_)
    u, z = rng.uniform(0.0, 1.0, n), rng.standard_normal(n)
    for sampled in (True, False):
        out = []
        for fn in (kw.walker_walk, ref.walker_walk):
            xy, hh = np.full((n + 1, 2), np.nan), np.full(n + 1, np.nan)
            res = fn(th, mw.GRID, *state, trial.targets[o], trial.obstacles[o], st_.wx, st_.wz,
                     st_.cum, n, sampled, u, z, FOVS, mw.VIEW_RANGE, nearest, RADII,
                     mw.PROGRESS_BACK, mw.PROGRESS_AHEAD, mw.PROGRESS_JUMP, mw.MOVE_MIN,
                     mw.HEADING_MIN, mw.STOP_RADIUS, False, np.zeros(len(trial.targets[o]) + 1),
                     np.zeros((n, 3)), xy, hh)
            out.append((res, xy, hh))
        (res, xy, hh), (rres, rxy, rhh) = out
        assert res == rres
        np.testing.assert_allclose(xy, rxy, rtol=0, atol=1e-9)
        np.testing.assert_allclose(hh, rhh, rtol=0, atol=1e-9)


@pytest.mark.parametrize("nearest", [True, False])
def test_sampled_walk_matches_reference_with_objects(nearest):
    # a random scene along a random path: the same uniforms and normals give the same walk
    rng = np.random.default_rng(8)
    wp = np.cumsum(rng.normal([0.4, 0.0], 0.3, (12, 2)), axis=0)
    T, O = wp[3:9] + rng.normal(0, 0.15, (6, 2)), wp[2:10] + rng.normal(0, 0.15, (8, 2))
    th = _theta(w_target=5.0, w_obstacle=2.0, lapse=0.4, lapse_scale=1.0, v_pref=0.25,
                speed_sd=0.05)
    u, z = rng.uniform(0, 1, 60), rng.standard_normal(60)
    state = (wp[0, 0], wp[0, 1], 0.0, 0.0, 0.2, 0.2, 0.0)
    a = _walk(kw.walker_walk, th, state, 60, T, O, wp, True, u, z, 0.5, nearest)
    b = _walk(ref.walker_walk, th, state, 60, T, O, wp, True, u, z, 0.5, nearest)
    assert a[0] == b[0] and a[0][1] > 0 and a[0][2] > 0  # targets and obstacles touched
    np.testing.assert_allclose(a[1], b[1], rtol=0, atol=1e-9)


# -- (f) causality, (g) touched objects are gone ---------------------------------------------
@needs_data
def test_predicted_route_uses_no_later_sample(trials):
    trial = trials[0]
    o, n = 30, 40
    changed = later_samples_scrambled(trial, o)
    params = {"w_target": 5.0, "w_obstacle": 5.0}
    want = MODEL.predict_route(params, trial, o, n)
    np.testing.assert_array_equal(MODEL.predict_route(params, changed, o, n), want)
    # ... and the test can tell: moving sample `origin` itself changes the route
    xy2 = trial.xy.copy()
    xy2[o] += 0.05
    moved = dataclasses.replace(trial, xy=xy2)
    assert np.abs(MODEL.predict_route(params, moved, o, n) - want).max() > 0.01


def test_a_target_straight_ahead_is_collected_once():
    # straight path, the walker on it heading down it, a target and then an obstacle on the
    # centre line: utilities are symmetric, so it walks straight through both (0.1 m steps,
    # several of them inside each disc), each counted once and gone after
    th = _theta(v_pref=0.1, relax=0.5, momentum=0.0, w_target=2.0, w_obstacle=1.0)
    for fn in (kw.walker_walk, ref.walker_walk):
        res, xy, _ = _walk(fn, th, (0.0, 0.0, 0.0, 0.0, 0.1, 0.1, 0.0), 40,
                           targets=[[1.0, 0.0]], obstacles=[[2.5, 0.0]])
        assert res == (40, 1, 1)
        np.testing.assert_allclose(xy[:, 1], 0.0, atol=1e-9)
        assert xy[-1, 0] > 3.0


def test_a_whole_trial_walk_stops_where_its_progress_nears_the_path_end():
    # 0.8 m beside the end of a straight path (outside the 0.5 m stop radius), heading on:
    # its progress (9.9 m) is within 0.5 m of the path's end, so the walk stops at once
    th = _theta(w_path=0.0, kappa=50.0, rho=0.0, v_pref=0.2, relax=0.0, momentum=0.0)
    for fn in (kw.walker_walk, ref.walker_walk):
        res, xy, _ = _walk(fn, th, (9.9, 0.8, 0.0, 0.0, 0.2, 0.2, 9.9), 10, stop_radius=0.5)
        assert res[0] == 0
        np.testing.assert_allclose(xy, np.repeat([[9.9, 0.8]], 11, axis=0))
        res, xy, _ = _walk(fn, th, (9.0, 0.8, 0.0, 0.0, 0.2, 0.2, 9.0), 10, stop_radius=0.5)
        assert res[0] == 3  # 9.0 -> 9.2 -> 9.4 -> 9.6 (within 0.5 m of 10 m): stops
