"""Quick reproductions of the chapter's figures assert the chapter's findings.

Each quick figure runs once per test session (module-scoped fixtures);
together they take well under a minute on two cores. The full sizes are
never run here (``modfit reproduce FIGURE --out DIR``).
"""

import json
import os

import numpy as np
import pytest

from analyses.figures import FIGURES, get_figure
from modfit.agent.config import AgentConfig
from modfit.errors import UserError
from modfit.simulate import run_agent
from modfit.tasks.registry import make_task
from sims.common import resolve
from sims.fast_loop import run_fast

# ---------------------------------------------------------------- fast loop


@pytest.mark.parametrize(
    "task_name, config, n_episodes",
    [
        ("gridworld", AgentConfig(scheduler="given", tau=0.5, episode_end="truncate"), 12),
        ("gridworld", AgentConfig(scheduler="given", tau=0.5, credit="variance", q=0.01), 12),
        ("gridworld", AgentConfig(scheduler="given", tau=0.5, credit="kalman"), 3),
        ("foraging", AgentConfig(scheduler="softmax", n_active=4, tau=0.2, beta=0.2), 15),
        ("foraging", AgentConfig(scheduler="random", n_active=4, tau=0.2, beta=0.5), 15),
        ("walkway", AgentConfig(scheduler="random", n_active=2, tau=0.5, beta=0.2), 6),
        # the time-out rule (Pardo et al. 2018) on every task
        ("gridworld", AgentConfig(scheduler="given", tau=0.5, episode_end="timeout"), 12),
        ("foraging", AgentConfig(scheduler="softmax", n_active=4, tau=0.2, beta=0.2,
                                 episode_end="timeout", sched_anneal_episodes=5), 15),
        ("walkway", AgentConfig(scheduler="random", n_active=2, tau=0.5, beta=0.2,
                                episode_end="timeout"), 6),
    ],
)
def test_fast_loop_matches_run_agent(task_name, config, n_episodes):
    ref = run_agent(make_task(task_name), config, n_episodes, 11, record=True)
    fast = run_fast(make_task(task_name), config, n_episodes, 11)
    np.testing.assert_array_equal(fast.agent.Q, ref.agent.Q)
    np.testing.assert_array_equal(fast.agent.R, ref.agent.R)
    np.testing.assert_array_equal(fast.agent.P, ref.agent.P)
    d = ref.data
    assert fast.steps.sum() == d.n_steps
    per_episode = np.bincount(d.episode, weights=d.reward, minlength=n_episodes)
    np.testing.assert_array_equal(fast.reward, per_episode)
    firsts = np.flatnonzero(d.episode_starts())
    np.testing.assert_array_equal(fast.active, d.active[firsts])


def test_fast_loop_visit_statistics():
    task = make_task("gridworld")
    cfg = AgentConfig(scheduler="given", tau=0.5)
    ref = run_agent(task, cfg, 5, 3, record=True)
    fast = run_fast(make_task("gridworld"), cfg, 5, 3)
    d = ref.data
    t, i = np.nonzero(d.active)
    visits = np.zeros_like(fast.visits)
    np.add.at(visits, (i, d.states[t, i], d.actions[t, i]), 1)
    np.testing.assert_array_equal(fast.visits, visits)
    assert fast.reward_sum.sum() == pytest.approx(d.module_rewards[d.active].sum())


# ---------------------------------------------------------------- figures


