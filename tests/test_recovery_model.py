"""Model recovery: confusion and inversion matrices, winners, outputs, option errors."""

import numpy as np
import pandas as pd
import pytest

from modfit.errors import UserError
from modfit.recovery import model_recovery
from modfit.recovery.model_recovery import matrices

MODELS = ["bimanual-decomposed", "bimanual-joint"]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("mr") / "study"
    return model_recovery("bimanual", MODELS, n_subjects=4, n_trials=150, starts=1, seed=1,
                          out=out, progress=False)


def test_outputs(study):
    for name in ("fits.csv", "winners.csv", "confusion_bic.csv", "inversion_bic.csv",
                 "confusion_lme.csv", "inversion_lme.csv", "confusion_bic.png",
                 "confusion_lme.png", "study.json"):
        assert (study.out / name).exists(), name
    fits = pd.read_csv(study.out / "fits.csv")
    assert len(fits) == 2 * 4 * 2  # datasets x fitted models
    assert set(fits["fitted"]) == set(MODELS)
    assert {"bic", "lme", "loglik"} <= set(fits.columns)
    winners = pd.read_csv(study.out / "winners.csv")
    assert len(winners) == 8 and set(winners["winner_bic"]) <= set(MODELS)
    conf = pd.read_csv(study.out / "confusion_bic.csv", index_col=0)
    assert list(conf.index) == MODELS and list(conf.columns) == MODELS


def test_matrices_are_normalised_and_the_models_are_told_apart(study):
    for ev in ("bic", "lme"):
        conf = getattr(study, f"confusion_{ev}_")
        inv = getattr(study, f"inversion_{ev}_")
        assert np.allclose(conf.sum(axis=1), 1.0)
        cols = inv.sum(axis=0)
        assert np.allclose(cols[cols.notna()], 1.0)
    # separate feedback: the decomposed and joint learners differ clearly in 150 trials
    assert np.diag(study.confusion_bic_.to_numpy()).mean() >= 0.75


def test_matrices_by_hand():
    winners = pd.DataFrame({
        "simulated": ["A", "A", "A", "B", "B"],
        "winner_bic": ["A", "A", "B", "B", "B"],
    })
    conf, inv, counts = matrices(winners, ["A", "B"], "bic")
    assert counts.loc["A", "A"] == 2 and counts.loc["A", "B"] == 1
    assert conf.loc["A", "A"] == pytest.approx(2 / 3)
    assert inv.loc["A", "B"] == pytest.approx(1 / 3)  # p(simulated A | B wins)
    assert inv.loc["B", "B"] == pytest.approx(2 / 3)


def test_option_errors():
    with pytest.raises(UserError, match="at least 2"):
        model_recovery("bimanual", ["bimanual-joint"], n_subjects=2, progress=False)
    with pytest.raises(UserError, match="none of the models"):
        model_recovery("bimanual", MODELS, n_subjects=2, fixed={"kappa": 1.0}, progress=False)
