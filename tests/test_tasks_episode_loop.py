"""The one compiled episode loop (run_agent, the studies) against its plain-Python reference."""

from __future__ import annotations

import numpy as np
import pytest

from modfit.agent.agent import ModularAgent
from modfit.agent.config import AgentConfig
from modfit.kernels.reference import episode as reference_episode
from modfit.models.registry import get_model
from modfit.simulate import TASK_AGENT_DEFAULTS, run_agent
from modfit.simulation import simulate_log
from modfit.tasks.registry import TASKS, make_task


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


@pytest.mark.parametrize("model_name", ["bimanual-joint", "bimanual-decomposed"])
def test_module_mappings_record_what_the_likelihood_replays(model_name):
    """The joint mapping (one module over both hands) and G-as-own reward (summed feedback)."""
    log = simulate_log("bimanual", model_name, n_subjects=1, seed=3, n_episodes=1,
                       task_settings={"n_trials": 60, "feedback": "summed"})
    model = get_model(model_name)
    spec = model.spec(log.meta)
    theta = np.array([log.meta.subjects["s01"]["params"][n] for n in spec.names])
    steps = log.steps
    assert (steps["action_left"] >= 0).all() and (steps["action_right"] >= 0).all()
    assert spec.loglik(theta, model.prepare(log, "s01")) == pytest.approx(
        steps["info_logp"].sum(), abs=1e-8
    )


def test_walkway_episode_ends_at_the_path_end_in_both_loops():
    """A terminal step ends the compiled episode early, as it ends the Gymnasium loop."""
    config = AgentConfig(scheduler="given", tau=0.5)
    # one action, straight on, no noise, along a straight 3 m path: the end after ~14 steps
    settings = {"n_obstacles": 0, "n_targets": 0, "path_length": 3.0, "max_bend_deg": 0.0,
                "episode_len": 200, "turns": (0.0,), "noise_var": 0.0}
    traj = run_agent(make_task("walkway", **settings), config, 2, 9)
    task = make_task("walkway", **settings)
    rows = reference_episode.play(task, ModularAgent(config, task.modules, True), 2, 9)
    lengths = np.bincount(traj.data.episode)
    assert lengths.tolist() == [14, 14] and len(rows) == 28
    np.testing.assert_array_equal(traj.raw["x"], [r.raw["x"] for r in rows])