@pytest.fixture(scope="module")
def fig3_4(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig3_4")
    return out, get_figure("fig3_4")(out, quick=True, progress=False)


@pytest.fixture(scope="module")
def fig5_7(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig5_7")
    return out, get_figure("fig5_7")(out, quick=True, progress=False)


@pytest.fixture(scope="module")
def fig9_10(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig9_10")
    return out, get_figure("fig9_10")(out, quick=True, progress=False)


def test_fig3_4_variance_weighting_beats_every_fixed_beta(fig3_4):
    out, f = fig3_4
    acc = f["accumulated_reward_per_agent"]
    fixed = [c for c in acc if c.startswith("beta")]
    assert len(fixed) == 5
    for c in fixed:
        assert acc["variance"] > acc[c], (c, acc)
    assert f["variance_beats_every_fixed_beta"]
    # the full filter is close to (within 10 %) or better than variance weighting
    assert f["kalman_over_variance"] > 0.9
    # large betas with up to 7 co-active agents diverge
    assert acc["beta0.8"] < 0 < acc["beta0.1"]


def test_fig3_4_eq20_as_written_is_run_beside_modfits(fig3_4):
    out, f = fig3_4
    acc = f["accumulated_reward_per_agent"]
    assert f["settings"]["eq20_sigma_obs2"] == 0.0
    assert f["provenance"]["eq20_sigma_obs2"] == "chapter"
    assert f["provenance"]["variance_sigma_obs2"] == "modfit"
    # sigma_obs2 = 0 keeps the P update well defined: finite, and it learns
    assert f["variance_eq20_finite"]
    assert f["variance_eq20_beats_every_fixed_beta"], acc
    assert f["variance_eq20_over_variance"] == pytest.approx(acc["variance_eq20"] / acc["variance"])


def test_fig5_7_reward_learning_and_scheduling(fig5_7):
    out, f = fig5_7
    assert f["all_good_betas_learn_rewards"], f["good_betas_learn_rewards"]
    assert f["beta05_does_not_learn_rewards"]
    assert f["random_earns_less_than_good_betas"]
    per = f["per_condition"]
    assert per["random"]["correct_last10pct"] < per["beta0.1"]["correct_last10pct"]
    # the 40-step limit is a time-out (Pardo et al. 2018); the value error falls
    assert f["settings"]["episode_end"] == "timeout"
    for c in ("beta0.01", "beta0.1", "beta0.2", "random"):
        assert per[c]["q_rms_final"] < per[c]["q_rms_initial"], (c, per[c])
    assert not f["learns_to_schedule"]["random"]


def test_fig9_10_reward_estimates_approach_true_values(fig9_10):
    out, f = fig9_10
    assert f["all_modules_approach_true_rewards"], f["summary"]
    for name, true in (("path", 0.8), ("obstacle", 1.0), ("litter", 4.0)):
        v = f["per_module"][name]
        assert v["true_reward"] == true
        assert abs(v["implied_reward_mean"] - true) <= 0.15 * true
        assert v["rms_final"] < v["rms_initial"]


@pytest.mark.parametrize(
    "fixture, files",
    [
        ("fig3_4", ["fig3.png", "fig4.png", "fig4_accumulated.csv", "fig3_q_rms.csv"]),
        ("fig5_7", ["fig5.png", "fig6.png", "fig7.png", "fig5_reward.csv", "fig7_raster.csv"]),
        ("fig9_10", ["fig9.png", "fig10.png", "fig9_rms.csv", "reward_summary.csv"]),
    ],
)
def test_outputs_written(request, fixture, files):
    out, f = request.getfixturevalue(fixture)
    extra = "summary.csv" if fixture != "fig9_10" else "fig9_10_tables.csv"
    for name in files + ["findings.json", extra]:
        assert (out / name).stat().st_size > 0, name
    on_disk = json.loads((out / "findings.json").read_text())
    assert on_disk["quick"] is True
    assert set(on_disk["provenance"].values()) == {"chapter", "modfit"}


def test_rerun_resumes_from_saved_runs(fig3_4):
    out, f = fig3_4
    runs = sorted((out / "runs").glob("*.npz"))
    assert runs
    before = {p: os.stat(p).st_mtime_ns for p in runs}
    again = get_figure("fig3_4")(out, quick=True, progress=False)
    assert {p: os.stat(p).st_mtime_ns for p in runs} == before
    assert again["accumulated_reward_per_agent"] == f["accumulated_reward_per_agent"]


# ---------------------------------------------------------------- registry and CLI


def test_unknown_figure_lists_the_names():
    with pytest.raises(UserError) as err:
        get_figure("fig99")
    for name in ("fig3_4", "fig5_7", "fig9_10", "fig4"):
        assert name in str(err.value)
    assert set(FIGURES) >= {"fig3", "fig4", "fig5", "fig6", "fig7", "fig9", "fig10"}


def test_cli_unknown_figure_exits_2(capfd):
    from modfit.cli.main import main

    assert main(["reproduce", "fig99", "--out", "unused"]) == 2
    assert "fig5_7" in capfd.readouterr().err


def test_settings_mark_chapter_and_modfit_values():
    from sims import foraging_study, gridworld_study, walkway_study

    for mod in (gridworld_study, foraging_study, walkway_study):
        s = mod.SETTINGS
        assert not set(s["chapter"]) & set(s["modfit"])
        assert set(s["quick"]) <= set(s["chapter"]) | set(s["modfit"])
        assert resolve(s, quick=True)["n_reps"] >= 2
    assert gridworld_study.SETTINGS["chapter"]["betas"] == [0.01, 0.1, 0.2, 0.4, 0.8]
    assert foraging_study.SETTINGS["chapter"]["betas"] == [0.01, 0.1, 0.2, 0.5]
    assert walkway_study.SETTINGS["chapter"]["rewards"] == [0.8, 1.0, 4.0]
