"""Route prediction (issue 19): the baselines worked by hand, and the quick run's outputs."""

import gzip
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analyses import walkway_routes_score as sc
from analyses.walkway_routes import split_trials
from modfit.formats.walkway_trials import WalkwayTrial

REPO = Path(__file__).resolve().parents[1]
VR = REPO.parent / "shared" / "data" / "walkway-vr"
SETTINGS = {**sc.SETTINGS, "horizons_m": [0.5, 1.0]}


def _trial(steps, z=0.5, waypoints=((0.0, 0.0), (10.0, 0.0)), condition="none", trial=1):
    """A walker along ``z`` in +x, step lengths ``steps``, beside a straight path along z = 0."""
    x = np.concatenate([[0.0], np.cumsum(steps)])
    xy = np.column_stack([x, np.full(len(x), z)])
    n = len(xy)
    empty = tuple(np.zeros((0, 2)) for _ in range(n))
    return WalkwayTrial(subject="1", trial=trial, task=1, condition=condition, file=Path("x"),
                        lines=np.arange(n), xy=xy, heading=np.zeros(n), targets=empty,
                        obstacles=empty, waypoints=np.array(waypoints, dtype=float),
                        reversed=False)


def test_straight_walk_beside_a_straight_path():
    # 0.1 m per sample, 0.5 m beside the centre line: keep going is exact, path following
    # is off by the 0.5 m offset; v = 0.1, so n = 5 and 10 samples; t + 10 <= 30
    rows, clipped = sc.score_trial(_trial([0.1] * 30), {}, SETTINGS)
    df = pd.DataFrame(rows)
    assert clipped == {}
    assert np.allclose(df["path_left_m"], 10.0 - 0.1 * df["step"])
    assert sorted(set(df["step"])) == list(range(5, 21))
    assert set(zip(df["horizon_m"], df["n_samples"], strict=True)) == {(0.5, 5), (1.0, 10)}
    for pre in ("err_", "errtd_"):
        assert np.allclose(df[pre + "keep_going"], 0.0, atol=1e-12)
        assert np.allclose(df[pre + "path_following"], 0.5)
    assert np.allclose(df["true_m"], df["n_samples"] * 0.1)


def test_speeding_up_separates_recent_and_true_distance():
    # 10 steps of 0.1 m, then 0.2 m: from t = 10, v = 0.1, the 1 m horizon is n = 10 samples,
    # in which the person walks 2 m, to x = 3.0
    rows, _ = sc.score_trial(_trial([0.1] * 10 + [0.2] * 20), {}, SETTINGS)
    r = next(r for r in rows if r["step"] == 10 and r["horizon_m"] == 1.0)
    assert r["n_samples"] == 10 and r["true_m"] == pytest.approx(2.0)
    assert r["err_keep_going"] == pytest.approx(1.0)  # at (2.0, 0.5)
    assert r["errtd_keep_going"] == pytest.approx(0.0, abs=1e-12)  # at (3.0, 0.5)
    assert r["err_path_following"] == pytest.approx(math.hypot(1.0, 0.5))  # at (2.0, 0)
    assert r["errtd_path_following"] == pytest.approx(0.5)  # at (3.0, 0)


def test_route_models_are_read_at_arc_length_and_at_their_own_steps():
    # a model that walks straight on at half the recent speed: read at the arc length it
    # is keep going; after n of its own steps it is n * 0.05 m short
    trial = _trial([0.1] * 30)

    def slow(t, v, need, nmax):
        k = int(math.ceil(need / 0.05)) + 1
        return trial.xy[t] + np.column_stack([np.arange(k + 1) * 0.05, np.zeros(k + 1)]), True

    rows, clipped = sc.score_trial(trial, {"slow": slow}, SETTINGS)
    df = pd.DataFrame(rows)
    assert clipped == {"slow": {"n": 0, "path_ends_first": 0}}
    assert np.allclose(df["err_slow"], df["err_keep_going"], atol=1e-9)
    assert np.allclose(df["errtd_slow"], df["errtd_keep_going"], atol=1e-9)
    assert np.allclose(df["err_slow_own"], df["n_samples"] * 0.05)


def test_path_end_and_standing_still():
    # the path ends 0.3 m ahead: path following stops at its last waypoint
    assert np.allclose(sc.path_following([(0, 0), (1, 0)], (0.7, 0.2), 2.0), (1.0, 0.0))
    assert np.allclose(sc.keep_going((1, 1), 90.0, 2.0), (1.0, 3.0))
    # a zero step keeps the reference direction; the first is the recorded heading
    ref = sc.reference_directions(np.array([[0, 0], [0, 1], [0, 1], [1, 1]], float), 30.0)
    assert np.allclose(ref, [30.0, 90.0, 90.0, 0.0])
    # slow origins (recent speed < 0.05 m) are not scored
    assert sc.origins(_trial([0.04] * 40).xy, SETTINGS) == []
    assert np.allclose(sc.point_at_arc(np.array([[0, 0], [1, 0], [1, 1]], float), 1.5),
                       (1.0, 0.5))


def test_split_holds_out_the_highest_numbered_and_keeps_one_for_training():
    trials = {("1", t): _trial([0.1] * 10, trial=t) for t in (9, 3, 5, 12)}
    trials.update({("2", t): _trial([0.1] * 10, trial=t) for t in (4, 8)})
    trials[("3", 1)] = _trial([0.1] * 10, trial=1)
    s = split_trials(trials, 2)
    assert s[("1", "none")] == {"train": [3, 5], "heldout": [9, 12]}
    assert s[("2", "none")] == {"train": [4], "heldout": [8]}
    assert s[("3", "none")] == {"train": [1], "heldout": []}


