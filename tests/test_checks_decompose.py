"""Reward decomposition: recovery of true rewards, inseparable modules, online estimates."""

import numpy as np
import pandas as pd
import pytest

from modfit.checks import decompose, online_estimates
from modfit.formats import BehaviourLog, LogMeta
from modfit.simulation import simulate_log


def make_log(active_sets, states, actions, true, *, noise=0.0, seed=0, with_truth=True):
    """A shared-action log from per-step active sets, states and the true tables.

    ``active_sets``: list (one per episode) of module-name tuples; every episode
    has ``len(states[e])`` steps; ``true[name][s, a]`` is the module's reward.
    """
    names = list(true)
    n_states = {n: true[n].shape[0] for n in names}
    n_actions = true[names[0]].shape[1]
    rng = np.random.default_rng(seed)
    rows = []
    for e, (act, st, ac) in enumerate(zip(active_sets, states, actions, strict=True)):
        for t in range(len(ac)):
            row = {
                "subject": "s01",
                "episode": e,
                "step": t,
                "active": "|".join(act),
                "action": int(ac[t]),
            }
            G = 0.0
            for n in names:
                if n in act:
                    s = int(st[t][n])
                    r = true[n][s, ac[t]]
                    row[f"state_{n}"] = s
                    row[f"reward_{n}"] = r
                    G += r
                else:
                    row[f"state_{n}"] = pd.NA
                    row[f"reward_{n}"] = np.nan
            row["reward"] = G + noise * rng.standard_normal()
            rows.append(row)
    steps = pd.DataFrame(rows)
    if not with_truth:
        steps = steps.drop(columns=[f"reward_{n}" for n in names])
    meta = LogMeta(
        task="handmade",
        modules=tuple({"name": n, "n_states": n_states[n], "n_actions": n_actions} for n in names),
        shared_actions=True,
    )
    return BehaviourLog(steps, meta)


@pytest.fixture(scope="module")
def grid_log():
    return simulate_log("gridworld", n_episodes=100, seed=3)


@pytest.fixture(scope="module")
def grid_dec(grid_log):
    return decompose(grid_log)


@pytest.fixture(scope="module")
def forage_log():
    # predators that move every step make every reward a function of (s, a)
    return simulate_log("foraging", n_episodes=150, seed=2, task_settings={"predator_period": 1})


def test_gridworld_log_meets_rank_condition_and_gives_true_rewards(grid_dec):
    dec = grid_dec
    assert dec.status == "optimal"
    assert dec.rank == dec.n_entries  # every visited entry identified
    assert all(dec.identified[n][dec.n_visits[n] > 0].all() for n in dec.module_names)
    assert dec.distance_to_truth < 1e-6
    assert dec.residual_rms < 1e-6
    assert dec.inseparable_modules == []
    assert dec.n_truth_varies == 0
    # never-visited entries are NaN, visited ones finite
    for n in dec.module_names:
        assert np.isnan(dec.tables[n][dec.n_visits[n] == 0]).all()
        assert np.isfinite(dec.tables[n][dec.n_visits[n] > 0]).all()
    frame = dec.to_frame()
    assert list(frame.columns) == [
        "module",
        "state",
        "action",
        "estimate",
        "identified",
        "n_visits",
        "truth",
    ]
    assert len(frame) == dec.n_entries
    np.testing.assert_allclose(frame["estimate"], frame["truth"], atol=1e-6)


def test_foraging_identified_entries_match_truth(forage_log):
    dec = decompose(forage_log)
    idf = dec.identifiability
    assert 0 < dec.rank < dec.n_entries  # rarely visited entries are not identified
    assert idf.n_peeled > 0
    frame = dec.to_frame()
    ident = frame[frame["identified"]]
    assert len(ident) > 0.5 * len(frame)
    np.testing.assert_allclose(ident["estimate"], ident["truth"], atol=1e-6)
    assert dec.distance_to_truth < 1e-6
    # the residual is zero: rewards are a function of (s, a) and G is their sum
    assert dec.residual_rms < 1e-6
    text = dec.summary()
    assert "rank" in text and "predator0" in text


def test_stochastic_truth_is_reported():
    true = {"a": np.array([[1.0, 0.0]]), "b": np.array([[2.0, 0.0]])}
    log = make_log(
        [("a",), ("b",), ("a", "b")], [[{"a": 0, "b": 0}] * 2] * 3, [[0, 0], [0, 0], [0, 0]], true
    )
    steps = log.steps.copy()
    steps.loc[0, "reward_a"] = 3.0  # the first visit of a's entry paid 3, the second 1
    steps.loc[0, "reward"] = 3.0
    dec = decompose(BehaviourLog(steps, log.meta))
    assert dec.n_truth_varies == 1
    assert dec.truth_tables["a"][0, 0] == pytest.approx(1.5)  # visits paid 3, 1, 1, 1
    assert "varies across visits" in dec.summary()


