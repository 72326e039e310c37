"""Tests of the gridworld, foraging, bimanual and bandit tasks and the registry."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from modfit.errors import UserError
from modfit.kernels.reference.tasks.payoff import reflect as reference_reflect
from modfit.tasks.bandit import BanditTask, reflect
from modfit.tasks.bimanual import BimanualTask
from modfit.tasks.foraging import ABSENT, ForagingTask, chase, move_agent
from modfit.tasks.gridworld import GridworldTask, cell
from modfit.tasks.registry import TASKS, make_task, task_settings
from modfit.tasks.value_iteration import value_iteration

# Sutton & Barto (1998) fig. 3.8: V* of the gridworld with rewards 10 and 5.
SB_VSTAR = np.array(
    [
        [22.0, 24.4, 22.0, 19.4, 17.5],
        [19.8, 22.0, 19.8, 17.8, 16.0],
        [17.8, 19.8, 17.8, 16.0, 14.4],
        [16.0, 17.8, 16.0, 14.4, 13.0],
        [14.4, 16.0, 14.4, 13.0, 11.7],
    ]
)


def random_actions(task, rng):
    """Valid actions for the task's current active set."""
    if task.shared_actions:
        return int(rng.integers(task.modules[0].n_actions))
    pairs = zip(task.modules, task.active, strict=True)
    return np.array([int(rng.integers(m.n_actions)) if a else -1 for m, a in pairs], dtype=np.int64)


def rollout(task, seed, n_steps):
    """Observations, rewards and module rewards of a seeded run (resets on truncation)."""
    rng = np.random.default_rng(1000 + seed)
    obs, _ = task.reset(seed=seed)
    out = [obs]
    for _ in range(n_steps):
        obs, g, term, trunc, info = task.step(random_actions(task, rng))
        out.extend([obs, np.array([g]), info["module_rewards"]])
        if trunc:
            obs, _ = task.reset()
            out.append(obs)
    return out


def all_active(task):
    task.activate(np.ones(task.n_modules, dtype=bool))


# ---------------------------------------------------------------- gridworld
def test_gridworld_wall_bump_stays_with_minus_one():
    task = GridworldTask()
    task.reset(seed=0)
    all_active(task)
    task._pos[:] = cell(2, 2)
    task._pos[0] = cell(0, 0)  # N and W are walls
    task._pos[1] = cell(4, 4)  # S and E are walls
    task._pos[2] = cell(2, 0)  # W is a wall
    actions = np.array([0, 2, 3, 1, 1, 1, 1, 1, 1, 1])
    obs, g, _, _, info = task.step(actions)
    assert obs[0] == cell(0, 0) and obs[1] == cell(4, 4) and obs[2] == cell(2, 0)
    assert obs[3] == cell(2, 3)
    np.testing.assert_array_equal(info["module_rewards"][:4], [-1, -1, -1, 0])
    assert g == -3.0


@pytest.mark.parametrize("action", [0, 1, 2, 3])
def test_gridworld_special_cells_teleport_with_chapter_rewards(action):
    task = GridworldTask()
    task.reset(seed=0)
    all_active(task)
    task._pos[:] = cell(2, 2)
    task._pos[0] = cell(0, 1)  # A
    task._pos[1] = cell(0, 3)  # B
    acts = np.full(10, action)
    obs, g, _, _, info = task.step(acts)
    assert obs[0] == cell(4, 1) and obs[1] == cell(2, 3)
    assert info["module_rewards"][0] == 20.0 and info["module_rewards"][1] == 10.0
    assert g == pytest.approx(info["module_rewards"].sum())


def test_gridworld_inactive_agents_do_not_move_and_g_sums_active():
    task = GridworldTask()
    obs0, info = task.reset(seed=3)
    given = info["given_active"]
    np.testing.assert_array_equal(info["relevant"], given)
    task._pos[:] = cell(0, 1)  # everyone on A: each active agent earns 20
    acts = np.where(given, 2, -1)
    obs, g, _, _, info = task.step(acts)
    assert np.all(obs[~given] == cell(0, 1))
    assert np.all(obs[given] == cell(4, 1))
    assert np.all(info["module_rewards"][~given] == 0.0)
    assert g == 20.0 * given.sum()


