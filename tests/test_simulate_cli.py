"""``modfit simulate``: same seed, same file; every task runs; bad input is refused."""

from pathlib import Path

import numpy as np
import pytest

from modfit.cli.main import main
from modfit.formats import read_log
from modfit.models.registry import get_model

DATASETS = Path(__file__).resolve().parents[1] / "datasets"


def test_bundled_log_is_reproduced_byte_for_byte(tmp_path):
    out = tmp_path / "sim.csv"
    code = main([
        "simulate", "bimanual", "--subjects", "20", "--variant", "credit",
        "--task-setting", "feedback=summed", "--param", "alpha=0.3", "--param", "beta=0.3",
        "--param", "tau=0.2", "--seed", "2013", "--out", str(out), "--no-progress",
    ])
    assert code == 0
    assert out.read_bytes() == (DATASETS / "bimanual_credit_sim.csv").read_bytes()


@pytest.mark.parametrize("task", ["gridworld", "foraging", "walkway", "bimanual", "bandit"])
@pytest.mark.parametrize("suffix", [".csv", ".mcap"])
def test_every_task_simulates_and_reads_back(task, suffix, tmp_path):
    out = tmp_path / f"{task}{suffix}"
    assert main(["simulate", task, "--subjects", "2", "--episodes", "2", "--seed", "1",
                 "--out", str(out), "--no-progress"]) == 0
    log = read_log(out)
    assert log.subjects == ["s01", "s02"]
    model = get_model(log.meta.generator["model"])
    spec = model.spec(log.meta)
    for s in log.subjects:
        data = model.prepare(log, s)
        theta = np.array([log.meta.subjects[s]["params"][n] for n in spec.names])
        recorded = log.steps.loc[log.steps["subject"] == s, "info_logp"].sum()
        # the likelihood at the generating parameters is the simulator's own log-probability
        assert spec.loglik(theta, data) == pytest.approx(recorded, abs=1e-8)


def test_expert_walker_simulation_matches_its_likelihood(tmp_path):
    from modfit.simulation import simulate_log

    params = {"w_path": 3.0, "w_obstacle": 4.0, "w_litter": 2.0, "kappa": 1.5}
    log = simulate_log("walkway", "walkway-expert", n_subjects=1, seed=4, n_episodes=2,
                       params=params)
    model = get_model("walkway-expert")
    spec = model.spec(log.meta)
    theta = np.array([log.meta.subjects["s01"]["params"][n] for n in spec.names])
    assert spec.loglik(theta, model.prepare(log, "s01")) == pytest.approx(
        log.steps["info_logp"].sum(), abs=1e-8
    )


@pytest.mark.parametrize(
    "args, message",
    [
        (["bimanul"], "unknown task"),
        (["bimanual", "--param", "bogus=1"], "no setting 'bogus'"),
        (["bimanual", "--param", "alpha=2"], "alpha=2"),
        (["bimanual", "--param", "alpha"], "expected NAME=VALUE"),
        (["gridworld", "--variant", "joint"], "--variant is for the bimanual task"),
        (["bimanual", "--subjects", "0"], "at least 1"),
    ],
)
def test_bad_arguments_give_one_clear_line(args, message, tmp_path, capsys):
    code = main(["simulate", *args, "--out", str(tmp_path / "x.csv"), "--no-progress"])
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "x.csv").exists()


def test_existing_output_is_not_overwritten(tmp_path, capsys):
    out = tmp_path / "x.csv"
    out.write_text("mine")
    assert main(["simulate", "bandit", "--out", str(out), "--no-progress"]) == 2
    assert out.read_text() == "mine"


def test_task_setting_takes_a_list(tmp_path):
    out = tmp_path / "walk.csv"
    code = main(["simulate", "walkway", "--episodes", "1", "--task-setting",
                 "turns=[-30,-15,0,15,30]", "--task-setting", "episode_len=20",
                 "--out", str(out), "--no-progress"])
    assert code == 0
    log = read_log(out)
    assert log.meta.settings["turns"] == [-30, -15, 0, 15, 30]
    assert log.meta.modules[0].n_actions == 5
