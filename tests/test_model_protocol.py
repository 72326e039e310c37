"""One model protocol: every model is simulated, fitted and predicted through it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import modfit
from modfit.errors import ModelSpecError, UserError
from modfit.models.agent_models import AgentModel
from modfit.models.registry import get_model, model_names
from modfit.protocol import Model
from modfit.simulation import default_model, simulate_log
from modfit.tasks.registry import TASKS


@pytest.mark.parametrize("name", model_names())
def test_every_registered_model_implements_the_protocol(name):
    assert isinstance(get_model(name), Model)


def test_an_object_without_the_protocol_is_not_a_model():
    assert not isinstance(object(), Model)


@pytest.mark.parametrize("task", TASKS)
def test_every_task_names_its_default_model(task):
    name = default_model(task)
    assert name in model_names()
    assert simulate_log(task, n_subjects=1, n_episodes=1, seed=0).meta.generator["model"] == name


@pytest.mark.parametrize("name", ["walkway-expert", "walkway-expert-vm", "walkway-expert-zhang"])
def test_an_expert_walker_records_the_probabilities_its_likelihood_gives(name):
    # the von Mises walker was once simulated with the cosine turning cost
    model = get_model(name)
    params = {"kappa": 2.0, "w_obstacle": 3.0} | ({"nu": 8.0} if name.endswith("vm") else {})
    if name.endswith("zhang"):
        params.pop("kappa")
    log = simulate_log("walkway", name, n_subjects=1, n_episodes=2, seed=4, params=params)
    values = log.meta.subjects["s01"]["params"]
    data = model.prepare(log, "s01")
    replay = model.step_logprobs(values, data)
    np.testing.assert_allclose(replay, log.steps["info_logp"].to_numpy(), atol=1e-9)


def test_the_von_mises_walker_differs_from_the_cosine_walker():
    a = simulate_log("walkway", "walkway-expert", n_episodes=1, seed=2, params={"kappa": 3.0})
    b = simulate_log("walkway", "walkway-expert-vm", n_episodes=1, seed=2,
                     params={"kappa": 3.0, "nu": 20.0})
    assert not np.allclose(a.steps["info_logp"], b.steps["info_logp"][: len(a.steps)])


def test_a_model_that_cannot_simulate_says_so():
    with pytest.raises(ModelSpecError, match="walkway task only"):
        simulate_log("bandit", "walkway-expert", n_episodes=1)
    with pytest.raises(ModelSpecError, match="cannot be simulated yet"):
        simulate_log("walkway", "walkway-expert-vi", n_episodes=1)
    with pytest.raises(ModelSpecError, match="no setting 'alhpa'"):
        simulate_log("bandit", "bandit", params={"alhpa": 0.2})


def _unregistered() -> AgentModel:
    return dataclasses.replace(get_model("modular"), name="my-modular", settings={"gamma": 0.0})


def test_an_unregistered_model_simulates_and_fits():
    model = _unregistered()
    log = simulate_log("bandit", model, n_subjects=2, seed=3, params={"alpha": 0.4})
    assert log.meta.generator["model"] == "my-modular"
    result = modfit.fit(log, model, free=["alpha", "tau"], starts=1, progress=False)
    assert result.model == "my-modular"
    assert set(result.subjects_["model"]) == {"my-modular"}
    assert result.subjects_["error"].isna().all()


def test_workers_fit_an_unregistered_model_as_one_process_does():
    # issue 11, bug 4: workers looked the model up again by name
    model = _unregistered()
    log = simulate_log("bandit", model, n_subjects=3, seed=5)
    one = modfit.fit(log, model, free=["alpha", "tau"], starts=1, progress=False)
    two = modfit.fit(log, model, free=["alpha", "tau"], starts=1, progress=False, workers=2)
    np.testing.assert_allclose(two.subjects_["loglik"], one.subjects_["loglik"], rtol=1e-10)
    assert list(two.subjects_["subject"]) == list(one.subjects_["subject"])


def test_an_unregistered_model_that_cannot_be_pickled_is_refused_with_workers():
    model = dataclasses.replace(get_model("bandit"), name="my-bandit")  # a lambda adapter
    log = simulate_log("bandit", model, n_subjects=2, seed=5)
    with pytest.raises(UserError, match="cannot be sent to worker processes"):
        modfit.fit(log, model, starts=1, progress=False, workers=2)


def test_hierarchical_fit_keeps_the_em_record():
    # issue 11, bug 2: fit() dropped n_iter_, group_converged_, history_, group_cov_z_
    # and printed "EM: None iterations, NOT converged" for a converged fit
    alphas = {f"s0{i + 1}": {"alpha": a} for i, a in enumerate([0.1, 0.2, 0.35, 0.5, 0.7])}
    log = simulate_log("bimanual", "bimanual-decomposed", n_subjects=5, seed=2,
                       subject_params=alphas)
    result = modfit.fit(log, "bimanual-decomposed", free=["alpha"], fixed={"tau": 0.2},
                        hierarchical=True, starts=1, progress=False)
    assert result.group_converged_ is True
    assert isinstance(result.n_iter_, int) and 1 <= result.n_iter_ < 100
    assert len(result.history_) == result.n_iter_
    assert result.group_cov_z_.shape == (1, 1)
    assert list(result.group_.index) == ["alpha"]
    assert f"EM: {result.n_iter_} iterations, converged" in result.summary()


@pytest.mark.parametrize("task,name", [("bandit", "bandit"), ("walkway", "walkway-expert")])
def test_predictions_sum_to_the_fitted_loglik(task, name):
    from modfit.predict import predict

    log = simulate_log(task, name, n_subjects=2, seed=1, n_episodes=2)
    result = modfit.fit(log, name, starts=1, progress=False)
    table = predict(log, result.subjects_)
    fitted = result.subjects_.set_index("subject")["loglik"]
    for subject, rows in table.groupby("subject"):
        assert rows["logp"].sum() == pytest.approx(fitted[subject], abs=1e-6)
    np.testing.assert_allclose(table["p"], np.exp(table["logp"]))
    assert list(table.columns) == ["subject", "condition", "episode", "step", "logp", "p"]