def test_always_coactive_modules_are_inseparable_but_their_sum_is_identified():
    rng = np.random.default_rng(0)
    true = {n: rng.normal(size=(2, 2)) for n in ("x", "y", "z")}
    sets = [("x", "y"), ("x", "y", "z"), ("z",)] * 20
    states = [[{n: int(rng.integers(2)) for n in "xyz"} for _ in range(5)] for _ in sets]
    for ep in states:  # x and y see the same state, so their entries pair up
        for st in ep:
            st["y"] = st["x"]
    actions = [rng.integers(2, size=5) for _ in sets]
    log = make_log(sets, states, actions, true)
    dec = decompose(log)
    assert dec.inseparable_modules == [("x", "y")]
    assert not dec.identified["x"].any() and not dec.identified["y"].any()
    assert dec.identified["z"][dec.n_visits["z"] > 0].all()
    np.testing.assert_allclose(dec.tables["z"], true["z"], atol=1e-6)
    seen = dec.n_visits["x"] > 0
    np.testing.assert_allclose(
        (dec.tables["x"] + dec.tables["y"])[seen], (true["x"] + true["y"])[seen], atol=1e-6
    )
    # minimum-norm split: the unidentified offset is shared equally
    np.testing.assert_allclose(dec.tables["x"][seen], dec.tables["y"][seen], atol=1e-6)
    assert "modules x and y are always active together" in dec.summary()
    assert dec.distance_to_truth < 1e-6  # only z is identified, and it is exact
    # the entry groups that are only ever co-active are listed
    assert all(len(g) >= 2 for g in dec.coactive_groups)


def test_bounds_and_nonneg_constrain_the_solution():
    true = {"a": np.array([[1.0, -1.0]]), "b": np.array([[2.0, 0.5]])}
    sets = [("a",), ("b",), ("a", "b")] * 3
    states = [[{"a": 0, "b": 0}] * 2] * len(sets)
    actions = [[0, 1]] * len(sets)
    log = make_log(sets, states, actions, true)
    free = decompose(log)
    np.testing.assert_allclose(free.tables["a"], true["a"], atol=1e-7)
    pos = decompose(log, nonneg=True)
    assert np.all(pos.tables["a"] >= -1e-7)
    boxed = decompose(log, bounds=(0.0, 1.5))
    assert np.all(boxed.tables["b"] <= 1.5 + 1e-7)
    assert boxed.residual_rms > free.residual_rms


def test_subject_selection_and_errors(grid_log):
    from modfit.errors import UserError

    with pytest.raises(UserError, match="no subject"):
        decompose(grid_log, subject="nobody")
    with pytest.raises(UserError, match="lo <= hi"):
        decompose(grid_log, bounds=(1.0, 0.0))
    true = {"a": np.array([[1.0]]), "b": np.array([[2.0]])}
    log = make_log([("a",), ("a", "b")], [[{"a": 0, "b": 0}]] * 2, [[0], [0]], true)
    steps = log.steps.copy()
    steps["subject"] = ["s01", "s02"]
    steps["episode"] = 0
    two = BehaviourLog(steps, log.meta)
    one = decompose(two, subject="s02")
    assert one.subjects == ["s02"] and one.n_steps == 1
    assert decompose(two).subjects == ["s01", "s02"]


def test_online_estimates_approach_the_batch_solution_as_the_log_grows(grid_log, grid_dec):
    dec = grid_dec
    dists = [
        dec.distance_to(online_estimates(grid_log, beta=0.2, passes=p)) for p in (1, 4, 16, 64)
    ]
    assert all(b < a for a, b in zip(dists, dists[1:], strict=False))
    assert dists[-1] < 0.01 < dists[0]
    rhat = online_estimates(grid_log, beta=0.2, passes=64)
    assert decompose(grid_log, rhat=rhat).distance_to_rhat == pytest.approx(dists[-1])


def test_online_estimates_approach_the_batch_solution_as_beta_shrinks():
    # noisy G: with a smaller beta the online estimates fluctuate less around the batch fit
    rng = np.random.default_rng(1)
    names = [f"m{i}" for i in range(5)]
    true = {n: np.array([[v]]) for n, v in zip(names, [1.0, -2.0, 0.5, 3.0, 4.0], strict=True)}
    sets = []
    for _ in range(800):
        k = rng.integers(1, 5)
        sets.append(tuple(sorted(rng.choice(names, size=k, replace=False))))
    states = [[dict.fromkeys(names, 0)] * 10 for _ in sets]
    actions = [[0] * 10 for _ in sets]
    log = make_log(sets, states, actions, true, noise=0.5, seed=2)
    d_big = decompose(log, rhat=online_estimates(log, beta=0.2)).distance_to_rhat
    d_small = decompose(log, rhat=online_estimates(log, beta=0.01)).distance_to_rhat
    assert d_small < 0.5 * d_big
    assert d_small < 0.05


def test_agent_reward_estimates_list_is_accepted_as_rhat(grid_log, grid_dec):
    from modfit.agent.agent import ModularAgent
    from modfit.agent.config import AgentConfig

    agent = ModularAgent(AgentConfig(), grid_log.meta.modules, False)
    truth = grid_dec.to_frame()["truth"].to_numpy()
    dist = grid_dec.distance_to(agent.reward_estimates())  # all zeros
    assert dist == pytest.approx(np.sqrt(np.mean(truth**2)), rel=1e-6)
    true = {"a": np.array([[1.0]]), "b": np.array([[2.0]])}
    log = make_log([("a",), ("a", "b")], [[{"a": 0, "b": 0}]] * 2, [[0], [0]], true)
    dec = decompose(log, rhat={"a": np.array([[0.5]]), "b": np.array([[2.0]])})
    assert dec.distance_to_rhat == pytest.approx(np.sqrt(0.25 / 2))
    assert list(dec.to_frame()["rhat"]) == [0.5, 2.0]


def test_truth_from_summed_feedback_columns():
    log = simulate_log("bimanual", n_subjects=1, task_settings={"feedback": "summed"}, seed=0)
    dec = decompose(log)
    assert dec.truth_tables is not None
    assert dec.inseparable_modules == [("left", "right")]
