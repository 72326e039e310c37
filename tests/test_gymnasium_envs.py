"""Every task is a real Gymnasium environment; modfit's agent runs on them through that API."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import modfit.tasks
from modfit.agent.agent import ModularAgent
from modfit.agent.config import AgentConfig
from modfit.kernels.reference import episode as reference_episode
from modfit.models.registry import get_model
from modfit.simulate import TASK_AGENT_DEFAULTS, run_agent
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


@pytest.mark.parametrize("name", TASKS)
def test_compiled_loop_equals_the_gymnasium_loop(name):
    """run_agent's compiled episode loop = the agent stepping the env through its Python API."""
    values = dict(TASK_AGENT_DEFAULTS[name])
    config = get_model("modular").config(values) if name != "bimanual" else AgentConfig(
        scheduler="given", tau=0.2, alpha=0.3
    )
    n = 3 if name != "bimanual" else 1
    settings = {"n_trials": 40} if name in ("bandit", "bimanual") else {}
    traj = run_agent(make_task(name, **settings), config, n, 4)
    task = make_task(name, **settings)
    agent = ModularAgent(config, task.modules, task.shared_actions)
    rows = reference_episode.play(task, agent, n, 4)
    d = traj.data
    assert d.n_steps == len(rows) > 0
    np.testing.assert_array_equal(d.states, [r.states for r in rows])
    np.testing.assert_array_equal(d.actions, [r.actions for r in rows])
    np.testing.assert_array_equal(d.reward, [r.reward for r in rows])
    np.testing.assert_array_equal(d.module_rewards, [r.module_rewards for r in rows])
    np.testing.assert_allclose(traj.logp, [r.logp for r in rows], rtol=0, atol=1e-12)
    assert set(traj.raw) == set(rows[0].raw)
    for key, values in traj.raw.items():
        np.testing.assert_array_equal(values, [r.raw[key] for r in rows], err_msg=key)
    np.testing.assert_array_equal(traj.agent.Q, agent.Q)
    np.testing.assert_array_equal(traj.agent.R, agent.R)
    np.testing.assert_array_equal(traj.agent.P, agent.P)
