"""The attending walker (``walkway-walker-attend``): its target module pursues one target.

The compiled forward algorithm (:mod:`modfit.kernels.walker_attention`)
against the plain-Python reference, its exact gradient against finite
differences, the choice and the attention's step worked by hand, the walk
against the reference, and the route prediction's causality.
"""

import math

import numpy as np
import pytest
from walker_toys import later_samples_scrambled

from modfit.kernels import walker as kw
from modfit.kernels import walker_attention as kwa
from modfit.kernels.reference import walker as ref
from modfit.kernels.reference import walker_attention as refa
from modfit.models import walker as mw
from modfit.models.registry import get_model

MODEL = get_model("walkway-walker-attend")
NEAREST = get_model("walkway-walker")
RADII = mw._radii()
FOV = math.radians(mw.TARGET_FOV_DEG)  # objects_in_view's field, one kind
FOVS = mw.fields_of_view()  # the walk's fields, by kind


@pytest.fixture(scope="module")
def trials(walker_trials):
    return walker_trials


@pytest.fixture(scope="module")
def data(trials):
    return mw.walker_data(list(trials), subject="31", attention=True)


def _compiled(th, d, want_grad=False):
    g = np.empty(kw.N_PARAMS)
    ll = kwa.attention_loglik(
        th, mw.GRID, d.px, d.pz, d.h, d.r, d.ell, d.v, d.v2, d.s, d.d_end, d.act, d.moving,
        d.trial_of, d.wp_ptr, d.wx, d.wz, d.wcum, d.obj_ptr, d.obj_c, d.obj_phi, d.obj_kind,
        d.obj_id, d.n_ids, RADII, mw.MOVE_MIN, want_grad, g, False, np.empty((0, 1)),
        np.empty(0))
    return ll, g


def _reference(th, d):
    return refa.attention_loglik(
        th, mw.GRID, d.px, d.pz, d.h, d.r, d.ell, d.v, d.v2, d.s, d.d_end, d.act, d.moving,
        d.trial_of, d.wp_ptr, d.wx, d.wz, d.wcum, d.obj_ptr, d.obj_c, d.obj_phi, d.obj_kind,
        d.obj_id, RADII, mw.MOVE_MIN)


POINTS = {
    "defaults": {},
    "pursuing": dict(w_target=12.0, gamma_target=0.6, switch=0.05, attend_temp=0.5,
                     w_obstacle=6.0, gamma_obstacle=0.3, lapse=0.2),
    "near bounds": dict(w_target=40.0, gamma_target=0.99, switch=0.999, attend_temp=90.0,
                        kappa=80.0, lapse=0.9, lapse_scale=0.02, plan_step=1.5),
    "hardly switching": dict(w_target=5.0, switch=0.001, attend_temp=0.05),
}


def test_the_data_hold_every_target_in_view_with_its_identity(data, trials):
    assert data.attention and data.n_ids == 12
    kinds = data.obj_kind
    n_targets = [int((kinds[a:b] == kw.TARGET).sum())
                 for a, b in zip(data.obj_ptr[:-1], data.obj_ptr[1:], strict=True)]
    assert max(n_targets) > 1  # more than the nearest
    assert np.all(data.obj_id[kinds == kw.TARGET] >= 0)
    assert np.all(data.obj_id[kinds == kw.OBSTACLE] == -1)
    for t in range(data.n_obs):  # the targets come first in each step's list
        k = kinds[data.obj_ptr[t]:data.obj_ptr[t + 1]]
        assert np.all(np.diff(k) >= 0)
    # an identity is one place in its trial
    ids = mw.target_ids(trials[0])
    where = {}
    for t, targets in enumerate(trials[0].targets):
        for i, xy in zip(ids[t], targets, strict=True):
            where.setdefault(int(i), xy)
            np.testing.assert_array_equal(where[int(i)], xy)


@pytest.mark.parametrize("point", list(POINTS))
def test_loglik_matches_reference_on_real_trials(data, point):
    th = MODEL.theta(POINTS[point])
    want = _reference(th, data)
    for flag in (False, True):
        assert _compiled(th, data, flag)[0] == pytest.approx(want, rel=1e-9)
    assert mw.loglik(th, data) == pytest.approx(want, rel=1e-9)
    steps = MODEL.step_logprobs(POINTS[point], data)
    assert steps.shape == (data.n_obs,) and steps.sum() == pytest.approx(want, rel=1e-9)