def test_goal_needs_every_condition():
    per = {"none": {"vs": {"walker_own": {"keep_going": {"ratio": 0.8, "p": 0.01},
                                          "path_following": {"ratio": 0.85, "p": 0.03}}}},
           "obst": {"vs": {"walker_own": {"keep_going": {"ratio": 0.8, "p": 0.01},
                                          "path_following": {"ratio": 0.95, "p": 0.01}}}}}
    g = sc.goal({"2": {"recent": per}}, ["none", "obst"])
    assert g["by_condition"]["none"]["met"] and not g["by_condition"]["obst"]["met"]
    assert not g["met"]
    assert sc.goal({"2": {"recent": {"none": per["none"]}}}, ["none"])["met"]


def test_ppc_goal_reads_distance_as_a_ratio_and_counts_within_the_spread():
    def m(person, sd, model):
        return {"person_mean": person, "person_sd": sd, "model_mean": model,
                "within": abs(model - person) <= sd}

    ppc = {"none": {"measures": {"path_distance": m(0.2, 0.01, 0.29), "targets": m(2, 1, 2.5),
                                 "obstacles": m(3, 2, 1.5)}},
           "obst": {"measures": {"path_distance": m(0.2, 0.01, 0.31), "targets": m(1, 1, 1),
                                 "obstacles": m(0, 0, 0.2)}}}
    g = sc.ppc_goal(ppc, ["none", "obst", "targ"])
    assert g["by_condition"]["none"]["path_distance_ratio"] == pytest.approx(1.45)
    assert g["by_condition"]["none"]["met"]  # 1.45x the people's distance is within 1.5x
    obst = g["by_condition"]["obst"]
    assert not obst["path_distance"] and obst["targets"] and not obst["obstacles"]
    assert not g["met"] and set(g["by_condition"]) == {"none", "obst"}


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    if not VR.exists():
        pytest.skip(f"walkway VR data not found at {VR}")
    out = tmp_path_factory.mktemp("walkway_routes")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "MODFIT_WALKWAY_DATA": str(VR)}
    proc = subprocess.run([sys.executable, "-m", "analyses.walkway_routes", "--out", str(out),
                           "--quick"], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, json.loads((out / "walkway_routes.json").read_text())


def test_quick_outputs(quick_run):
    out, res = quick_run
    for name in ("walkway_routes.json", "walkway_routes.md", "route_origins.csv.gz",
                 "ppc_trials.csv", "routes.png", "route_errors.png"):
        assert (out / name).stat().st_size > 0, name
    st = res["settings"]
    assert st["quick"] and st["data"] == str(VR.resolve()) and res["run_time_s"] > 0
    assert len(st["subjects"]) == 1 and res["skipped"] == []
    assert res["n_heldout_trials"] == 2 * len(st["conditions"])
    conds = st["conditions"]
    assert set(res["errors"]) == {"0.5", "1", "2", "3"}
    for per in res["errors"].values():
        assert set(per) == {"recent", "true"}
        for mode, pc in per.items():
            assert set(pc) == set(conds) | {"all"}
            for e in pc.values():
                want = {"walker", "keep_going", "path_following", "zhang"}
                assert want <= set(e["err"])
                assert ("walker_own" in e["err"]) == (mode == "recent")
                assert set(e["vs"]) == ({"walker", "walker_own"} if mode == "recent"
                                        else {"walker"})
                assert all(0 <= v < 20 for v in e["err"].values())
                for vs in e["vs"].values():
                    assert set(vs) == set(sc.BASELINES)
                    for v in vs.values():
                        assert 0 <= v["better"] <= 1 and v["n"] == e["n_trials"]
    for g in (res["goal"], *res["goal_other"].values()):
        assert g["horizon_m"] == "2" and set(g["by_condition"]) == set(conds)
        assert g["met"] == all(r["met"] for r in g["by_condition"].values())
    for c in conds:
        m = res["ppc"][c]["measures"]
        assert set(m) >= set(sc.PPC_MEASURES)
        assert m["steps"]["person_mean"] > 10 and isinstance(m["targets"]["within"], bool)
    with gzip.open(out / "route_origins.csv.gz", "rt") as f:
        df = pd.read_csv(f)
    assert {"subject", "condition", "trial", "step", "horizon_m", "n_samples", "speed",
            "true_m", "err_walker", "errtd_walker", "err_zhang"} <= set(df.columns)
    # held-out trials only: the two highest-numbered of each condition
    for key, v in res["split"].items():
        assert set(df[df["condition"] == key.split("@")[1]]["trial"]) <= set(v["heldout"])
    doc = (out / "walkway_routes.md").read_text()
    for part in ("## The goal", "### Horizon 2 m", "true distance", "## Predictive check"):
        assert part in doc


def test_missing_data_folder_says_where_it_looked(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "MODFIT_WALKWAY_DATA"}
    proc = subprocess.run([sys.executable, "-m", "analyses.walkway_routes", "--data",
                           str(tmp_path / "nowhere"), "--out", str(tmp_path / "out")],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and str(tmp_path / "nowhere") in proc.stderr
    assert "Traceback" not in proc.stderr
