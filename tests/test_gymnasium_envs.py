"""Every task is a real Gymnasium environment; modfit's agent runs on them through that API."""

from __future__ import annotations

import warnings

import gymnasium
import pytest
from gymnasium.utils.env_checker import check_env

import modfit.tasks
from modfit.tasks.registry import TASKS, make_task

IDS = modfit.tasks.GYMNASIUM_IDS


def test_every_task_has_an_id():
    assert set(IDS) == set(TASKS)
    assert IDS["walkway"] == "modfit/Walkway-v0" and IDS["bimanual"] == "modfit/Bimanual-v0"


@pytest.mark.parametrize("name", TASKS)
def test_check_env_passes(name):
    env = make_task(name)
    assert isinstance(env, gymnasium.Env)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a checker warning fails the test too
        check_env(env, skip_render_check=True)


@pytest.mark.parametrize("name", TASKS)
def test_plain_gymnasium_loop_with_random_actions(name):
    env = gymnasium.make(IDS[name])
    env.action_space.seed(0)
    obs, info = env.reset(seed=0)
    ends = 0
    for _ in range(300):
        assert env.observation_space.contains(obs)
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert isinstance(reward, float) and set(info) >= {"module_rewards", "raw", "relevant"}
        if terminated or truncated:
            ends += 1
            obs, info = env.reset()
    env.close()
    assert env.unwrapped.modules and ends >= (1 if name != "bimanual" else 0)


def test_make_passes_settings_and_spaces_follow_modules():
    env = gymnasium.make(IDS["foraging"], episode_len=7, n_foods=2)
    task = env.unwrapped
    assert task.episode_len == 7 and len(task.raw_state_fields) == 2 + 2 * 3
    assert env.observation_space == gymnasium.spaces.MultiDiscrete([626] * 20)
    assert env.action_space == gymnasium.spaces.Discrete(8)
    grid = make_task("gridworld")
    assert grid.action_space == gymnasium.spaces.MultiDiscrete([4] * 10)