@pytest.mark.parametrize("point", list(POINTS))
def test_exact_gradient_is_the_finite_difference(data, point):
    th = MODEL.theta(POINTS[point])
    _, g = _compiled(th, data, True)
    fd = np.empty(kw.N_PARAMS)
    for j in range(kw.N_PARAMS):
        e = 1e-6 * max(1.0, abs(th[j]))
        lo, hi = mw._PARAMETERS[j].lower, mw._PARAMETERS[j].upper
        up, down = th.copy(), th.copy()
        up[j] = min(th[j] + e, hi)
        down[j] = max(th[j] - e, lo)
        fd[j] = (_compiled(up, data)[0] - _compiled(down, data)[0]) / (up[j] - down[j])
    err = np.abs(g - fd) / (1e-5 + 1e-5 * np.abs(fd))
    assert np.all(err <= 1.0), dict(zip(kw.PARAMS, g - fd, strict=True))


def test_a_sure_choice_of_the_nearest_every_step_is_the_nearest_walker(data, trials):
    # switch = 1 (chosen again every step) and a cold choice (attend_temp at its lower
    # bound; target values 10 0.5 ** d, at least 1.6 in view and far apart from none's 0 in
    # its units): the attended target is the nearest in view, so the likelihood is the
    # nearest-target walker's
    params = dict(w_target=10.0, gamma_target=0.5, switch=1.0, attend_temp=0.01)
    near = mw.walker_data(list(trials), subject="31", attention=False)
    got, want = MODEL.step_logprobs(params, data), NEAREST.step_logprobs(params, near)
    tie = np.zeros(data.n_obs, bool)  # two targets within 5 cm of the nearest's distance
    for t in range(data.n_obs):
        o = slice(data.obj_ptr[t], data.obj_ptr[t + 1])
        c = np.sort(data.obj_c[o][data.obj_kind[o] == kw.TARGET])
        tie[t] = c.size > 1 and c[1] - c[0] < 0.05
    assert 0 < tie.sum() < 10
    np.testing.assert_allclose(got[~tie], want[~tie], rtol=0, atol=1e-6)
    want = want.sum()
    # ... and a warm choice is not
    warm = dict(params, attend_temp=5.0, switch=0.2)
    assert abs(mw.loglik(MODEL.theta(warm), data) - want) > 0.05


def test_target_choice_by_hand():
    # w 2, gamma 0.5, attend_temp 1; targets at edge distances 0 and 1 (centre 0.2134 and
    # 1.2134): logits 2, 1 and none's 0
    th = MODEL.theta({"w_target": 2.0, "gamma_target": 0.5, "attend_temp": 1.0})
    c = np.array([mw.TARGET_RADIUS, 1.0 + mw.TARGET_RADIUS])
    z = math.exp(2) + math.exp(1) + 1.0
    want = [math.exp(2) / z, math.exp(1) / z, 1.0 / z]
    q, dq = np.empty(3), np.empty((3, 3))
    kw.target_choice(th, c, 2, mw.TARGET_RADIUS, True, q, dq)
    np.testing.assert_allclose(q, want, rtol=1e-12)
    np.testing.assert_allclose(ref.target_choice(th, list(c), mw.TARGET_RADIUS), want,
                               rtol=1e-12)
    # d q / d w_target: logits' derivatives are gamma ** d = (1, 0.5, 0)
    dx = np.array([1.0, 0.5, 0.0])
    np.testing.assert_allclose(dq[:, 0], q * (dx - q @ dx), rtol=1e-12)


def test_attention_step_by_hand():
    # attended A 0.6, B 0.3 (collected: no longer a candidate), none 0.1; candidates A and C
    # with choice 0.5, 0.2 and none 0.3; switch 0.25. Kept share 0.7, so the choice is
    # made again with 0.25 * 0.7 + 0.3 = 0.475: A 0.75 * 0.6 + 0.5 * 0.475 = 0.6875,
    # C 0.2 * 0.475 = 0.095, none 0.75 * 0.1 + 0.3 * 0.475 = 0.2175
    th = MODEL.theta({"switch": 0.25})
    alpha = np.array([0.6, 0.3, 0.0, 0.1])  # ids A=0, B=1, C=2, then none
    out = np.empty(4)
    s_in = kw.attention_prior(th, alpha, np.array([0, 2]), 2, np.array([0.5, 0.2, 0.3]), 3,
                              out)
    assert s_in == pytest.approx(0.7)
    np.testing.assert_allclose(out, [0.6875, 0.0, 0.095, 0.2175], rtol=1e-12)
    got = ref.attention_prior(th, {0: 0.6, 1: 0.3, None: 0.1}, [0, 2], [0.5, 0.2, 0.3])
    assert got == pytest.approx({0: 0.6875, 2: 0.095, None: 0.2175})


def _scene(seed):
    rng = np.random.default_rng(seed)
    wp = np.cumsum(rng.normal([0.4, 0.0], 0.3, (12, 2)), axis=0)
    T, O = wp[3:9] + rng.normal(0, 0.4, (6, 2)), wp[2:10] + rng.normal(0, 0.3, (8, 2))
    return rng, wp, T, O


