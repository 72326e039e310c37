"""Compiled task transitions against plain-Python references written from the rules."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from modfit.kernels.reference.tasks import foraging as ref_forage
from modfit.kernels.reference.tasks import geometry as ref_geo
from modfit.kernels.reference.tasks import gridworld as ref_grid
from modfit.kernels.reference.tasks import payoff as ref_payoff
from modfit.kernels.reference.tasks import walkway as ref_walk
from modfit.kernels.tasks import foraging as forage
from modfit.kernels.tasks import geometry as geo
from modfit.kernels.tasks import gridworld as grid
from modfit.kernels.tasks import payoff
from modfit.kernels.tasks import walkway as walk
from modfit.tasks.walkway import WalkwayTask

SPECIALS = {1: (21, 20.0), 3: (13, 10.0)}


def cells(flat):
    return [divmod(int(c), 5) for c in flat]


def flat(pairs):
    return [r * 5 + c for r, c in pairs]


# ----------------------------------------------------------------- gridworld
@settings(max_examples=300, deadline=None)
@given(
    pos=st.lists(st.integers(0, 24), min_size=1, max_size=12),
    data=st.data(),
)
def test_gridworld_step(pos, data):
    n = len(pos)
    actions = data.draw(st.lists(st.integers(0, 3), min_size=n, max_size=n))
    active = data.draw(st.lists(st.booleans(), min_size=n, max_size=n))
    p = np.array(pos, np.int64)
    rewards = np.zeros(n)
    grid.grid_transition(
        p, np.array(actions, np.int64), np.array(active), np.array([1, 3]), np.array([21, 13]),
        np.array([20.0, 10.0]), -1.0, rewards,
    )
    want_pos, want_r = ref_grid.step(pos, actions, active, SPECIALS, -1.0)
    assert p.tolist() == want_pos and rewards.tolist() == want_r


def test_gridworld_hand_worked():
    # A=(0,1) jumps to A'=(4,1) with 20 for any action; a wall bump at (0,0) going N costs 1
    assert ref_grid.agent_step(1, 2, SPECIALS, -1.0) == (21, 20.0)
    assert ref_grid.agent_step(0, 0, SPECIALS, -1.0) == (0, -1.0)
    assert ref_grid.agent_step(12, 1, SPECIALS, -1.0) == (13, 0.0)


# ------------------------------------------------------------------ foraging
def test_foraging_moves_and_chase_equal_reference():
    for c in range(25):
        for a in range(8):
            assert forage.move_agent(c, a) == flat([ref_forage.move_agent(divmod(c, 5), a)])[0]
        for agent in range(25):
            want = flat([ref_forage.chase(divmod(c, 5), divmod(agent, 5))])[0]
            assert forage.chase(c, agent) == want
            assert forage.chebyshev(c, agent) == ref_forage.chebyshev(divmod(c, 5),
                                                                      divmod(agent, 5))


def test_foraging_hand_worked():
    # predator at (0,0), agent at (2,1): larger row difference -> one step down
    assert ref_forage.chase((0, 0), (2, 1)) == (1, 0)
    assert ref_forage.chase((0, 0), (2, 2)) == (1, 1)  # tie: diagonal
    assert ref_forage.move_agent((0, 0), 7) == (0, 0)  # NW off the grid stays


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**31), n_food=st.integers(0, 4), n_pred=st.integers(0, 2),
       action=st.integers(0, 7), move_pred=st.booleans(), respawn=st.integers(0, 3))
def test_foraging_step(seed, n_food, n_pred, action, move_pred, respawn):
    assume(n_food + n_pred > 0)
    rng = np.random.default_rng(seed)
    placed = rng.choice(25, size=n_food + n_pred + 1, replace=False)
    agent, objects = int(placed[0]), placed[1:].astype(np.int64)
    if rng.random() < 0.5 and n_food:  # put the agent next to a food it may step on
        agent = int(objects[0])
        agent = forage.move_agent(agent, (action + 4) % 8)
        assume(agent not in objects[1:])
    is_pred = np.array([False] * n_food + [True] * n_pred)
    draws = np.random.default_rng(seed + 1)
    draws_ref = copy.deepcopy(draws)
    objs = objects.copy()
    rewards = np.zeros(len(objs))
    new_agent = forage.forage_transition(draws, agent, objs, is_pred, action, move_pred, 1.0,
                                         0.5, respawn, rewards)
    ref_agent, ref_objs, ref_r = ref_forage.step(
        draws_ref, divmod(agent, 5), cells(objects), list(is_pred), action, move_pred, 1.0, 0.5,
        respawn,
    )
    assert new_agent == flat([ref_agent])[0]
    assert objs.tolist() == flat(ref_objs) and rewards.tolist() == ref_r
    assert draws.bit_generator.state == draws_ref.bit_generator.state


# -------------------------------------------------------------------- payoff
@settings(max_examples=300, deadline=None)
@given(x=st.floats(-5, 5), lo=st.floats(0, 0.5), w=st.floats(0.01, 0.5))
def test_reflect(x, lo, w):
    assert payoff.reflect(x, lo, lo + w) == pytest.approx(ref_payoff.reflect(x, lo, lo + w),
                                                          abs=1e-9)


def test_reflect_hand_worked():
    assert payoff.reflect(0.9, 0.4, 0.4) == ref_payoff.reflect(0.9, 0.4, 0.4) == 0.4
    assert ref_payoff.reflect(0.8, 0.25, 0.75) == pytest.approx(0.7)
    assert ref_payoff.reflect(1.3, 0.25, 0.75) == pytest.approx(0.3)


@pytest.mark.parametrize("sd", [0.0, 0.05, 0.4])
def test_drift_payoff_step(sd):
    rng = np.random.default_rng(5)
    rng_ref = copy.deepcopy(rng)
    probs = np.array([0.3, 0.6, 0.5, 0.7])
    ref_probs = probs.tolist()
    for t in range(200):
        chosen = np.array([t % 2, -1 if t % 7 == 0 else 2 + (t // 2) % 2], np.int64)
        pay = np.zeros(2)
        payoff.drift_payoff_step(rng, probs, chosen, pay, sd, 0.25, 0.75)
        want, ref_probs = ref_payoff.step(rng_ref, ref_probs, chosen.tolist(), sd, 0.25, 0.75)
        assert pay.tolist() == want
        np.testing.assert_allclose(probs, ref_probs, rtol=0, atol=1e-12)


# ------------------------------------------------------------------ geometry
def test_bins_and_state_index_equal_reference():
    rng = np.random.default_rng(3)
    d = np.r_[rng.uniform(-0.5, 6.0, 300), geo.DIST_EDGES, np.nan]
    a = np.r_[rng.uniform(-400.0, 400.0, 300), geo.ANGLE_EDGES + 0.01, np.nan]
    edges = geo.DIST_EDGES.tolist()
    for half in (geo.FOV_HALF_DEG, geo.PATH_ANGLE_HALF_DEG):
        for di, ai in zip(d, a, strict=True):
            want = ref_geo.state_index(di, ai, half, edges, geo.ABSENT_STATE)
            assert geo.state_index_scalar(di, ai, half) == want
    for ai in a[:-1]:
        assert geo.wrap_deg_scalar(ai) == pytest.approx(ref_geo.wrap_deg(ai), abs=1e-9)


def random_scene(rng, n_obj=6, n_wp=6):
    wp = np.cumsum(rng.uniform(-1, 1, size=(n_wp, 2)), axis=0)
    return wp, rng.uniform(-3, 3, size=(n_obj, 2)), rng.random(n_obj) < 0.8


def test_nearest_object_path_and_hits_equal_reference():
    rng = np.random.default_rng(8)
    for _ in range(300):
        wp, objs, alive = random_scene(rng)
        x, z, h = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-180, 180)
        k, d, ang = geo.nearest_object_kernel(x, z, h, objs, alive, 0.2)
        rk, rd, ra = ref_geo.nearest_object((x, z), h, [tuple(o) for o in objs], alive, 0.2)
        assert k == rk
        if k >= 0:
            assert d == pytest.approx(rd, abs=1e-12) and ang == pytest.approx(ra, abs=1e-9)
        look = rng.uniform(0, 1.5)
        seg, s, dp, ap, _, _ = geo.nearest_path_kernel(x, z, h, wp, 0.4, look)
        want = ref_geo.nearest_path((x, z), h, [tuple(p) for p in wp], 0.4, look)
        assert seg == want[0]
        np.testing.assert_allclose([s, dp], want[1:3], atol=1e-9)
        assert math.cos(math.radians(ap - want[3])) == pytest.approx(1.0, abs=1e-9)
        x1, z1 = x + rng.uniform(-0.5, 0.5), z + rng.uniform(-0.5, 0.5)
        hits = geo.segment_hits_kernel(x, z, x1, z1, objs, alive, 0.3)
        want_hits = ref_geo.segment_hits((x, z), (x1, z1), [tuple(o) for o in objs], alive, 0.3)
        assert hits.tolist() == want_hits


def test_geometry_hand_worked():
    # walker at the origin facing +x; object 1 m to the left (+z), radius 0.25
    assert ref_geo.nearest_object((0.0, 0.0), 0.0, [(0.0, 1.0)], [True], 0.25) == (
        0, 0.75, 90.0)
    # a step from (0,0) to (1,0) grazes a disc of radius 0.5 at (0.5, 0.5)
    assert ref_geo.segment_hits((0, 0), (1, 0), [(0.5, 0.5), (0.5, 0.6)], [True, True], 0.5) == [
        True, False]
    # straight path along +x, walker 1 m to its side: edge distance 1 - 0.4
    seg, s, d, a = ref_geo.nearest_path((2.0, 1.0), 0.0, [(0, 0), (10, 0)], 0.4, 1.0)
    assert (seg, s, d) == (0, 2.0, pytest.approx(0.6))
    assert a == pytest.approx(-45.0)  # the point 1 m ahead is 45 degrees to the right


# ------------------------------------------------------------------- walkway
def test_walkway_step_equals_reference():
    rng = np.random.default_rng(0)
    task = WalkwayTask()
    task.reset(seed=3)
    sc = task.scene
    for _ in range(200):
        x, z, h = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-179, 179)
        turn = rng.normal(0, 10)
        remove = bool(rng.random() < 0.5)
        oa = rng.random(len(sc.obstacles)) < 0.8
        ta = rng.random(len(sc.targets)) < 0.8
        ref = ref_walk.step((x, z, h), turn, 0.2, [tuple(o) for o in sc.obstacles], oa.tolist(),
                            [tuple(t) for t in sc.targets], ta.tolist(),
                            [tuple(w) for w in sc.waypoints], 0.4, 0.1753, 0.2134, remove,
                            (0.8, 1.0, 4.0))
        x1, z1, h1, n_hit, n_got, on_path = walk.walk_step_kernel(
            x, z, h, turn, 0.2, sc.obstacles, oa, sc.targets, ta, sc.waypoints, 0.4, 0.1753,
            0.2134, remove,
        )
        np.testing.assert_allclose([x1, z1, h1], ref[0], atol=1e-9)
        assert (n_hit, n_got, on_path) == ref[2:5]
        assert oa.tolist() == ref[5] and ta.tolist() == ref[6]


def test_walkway_world_step_pays_the_chapter_rewards():
    task = WalkwayTask(n_obstacles=0, n_targets=0, noise_var=0.0)
    task.reset(seed=1)
    obs, g, term, trunc, info = task.step(2)  # straight on along the path's first segment
    assert info["raw"]["on_path"] and info["raw"]["turn"] == 0.0
    assert info["module_rewards"].tolist() == [0.8, 1.0, 0.0] and g == pytest.approx(1.8)


def test_foraging_respawn_farther_than_the_grid_allows():
    # agent in the centre: no cell is 3 king moves away, so the predator lands 2 away
    for seed in range(20):
        objects = np.array([12], np.int64)
        rewards = np.zeros(1)
        draws = np.random.default_rng(seed)
        draws_ref = copy.deepcopy(draws)
        agent = forage.forage_transition(draws, 7, objects, np.array([True]), 4, False, 1.0,
                                         0.5, 3, rewards)  # from (1, 2) south onto (2, 2)
        _, ref_objs, _ = ref_forage.step(draws_ref, (1, 2), [(2, 2)], [True], 4, False, 1.0,
                                         0.5, 3)
        assert agent == 12 and rewards[0] == 0.0
        assert forage.chebyshev(int(objects[0]), 12) == 2
        assert objects.tolist() == flat(ref_objs)