def test_gridworld_subsets_and_continuing_positions():
    task = GridworldTask(episode_len=2)
    task.reset(seed=5)
    sizes = set()
    for _ in range(300):
        _, info = task.reset()
        sizes.add(int(info["given_active"].sum()))
    assert sizes == {3, 4, 5, 6, 7}
    # positions persist over a reset without seed, and are re-placed with one
    obs, _ = task.reset(seed=1)
    acts = np.where(task.active, 1, -1)
    task.step(acts)
    obs_mid, _, _, trunc, _ = task.step(acts)
    assert trunc
    obs_next, _ = task.reset()
    np.testing.assert_array_equal(obs_mid, obs_next)
    obs_again, _ = task.reset(seed=1)
    np.testing.assert_array_equal(obs_again, obs)


def test_gridworld_value_iteration_matches_sutton_barto():
    sb = GridworldTask(reward_a=10.0, reward_b=5.0)
    P, R = sb.module_mdp(0)
    V = value_iteration(P, R, 0.9).max(axis=1).reshape(5, 5)
    np.testing.assert_allclose(V, SB_VSTAR, atol=0.051)
    # exact: from A the optimal loop is A -> A' (reward) and 4 steps back up
    assert V[0, 1] == pytest.approx(10.0 / (1 - 0.9**5), abs=1e-8)
    chapter = GridworldTask()
    V2 = value_iteration(*chapter.module_mdp(3), 0.9).max(axis=1).reshape(5, 5)
    assert V2[0, 1] == pytest.approx(20.0 / (1 - 0.9**5), abs=1e-8)
    # optimal policies never bump a wall here (V* > 0), so doubling the special
    # rewards doubles V* exactly despite the fixed -1 wall penalty
    np.testing.assert_allclose(V2, 2 * V, atol=1e-8)


def test_value_iteration_checks_input():
    P = np.ones((2, 1, 2)) * 0.4
    with pytest.raises(ValueError, match="probability"):
        value_iteration(P, np.zeros((2, 1)), 0.9)
    with pytest.raises(ValueError, match="gamma"):
        value_iteration(np.ones((1, 1, 1)), np.zeros((1, 1)), 1.0)
    np.testing.assert_allclose(value_iteration(np.ones((1, 1, 1)), np.ones((1, 1)), 0.5), [[2.0]])


def test_gridworld_action_checks_name_module_and_range():
    task = GridworldTask()
    _, info = task.reset(seed=0)
    i = int(np.flatnonzero(info["given_active"])[0])
    acts = np.where(task.active, 0, -1)
    acts[i] = 4
    with pytest.raises(ValueError, match=rf"agent{i}'.*0\.\.3"):
        task.step(acts)
    acts[i] = -1
    with pytest.raises(ValueError, match=f"agent{i}"):
        task.step(acts)
    with pytest.raises(ValueError, match="shape"):
        task.step(0)


def test_episodes_truncate_at_episode_len_and_need_reset():
    tasks = (GridworldTask(episode_len=30), ForagingTask(episode_len=7), BanditTask(n_trials=5))
    for task in tasks:
        rng = np.random.default_rng(0)
        task.reset(seed=0)
        flags = [task.step(random_actions(task, rng))[3] for _ in range(task.episode_len)]
        assert flags == [False] * (task.episode_len - 1) + [True]
        with pytest.raises(RuntimeError, match="reset"):
            task.step(random_actions(task, rng))
        task.reset()
        task.step(random_actions(task, rng))
        with pytest.raises(ValueError, match="fixed inside an episode"):
            task.activate(np.ones(task.n_modules, dtype=bool))


# ----------------------------------------------------------------- foraging
def place(task, agent, objects, modules=None):
    task._ints[0] = agent
    task._objects[:] = objects
    if modules is not None:
        task._object_module[:] = modules


