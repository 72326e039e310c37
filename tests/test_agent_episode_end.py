"""The likelihood replays the episode-end rule the log was simulated with (issue 10 §1.1)."""

import dataclasses

import numpy as np
import pytest

from modfit.errors import ModelSpecError
from modfit.formats import BehaviourLog
from modfit.models.agent_models import recorded_episode_end
from modfit.models.registry import get_model
from modfit.simulation import simulate_log

TASKS = ["gridworld", "foraging", "walkway", "bimanual", "bandit"]


def simulated(task, rule, n_episodes=3):
    return simulate_log(task, n_subjects=2, seed=5, n_episodes=n_episodes,
                        params={"episode_end": rule})


@pytest.mark.parametrize("rule", ["terminal", "truncate"])
@pytest.mark.parametrize("task", TASKS)
def test_likelihood_at_generating_parameters_is_the_simulators_logp(task, rule):
    log = simulated(task, rule)
    assert recorded_episode_end(log.meta, log.subjects[0]) == rule
    model = get_model(log.meta.generator["model"])
    spec = model.spec(log.meta)
    which = np.arange(len(spec.names), dtype=np.int64)
    for s in log.subjects:
        data = model.prepare(log, s)
        assert data.episode_end == rule
        theta = np.array([log.meta.subjects[s]["params"][n] for n in spec.names])
        recorded = log.steps.loc[log.steps["subject"] == s, "info_logp"].sum()
        assert spec.loglik(theta, data) == pytest.approx(recorded, abs=1e-8)
        assert spec.loglik_grad(theta, data, which)[0] == pytest.approx(recorded, abs=1e-8)
        assert spec.loglik_batch(theta[None, :], data)[0] == pytest.approx(recorded, abs=1e-8)
        steps = model.step_logprobs(dict(zip(spec.names, theta, strict=True)), data)
        np.testing.assert_allclose(
            steps, log.steps.loc[log.steps["subject"] == s, "info_logp"], atol=1e-10
        )


def test_the_rule_changes_the_likelihood_of_a_discounting_learner():
    log = simulated("gridworld", "truncate", n_episodes=6)
    model = get_model("modular")
    spec = model.spec(log.meta)
    data = model.prepare(log, "s01")
    theta = np.array([log.meta.subjects["s01"]["params"][n] for n in spec.names])
    as_terminal = dataclasses.replace(data, episode_end="terminal", dims=data.dims.copy())
    as_terminal.dims[2] = 1
    assert abs(spec.loglik(theta, data) - spec.loglik(theta, as_terminal)) > 1e-3


def test_model_declaring_another_rule_refuses_the_log():
    log = simulated("gridworld", "truncate", n_episodes=1)
    model = dataclasses.replace(get_model("modular"), name="modular-terminal",
                                settings={"episode_end": "terminal"})
    with pytest.raises(ModelSpecError, match="episode_end='truncate'") as err:
        model.check_log(log)
    assert "\n" not in str(err.value) and "'terminal' rule" in str(err.value)
    with pytest.raises(ModelSpecError, match="episode_end='truncate'"):
        model.prepare(log, "s01")
    agreeing = dataclasses.replace(model, settings={"episode_end": "truncate"})
    assert agreeing.prepare(log, "s01").episode_end == "truncate"


def test_a_log_without_a_rule_replays_with_the_default():
    log = simulated("gridworld", "truncate", n_episodes=1)
    meta = dataclasses.replace(log.meta, generator=None)
    assert recorded_episode_end(meta, "s01") is None
    bare = BehaviourLog(log.steps, meta, path=log.path, validate=False)
    assert get_model("modular").prepare(bare, "s01").episode_end == "terminal"


def test_an_unknown_recorded_rule_is_refused_naming_where():
    log = simulated("bandit", "terminal", n_episodes=1)
    meta = dataclasses.replace(log.meta, settings={**log.meta.settings, "episode_end": "x"},
                               generator=None)
    with pytest.raises(ModelSpecError, match="settings records episode_end='x'"):
        recorded_episode_end(meta)
