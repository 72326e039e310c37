"""The walkway rollout: compiled walk = plain-Python reference; hand-worked steps."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from modfit.kernels.reference.walkway_rollout import rollout_reference
from modfit.models.expert import EXPERT_MODELS
from modfit.walkway_rollout import (
    OBSTACLE,
    PATH,
    TARGET,
    Scene,
    Walker,
    centre_line_distance,
    point_along_path,
    rollout,
)

TURNS = np.arange(-7, 9) * 22.5


def _walker(w=(1.0, 2.0, 3.0), g=(0.5, 0.6, 0.7), kappa=1.5, step=0.2, vonmises_nu=None):
    model = EXPERT_MODELS["walkway-expert-vm" if vonmises_nu is not None else "walkway-expert"]
    return Walker(
        kinds=np.array([TARGET, OBSTACLE, PATH], dtype=np.int64),
        w=np.array(w, float), log_gamma=np.log(np.array(g, float)),
        sign=np.array([1.0, -1.0, 1.0]), kappa=float(kappa),
        costurn=np.asarray(model.turn_utility(TURNS, vonmises_nu), float),
        turns_deg=TURNS.astype(float), feature_step=step, target_radius=0.2134,
        obstacle_radius=0.1753, half_width=0.4, lookahead=0.5)


def _scene(rng, n_t=6, n_o=6):
    wp = np.cumsum(rng.normal([0.5, 0.0], 0.3, size=(12, 2)), axis=0) - [3.0, 0.0]
    return Scene(targets=rng.uniform(-3, 3, (n_t, 2)), obstacles=rng.uniform(-3, 3, (n_o, 2)),
                 waypoints=wp)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), greedy=st.booleans(),
       kappa=st.floats(0.0, 5.0), nu=st.one_of(st.none(), st.floats(0.1, 20.0)),
       n_t=st.integers(0, 5), n_o=st.integers(0, 5))
def test_kernel_matches_reference(seed, greedy, kappa, nu, n_t, n_o):
    rng = np.random.default_rng(seed)
    walker = _walker(w=rng.uniform(0, 5, 3), g=rng.uniform(0.05, 0.95, 3), kappa=kappa,
                     vonmises_nu=nu)
    scene = _scene(rng, n_t, n_o)
    start, heading, n = scene.waypoints[0] + rng.normal(0, 0.2, 2), rng.uniform(-180, 180), 30
    u = rng.uniform(0, 1, n)
    stop, radius = scene.waypoints[-1], 0.5
    xy, taken, hits_t, hits_o = rollout(walker, scene, start, heading, 0.25, n, uniforms=u,
                                        greedy=greedy, stop=stop, stop_radius=radius)
    r_taken, r_t, r_o, r_xy = rollout_reference(walker, scene, start, heading, 0.25, n, u,
                                                greedy, stop, radius)
    assert (taken, hits_t, hits_o) == (r_taken, r_t, r_o)
    np.testing.assert_allclose(xy, r_xy, atol=1e-9)


def test_persistence_only_greedy_walks_straight():
    walker = _walker(w=(0.0, 0.0, 0.0), kappa=2.0)
    scene = Scene(np.zeros((0, 2)), np.zeros((0, 2)), np.array([[0.0, 0.0], [5.0, 0.0]]))
    xy, taken, _, _ = rollout(walker, scene, (0.0, 1.0), 30.0, 0.2, 10, greedy=True)
    assert taken == 10
    np.testing.assert_allclose(xy[-1], [2.0 * math.cos(math.radians(30)),
                                        1.0 + 2.0 * math.sin(math.radians(30))])


def test_hand_worked_first_step_towards_the_target():
    # one target 1 m straight ahead, a 45-deg-left target wins only with its weight:
    # U(turn) = w gamma^D(turn); D(0) = 1 + r - 0.2 - r = 0.8 exactly, so turn 0 is the best
    walker = _walker(w=(3.0, 0.0, 0.0), g=(0.5, 0.5, 0.5), kappa=0.0)
    r = walker.target_radius
    scene = Scene(np.array([[1.0 + r, 0.0]]), np.zeros((0, 2)),
                  np.array([[0.0, 5.0], [1.0, 5.0]]))
    xy, _, hits, _ = rollout(walker, scene, (0.0, 0.0), 0.0, 0.2, 1, greedy=True)
    np.testing.assert_allclose(xy[1], [0.2, 0.0], atol=1e-12)
    # five greedy steps of 0.2 m reach the target's disc (edge at 1 m): it is collected
    xy, _, hits, _ = rollout(walker, scene, (0.0, 0.0), 0.0, 0.2, 6, greedy=True)
    assert hits == 1


def test_sampling_follows_the_softmax():
    # no module: P(turn) = softmax(kappa cos(turn)); the first step's turn frequencies match it
    walker = _walker(w=(0.0, 0.0, 0.0), kappa=1.0)
    scene = Scene(np.zeros((0, 2)), np.zeros((0, 2)), np.array([[0.0, 0.0], [5.0, 0.0]]))
    rng = np.random.default_rng(1)
    n = 4000
    turns = np.empty(n)
    for i in range(n):
        xy, *_ = rollout(walker, scene, (0.0, 0.0), 0.0, 1.0, 1, uniforms=rng.uniform(0, 1, 1))
        turns[i] = math.degrees(math.atan2(xy[1, 1], xy[1, 0]))
    p = np.exp(np.cos(np.radians(TURNS)))
    p /= p.sum()
    idx = np.rint(((turns + 157.5) % 360) / 22.5).astype(int) % 16
    freq = np.bincount(idx, minlength=16) / n
    np.testing.assert_allclose(freq, p, atol=0.025)


def test_path_helpers():
    wp = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    np.testing.assert_allclose(point_along_path(wp, (0.5, 0.3), 2.0), [2.0, 0.5])
    np.testing.assert_allclose(point_along_path(wp, (0.5, 0.3), 10.0), [2.0, 2.0])
    np.testing.assert_allclose(centre_line_distance([[1.0, 0.3], [2.5, 1.0]], wp), [0.3, 0.5])


def test_walker_from_params_refuses_latent():
    from modfit.walkway_rollout import walker_from_params

    with pytest.raises(ValueError, match="active sets"):
        walker_from_params(EXPERT_MODELS["walkway-expert-latent"], {}, None)


def test_batch_equals_single_walks():
    from modfit.walkway_rollout import rollouts

    rng = np.random.default_rng(7)
    walker, scene = _walker(), _scene(rng)
    U = rng.uniform(0, 1, (4, 25))
    xy, counts = rollouts(walker, scene, scene.waypoints[0], 10.0, 0.2, 25, U,
                          stop=scene.waypoints[-1], stop_radius=0.4)
    for k in range(4):
        one = rollout(walker, scene, scene.waypoints[0], 10.0, 0.2, 25, uniforms=U[k],
                      stop=scene.waypoints[-1], stop_radius=0.4)
        np.testing.assert_array_equal(xy[k], one[0])
        assert tuple(counts[k]) == one[1:]