def test_foraging_eight_moves_and_edges():
    centre = cell(2, 2)
    neighbours = {move_agent(centre, a) for a in range(8)}
    assert neighbours == {cell(1 + r, 1 + c) for r in range(3) for c in range(3)} - {centre}
    assert move_agent(centre, 1) == cell(1, 3)  # NE
    # top-left corner: N, NE, SW, W, NW leave the grid -> stay
    for a in (0, 1, 5, 6, 7):
        assert move_agent(cell(0, 0), a) == cell(0, 0)
    assert move_agent(cell(0, 0), 3) == cell(1, 1)
    # on the top edge, NE is off the grid as a whole: no sliding along the edge
    assert move_agent(cell(0, 2), 1) == cell(0, 2)
    assert move_agent(cell(4, 4), 4) == cell(4, 4)


def test_foraging_absent_state_and_relevant():
    task = ForagingTask()
    assert task.n_modules == 20 and all(m.n_states == 626 for m in task.modules)
    assert all(m.n_actions == 8 for m in task.modules)
    obs, info = task.reset(seed=2)
    rel = info["relevant"]
    assert info["given_active"] is None
    assert rel.sum() == 4 and rel[:15].sum() == 3 and rel[15:].sum() == 1
    assert np.all(obs[~rel] == ABSENT) and np.all(obs[rel] < ABSENT)
    np.testing.assert_array_equal(task.active, rel)
    agent = info["raw"]["agent_cell"]
    cells = [info["raw"][f"object{k}_cell"] for k in range(4)]
    assert len(set(cells + [agent])) == 5
    for k, c in enumerate(cells):
        assert obs[info["raw"][f"object{k}_module"]] == agent * 25 + c
    # an absent module may be activated: it earns 0 and stays absent
    mask = rel.copy()
    absent = int(np.flatnonzero(~rel)[0])
    mask[absent] = True
    task.activate(mask)
    obs, _, _, _, info = task.step(0)
    assert obs[absent] == ABSENT and info["module_rewards"][absent] == 0.0


def test_foraging_food_eaten_pays_one_and_respawns_on_empty_cell():
    task = ForagingTask()
    for seed in range(20):
        task.reset(seed=seed)
        mods = np.array([0, 1, 2, 15])
        # agent at (2,2); food0 east of it; predator far away (no collision)
        place(task, cell(2, 2), [cell(2, 3), cell(0, 0), cell(4, 0), cell(4, 4)], mods)
        task.activate(np.isin(np.arange(20), mods))
        obs, g, _, _, info = task.step(2)  # E
        new_agent = cell(2, 3)
        assert info["module_rewards"][0] == 1.0
        assert info["module_rewards"][1] == info["module_rewards"][2] == 0.0
        assert info["module_rewards"][15] == 0.5
        assert g == 1.5
        f0 = task._objects[0]
        assert f0 not in (new_agent, cell(0, 0), cell(4, 0), cell(4, 4))
        assert obs[0] == new_agent * 25 + f0


def test_foraging_predator_moves_every_other_step_toward_agent():
    task = ForagingTask()
    task.reset(seed=0)
    place(task, cell(0, 0), [cell(2, 4), cell(3, 4), cell(4, 3), cell(4, 4)], [0, 1, 2, 15])
    preds = []
    raws = []
    for _ in range(6):
        _, _, _, _, info = task.step(0)  # N into the wall: the agent stays at (0, 0)
        preds.append(int(task._objects[3]))
        raws.append(info["raw"]["predator_moves"])
    assert preds == [cell(4, 4), cell(3, 3), cell(3, 3), cell(2, 2), cell(2, 2), cell(1, 1)]
    assert raws == [0, 1, 0, 1, 0, 1]
    # larger axis difference first, diagonal on ties
    assert chase(cell(4, 0), cell(0, 1)) == cell(3, 0)
    assert chase(cell(2, 4), cell(2, 0)) == cell(2, 3)
    assert chase(cell(3, 3), cell(1, 1)) == cell(2, 2)
    assert chase(cell(1, 1), cell(1, 1)) == cell(1, 1)