@pytest.mark.parametrize("sampled", [True, False])
@pytest.mark.parametrize("seed", [8, 9])
def test_attending_walk_matches_reference(sampled, seed):
    rng, wp, T, O = _scene(seed)
    th = MODEL.theta(dict(w_target=15.0, gamma_target=0.5, w_obstacle=2.0, switch=0.1,
                          attend_temp=1.0, lapse=0.4, lapse_scale=1.0, v_pref=0.25,
                          speed_sd=0.05))
    n = 60
    u, z, au = rng.uniform(0, 1, n), rng.standard_normal(n), rng.uniform(0, 1, (n, 3))
    att0 = np.zeros(len(T) + 1) if seed == 8 else rng.dirichlet(np.ones(len(T) + 1))
    wx, wz, cum = mw.path_arrays(wp)
    out = []
    for fn in (kw.walker_walk, ref.walker_walk):
        xy, hh = np.full((n + 1, 2), np.nan), np.full(n + 1, np.nan)
        res = fn(th, mw.GRID, wp[0, 0], wp[0, 1], 0.0, 0.0, 0.2, 0.2, 0.0, T, O, wx, wz, cum,
                 n, sampled, u, z, FOVS, mw.VIEW_RANGE, True, RADII, mw.PROGRESS_BACK,
                 mw.PROGRESS_AHEAD, mw.PROGRESS_JUMP, mw.MOVE_MIN, mw.HEADING_MIN, 0.5, True,
                 att0, au, xy, hh)
        out.append((res, xy, hh))
    (res, xy, hh), (rres, rxy, rhh) = out
    assert res == rres and res[0] > 10
    np.testing.assert_allclose(xy, rxy, rtol=0, atol=1e-9)
    np.testing.assert_allclose([ref.wrap(a - b) for a, b in zip(hh, rhh, strict=True)], 0.0,
                               atol=1e-9)  # headings of +-pi are one


def test_the_attention_at_an_origin_is_the_forward_algorithms(trials):
    # from the trial cut at the origin (what a prediction sees) it is the full trial's
    # distribution after the turn into the origin, over the targets present there
    trial = trials[0]
    params = POINTS["pursuing"]
    d = mw.walker_data([trial], attention=True)
    alpha = np.empty((d.n_obs, d.n_ids + 1))
    mw._loglik(MODEL.theta(params), d, False, np.empty(kw.N_PARAMS), alpha, np.empty(d.n_obs))
    ids = mw.target_ids(trial)
    for o in (3, 20, 41):
        got = MODEL.attention_at(params, trial, o)
        step = int(np.flatnonzero(d.sample == o - 1)[0])
        np.testing.assert_allclose(got[:-1], alpha[step, ids[o]], rtol=1e-12, atol=1e-15)
        assert got[-1] == pytest.approx(alpha[step, -1], rel=1e-12)
        assert got.sum() == pytest.approx(1.0)
    assert np.all(MODEL.attention_at(params, trial, 2) == 0.0)  # no turn seen: a fresh choice
    # one forward pass over the whole trial gives every origin's (what the analysis uses)
    series = MODEL.attention_series(params, trial)
    assert len(series) == trial.n_samples and np.all(series[2] == 0.0)
    for o in (3, 20, 41, trial.n_samples - 1):
        np.testing.assert_allclose(series[o], MODEL.attention_at(params, trial, o), rtol=1e-12,
                                   atol=1e-15)
    assert NEAREST.attention_series(params, trial) is None
    assert NEAREST.attention_at(params, trial, 20) is None


def test_predicted_route_uses_no_later_sample(trials):
    trial = trials[0]
    o, n = 30, 40
    changed = later_samples_scrambled(trial, o)
    params = POINTS["pursuing"]
    want = MODEL.predict_route(params, trial, o, n)
    np.testing.assert_array_equal(MODEL.predict_route(params, changed, o, n), want)
    # the attention matters: a route predicted from a fresh choice differs
    fresh = np.zeros(len(trial.targets[o]) + 1)
    assert np.abs(MODEL.predict_route(params, trial, o, n, attention=fresh) - want).max() > 1e-3


def test_whole_trial_walks_of_the_attending_walker(trials):
    walks = MODEL.walk_trial(POINTS["pursuing"], trials[0], 3, seed=5)
    again = MODEL.walk_trial(POINTS["pursuing"], trials[0], 3, seed=5)
    np.testing.assert_array_equal(walks["xy"], again["xy"])
    assert walks["reached_end"].all() and walks["targets"].max() > 0
