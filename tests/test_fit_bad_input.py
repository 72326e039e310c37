"""Fitting refuses what it cannot fit, names it, and still fits the other subjects."""

from pathlib import Path

import pytest

import modfit
from modfit.errors import ModelSpecError, UserError
from modfit.formats import BehaviourLog

VR = Path(__file__).resolve().parents[2] / "shared" / "data" / "walkway-vr"


def test_subject_with_one_trial_is_listed_and_others_fit():
    log = modfit.simulate_log("bimanual", "bimanual-credit", n_subjects=3, seed=1)
    steps = log.steps
    short = BehaviourLog(
        steps[(steps["subject"] != "s02") | (steps["step"] == 0)].reset_index(drop=True),
        log.meta,
    )
    result = modfit.fit(short, "bimanual-credit", starts=1, progress=False)
    assert "too few" in result.failed_["s02"]
    assert set(result.params_.index) == {"s01", "s03"}
    row = result.subjects_.set_index("subject").loc["s02"]
    assert isinstance(row["error"], str)


@pytest.mark.skipif(not VR.exists(), reason=f"walkway VR data not found at {VR}")
def test_learning_model_refuses_a_log_without_rewards():
    from modfit.formats.walkway_vr import read_walkway_vr

    with pytest.raises(ModelSpecError, match="records none"):
        modfit.fit(read_walkway_vr(VR / "subj31"), "modular", progress=False)


def test_unknown_subject_is_named():
    log = modfit.simulate_log("bandit", "bandit", n_subjects=2, seed=1)
    with pytest.raises(UserError, match="no subject"):
        modfit.fit(log, "bandit", subjects=["s09"], progress=False)


def test_model_for_another_task_is_refused():
    log = modfit.simulate_log("bandit", "bandit", n_subjects=1, seed=1)
    with pytest.raises(ModelSpecError, match="bimanual"):
        modfit.fit(log, "bimanual-joint", progress=False)


def test_workers_give_the_same_fits_as_one_process():
    log = modfit.simulate_log("bimanual", "bimanual-decomposed", n_subjects=4, seed=2)
    one = modfit.fit(log, "bimanual-decomposed", starts=2, progress=False)
    two = modfit.fit(log, "bimanual-decomposed", starts=2, progress=False, workers=2)
    assert one.subjects_["loglik"].tolist() == two.subjects_["loglik"].tolist()
    assert one.params_.equals(two.params_)


def test_a_log_without_steps_gets_a_reason():
    log = modfit.simulate_log("bandit", "bandit", n_subjects=1, seed=1)
    empty = BehaviourLog(log.steps.iloc[:0], log.meta)
    with pytest.raises(UserError, match="no steps$"):
        modfit.fit(empty, "bandit", progress=False)


def test_a_csv_with_a_header_and_no_rows_gets_a_reason(tmp_path):
    from modfit.formats import write_log

    path = tmp_path / "log.csv"
    write_log(modfit.simulate_log("bandit", "bandit", n_subjects=1, seed=1), path)
    path.write_text("".join(path.read_text().splitlines(keepends=True)[:3]))
    with pytest.raises(UserError, match="line 3: the header .* no data rows"):
        modfit.fit(path, "bandit", progress=False)