def test_foraging_collision_pays_zero_and_moves_predator_away():
    task = ForagingTask()
    for seed in range(20):
        task.reset(seed=seed)
        place(task, cell(2, 2), [cell(0, 0), cell(0, 4), cell(4, 0), cell(2, 3)], [0, 1, 2, 15])
        _, g, _, _, info = task.step(2)  # E onto the predator
        assert info["module_rewards"][15] == 0.0 and g == 0.0
        p = int(task._objects[3])
        agent = cell(2, 3)
        assert max(abs(p // 5 - agent // 5), abs(p % 5 - agent % 5)) >= 2
        assert p not in (cell(0, 0), cell(0, 4), cell(4, 0))


def test_foraging_module_mdps():
    task = ForagingTask()
    Pf, Rf = task.module_mdp(0)
    Pp, Rp = task.module_mdp(15)
    assert Pf.shape == (626, 8, 626) and Rp.shape == (626, 8)
    np.testing.assert_allclose(Pf.sum(axis=2), 1.0)
    np.testing.assert_allclose(Pp.sum(axis=2), 1.0)
    assert Pf[ABSENT, 3, ABSENT] == 1.0 and np.all(Rf[ABSENT] == 0)
    s = cell(2, 2) * 25 + cell(2, 3)
    assert Rf[s, 2] == 1.0 and Rf[s].sum() == 1.0
    assert Pf[s, 2, cell(2, 3) * 25 + cell(2, 3)] == 0.0
    Qf = value_iteration(Pf, Rf, 0.9)
    assert int(np.argmax(Qf[s])) == 2  # go east, onto the food
    # predator adjacent to the east: moving east collides for sure, west is safe
    s = cell(2, 2) * 25 + cell(2, 3)
    assert Rp[s, 2] == 0.0 and Rp[s, 6] == 0.5
    Qp = value_iteration(Pp, Rp, 0.9)
    assert Qp[s, 6] > Qp[s, 2]


# ------------------------------------------------------- bimanual and bandit
@settings(max_examples=200, deadline=None)
@given(
    x=st.floats(-50, 50, allow_nan=False),
    lo=st.floats(0, 0.5),
    w=st.floats(0.01, 0.5),
)
def test_reflect_stays_in_bounds(x, lo, w):
    hi = lo + w
    y = reflect(x, lo, hi)
    assert lo - 1e-12 <= y <= hi + 1e-12
    assert y == pytest.approx(reference_reflect(x, lo, hi), abs=1e-9)
    if lo <= x <= hi:
        assert y == pytest.approx(x)


def test_reflect_mirrors():
    assert reflect(0.8, 0.25, 0.75) == pytest.approx(0.7)
    assert reflect(0.2, 0.25, 0.75) == pytest.approx(0.3)
    assert reflect(1.3, 0.25, 0.75) == pytest.approx(0.3)


def test_bimanual_walk_stays_in_bounds_and_raw_fields():
    task = BimanualTask(n_trials=2000, drift_sd=0.3)
    _, info = task.reset(seed=4)
    assert set(info["raw"]) == {"p_left0", "p_left1", "p_right0", "p_right1"}
    rng = np.random.default_rng(0)
    ps = []
    for _ in range(2000):
        _, g, _, _, info = task.step(rng.integers(2, size=2))
        ps.append(list(info["raw"].values()))
        mr = info["module_rewards"]
        assert set(mr.tolist()) <= {0.0, 1.0} and g == mr.sum()
    ps = np.array(ps)
    assert ps.min() >= 0.25 and ps.max() <= 0.75
    assert ps.std(axis=0).min() > 0.05  # it does move


def test_bimanual_payoffs_follow_probabilities_and_feedback_modes():
    task = BimanualTask(n_trials=4000, drift_sd=0.0, p_low=0.2, p_high=0.8)
    task.reset(seed=0)
    task._p[:] = [0.2, 0.8, 0.8, 0.2]
    pay = np.array([task.step(np.array([1, 0]))[4]["module_rewards"] for _ in range(4000)])
    np.testing.assert_allclose(pay.mean(axis=0), [0.8, 0.8], atol=0.03)
    a = BimanualTask(feedback="separate")
    b = BimanualTask(feedback="summed")
    assert b.feedback == "summed" and b.settings["feedback"] == "summed"
    ra = rollout(a, 9, 50)
    rb = rollout(b, 9, 50)
    for x, y in zip(ra, rb, strict=True):
        np.testing.assert_array_equal(x, y)
    assert [m.name for m in a.modules] == ["left", "right"] and not a.shared_actions


def test_bandit_fixed_probabilities_and_module_mdp():
    task = BanditTask(n_arms=3, probs=(1.0, 0.0, 0.5), drift_sd=0.0, n_trials=10)
    _, info = task.reset(seed=0)
    assert info["raw"] == {"p0": 1.0, "p1": 0.0, "p2": 0.5}
    assert [task.step(0)[1] for _ in range(5)] == [1.0] * 5
    assert [task.step(np.array([1]))[1] for _ in range(5)] == [0.0] * 5
    P, R = task.module_mdp()
    np.testing.assert_allclose(R, [[1.0, 0.0, 0.5]])
    assert P.shape == (1, 3, 1)
    with pytest.raises(ValueError, match=r"'choice'.*0\.\.2"):
        task.reset()
        task.step(3)
    with pytest.raises(UserError, match="probs"):
        BanditTask(probs=(0.1, 0.9))  # outside the walk's bounds


# ------------------------------------------------------------------ seeds
@pytest.mark.parametrize("name", ["gridworld", "foraging", "bimanual", "bandit"])
def test_same_seed_same_trajectory(name):
    a = rollout(make_task(name), 7, 80)
    b = rollout(make_task(name), 7, 80)
    c = rollout(make_task(name), 8, 80)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert any(not np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_reset_without_seed_keeps_generator():
    task = BanditTask()
    task.reset(seed=3)
    gen = task.np_random
    _, info1 = task.reset()
    assert task.np_random is gen
    _, info0 = BanditTask().reset(seed=3)
    assert info1["raw"] != info0["raw"]  # the generator went on, it was not reseeded
    fresh = BanditTask()
    fresh.reset()
    assert fresh.np_random is not None


def test_shared_action_array_form():
    task = ForagingTask()
    _, info = task.reset(seed=0)
    acts = np.where(info["relevant"], 3, -1)
    task.step(acts)
    acts[np.flatnonzero(info["relevant"])[0]] = 2
    with pytest.raises(ValueError, match="different actions"):
        task.step(acts)
    with pytest.raises(ValueError, match=r"0\.\.7"):
        task.step(8)


# ----------------------------------------------------------------- registry
def test_registry_makes_tasks_with_metadata():
    assert set(TASKS) == {"gridworld", "foraging", "bimanual", "bandit", "walkway"}
    for name in ("gridworld", "foraging", "bimanual", "bandit"):
        task = make_task(name)
        assert set(task.metadata) >= {"paper", "chapter_settings", "modfit_defaults"}
        assert set(task.settings) == set(task_settings(name))
        assert isinstance(task.modules, tuple) and task.episode_len >= 1
    assert make_task("foraging", episode_len=50).episode_len == 50
    assert make_task("gridworld").metadata["chapter_settings"]["reward_a"] == 20.0


def test_registry_errors_list_what_exists():
    with pytest.raises(UserError, match="gridworld.*foraging"):
        make_task("mazes")
    with pytest.raises(UserError, match="unknown setting.*epsiode_len.*episode_len=40"):
        make_task("foraging", epsiode_len=3)
    with pytest.raises(UserError, match="feedback"):
        make_task("bimanual", feedback="loud")
    with pytest.raises(UserError, match="min_active"):
        make_task("gridworld", min_active=8, max_active=7)


def test_registry_walkway_is_lazy():
    import subprocess
    import sys

    code = (
        "import sys; from modfit.tasks.registry import make_task; "
        "assert 'modfit.tasks.walkway' not in sys.modules, 'imported before use'; "
        "t = make_task('walkway'); "
        "assert 'modfit.tasks.walkway' in sys.modules; "
        "print(','.join(m.name for m in t.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "path,obstacle,litter"


def test_registry_names_a_missing_task_module(monkeypatch):
    from modfit.tasks import registry

    monkeypatch.setitem(registry._TASK_CLASSES, "walkway", ("modfit.tasks.no_such", "X"))
    with pytest.raises(UserError, match="task 'walkway' is not available"):
        make_task("walkway")
