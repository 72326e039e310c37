"""The walkway task: rewards, layouts, seeding (its kernels: test_tasks_kernels_vs_reference)."""

from __future__ import annotations

import numpy as np
import pytest

from modfit.tasks.base import TaskSettingError
from modfit.tasks.walkway import WalkwayLayout, WalkwayTask
from modfit.tasks.walkway_geometry import ABSENT_STATE

STRAIGHT = np.array([[0.0, 0.0], [10.0, 0.0]])


def straight_layout(obstacles=(), targets=()):
    return WalkwayLayout(
        STRAIGHT,
        np.array(obstacles).reshape(-1, 2),
        np.array(targets).reshape(-1, 2),
        (0.0, 0.0),
        0.0,
    )


def test_shape_and_attributes():
    task = WalkwayTask()
    assert [m.name for m in task.modules] == ["path", "obstacle", "litter"]
    assert all(m.n_states == 442 and m.n_actions == 5 for m in task.modules)
    assert task.shared_actions and task.episode_len == 150
    assert {"paper", "chapter_settings", "modfit_defaults"} <= set(task.metadata)
    obs, info = task.reset(seed=0)
    assert obs.dtype == np.int64 and obs.shape == (3,)
    assert info["relevant"].tolist() == [True, True, True] and info["given_active"] is None
    for key in (
        "x",
        "z",
        "heading",
        "d_path",
        "angle_path",
        "d_obstacle",
        "angle_obstacle",
        "d_litter",
        "angle_litter",
    ):
        assert key in info["raw"]
    obs, r, term, trunc, info = task.step(2)
    assert info["module_rewards"].dtype == np.float64 and info["module_rewards"].shape == (3,)
    assert r == pytest.approx(info["module_rewards"].sum())


def test_rewards_on_path_litter_and_obstacle():
    layout = straight_layout(obstacles=[[0.5, 0.0]], targets=[[0.2, 0.05], [3.0, 3.0]])
    task = WalkwayTask(noise_var=0.0, layout=layout)
    task.reset(seed=1)
    obs, r, _, _, info = task.step(2)  # straight ahead 0.2 m: picks the litter at 0.2
    assert info["module_rewards"].tolist() == [0.8, 1.0, 4.0] and r == pytest.approx(5.8)
    assert task.litter_left.tolist() == [False, True]
    obs, r, _, _, info = task.step(2)  # ends 0.1 m from the obstacle (r 0.1753)
    assert info["module_rewards"].tolist() == [0.8, 0.0, 0.0]
    assert task.obstacles_left.tolist() == [True]  # obstacles stay by default
    # off the walkway: turning hard left for a while
    task.reset()
    task.activate([True, True, False])
    for _ in range(6):
        obs, r, _, _, info = task.step(4)
    assert info["raw"]["d_path"] > 0 and info["module_rewards"][0] == 0.0
    assert r == pytest.approx(info["module_rewards"][:2].sum())


def test_litter_absent_state_and_activation():
    layout = straight_layout(targets=[[0.2, 0.0]])
    task = WalkwayTask(noise_var=0.0, layout=layout, active=["path", "litter"])
    _, info = task.reset(seed=0)
    assert info["given_active"].tolist() == [True, False, True]
    obs, r, _, _, info = task.step(2)
    assert obs[1] == ABSENT_STATE and obs[2] == ABSENT_STATE  # no obstacles, litter gone
    assert r == pytest.approx(0.8 + 4.0)  # obstacle module inactive


def test_termination_at_path_end():
    layout = WalkwayLayout(
        np.array([[0.0, 0.0], [1.0, 0.0]]), np.zeros((0, 2)), np.zeros((0, 2)), (0.0, 0.0), 0.0
    )
    task = WalkwayTask(noise_var=0.0, layout=layout)
    task.reset(seed=0)
    ends = [task.step(2)[2] for _ in range(3)]
    assert ends == [False, False, True]  # 0.6 m: within 0.4 of the end
    with pytest.raises(RuntimeError):
        task.step(2)


def test_replay_of_given_layout_via_options():
    layout = straight_layout(obstacles=[[2.0, 0.3]], targets=[[1.0, -0.2]])
    task = WalkwayTask()
    _, info = task.reset(seed=5, options={"layout": layout})
    assert task.scene is layout
    assert info["raw"]["x"] == 0.0 and info["raw"]["d_obstacle"] == pytest.approx(
        np.hypot(2.0, 0.3) - layout.obstacle_radius
    )
    task.reset()  # the options layout holds for one episode only
    assert task.scene is not layout
    with pytest.raises(TaskSettingError):
        task.reset(options={"layout": "nope"})
    with pytest.raises(TaskSettingError):
        WalkwayLayout(np.zeros((1, 2)), np.zeros((0, 2)), np.zeros((0, 2)), (0, 0), 0)


def run(seed, n=60):
    task = WalkwayTask()
    obs, _ = task.reset(seed=seed)
    rows = [obs.copy()]
    for t in range(n):
        obs, r, term, trunc, info = task.step(t % 5)
        rows.append(np.r_[obs, r, info["raw"]["x"], info["raw"]["z"]])
        if term or trunc:
            obs, _ = task.reset()
    return rows, task.scene.waypoints.copy()


def test_seeding_determinism():
    a, wa = run(11)
    b, wb = run(11)
    c, wc = run(12)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert np.array_equal(wa, wb) and not np.array_equal(wa, wc)
