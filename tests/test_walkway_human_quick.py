"""The quick run of the human walkway analysis on a folder it has not seen.

The folder is a copy of two subjects of the VR data, renamed (subjects 71 and
72) and with some trials left out, found through ``$MODFIT_WALKWAY_DATA``:
every table and figure must still be produced, and the numbers must hold
together (finite, consistent with each other).
"""

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
VR = REPO.parent / "shared" / "data" / "walkway-vr"
RENAME = {"31": "71", "32": "72"}
DROPPED = {"72_16_1.data", "72_22_4.data"}  # leaves subject 72 with 3 "none", 3 "both"


def _copy_subset(dest: Path) -> int:
    n = 0
    for old, new in RENAME.items():
        (dest / f"subj{new}").mkdir(parents=True)
        for f in sorted((VR / f"subj{old}").glob("*.data")):
            name = new + f.name[len(old):]
            if name not in DROPPED:
                shutil.copyfile(f, dest / f"subj{new}" / name)
                n += 1
    return n


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    if not VR.exists():
        pytest.skip(f"walkway VR data not found at {VR}")
    data = tmp_path_factory.mktemp("walkers")
    n_files = _copy_subset(data)
    out = tmp_path_factory.mktemp("walkway_human")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "MODFIT_WALKWAY_DATA": str(data)}
    proc = subprocess.run(
        [sys.executable, "-m", "analyses.walkway_human", "--out", str(out), "--quick",
         "--doc", str(out / "doc.md")],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, json.loads((out / "walkway_human.json").read_text()), n_files


def _finite_numbers(x):
    if isinstance(x, dict):
        for v in x.values():
            yield from _finite_numbers(v)
    elif isinstance(x, list):
        for v in x:
            yield from _finite_numbers(v)
    elif isinstance(x, float):
        yield x


def test_outputs_exist(quick_run):
    out, _, _ = quick_run
    for name in ("walkway_human.json", "fits_expert.csv", "fits_zhang.csv", "latent_trials.csv",
                 "heldout_summary.csv", "heldout_vs_keep_going.csv", "trajectories.png",
                 "normalised_weights.png", "heldout_errors.png", "rollout_origins.csv.gz",
                 "rollout_errors.png", "ppc_trials.csv", "ppc_trials.png", "doc.md"):
        assert (out / name).stat().st_size > 0, name
    doc = (out / "doc.md").read_text()
    for section in ("## Where the walker goes", "## Posterior predictive check",
                    "## Scored as Zhang et al. scored", "## What the data show"):
        assert section in doc
    assert "71" in doc and "31" not in doc.split("## Methods")[0]


def test_json_keys_and_numbers(quick_run):
    _, res, n_files = quick_run
    for key in ("settings", "path_direction", "fits", "normalised_weights", "claims", "latent",
                "heldout", "in_sample", "rollout", "ppc", "zhang_scored", "zhang_differences",
                "run_time_s"):
        assert key in res
    assert all(math.isfinite(v) for v in _finite_numbers(res))  # NaN is written as null
    assert res["settings"]["subjects"] == ["71", "72"]
    assert res["settings"]["n_trials"] == n_files
    assert set(res["fits"]) >= {"expert", "zhang", "expert_fixed_gamma", "expert_vm"}
    assert len(res["fits"]["expert"]) == 8  # 2 subjects x 4 conditions
    assert res["path_direction"]["ahead_share_fixed"] > 0.85
    lat = res["latent"]["agreement"]
    assert 0 <= lat["overall"] <= 1
    assert sum(map(sum, res["latent"]["confusion"]["counts"])) == n_files
    for c in ("none", "obst", "targ", "both"):
        wn = res["normalised_weights"]["expert"][c]
        assert sum(wn[f"wn_{m}"]["mean"] for m in ("target", "obstacle", "path")) == (
            pytest.approx(1.0))


def test_every_model_beats_uniform_held_out_pooled(quick_run):
    _, res, _ = quick_run
    uniform = -math.log(16)
    for cond, table in res["heldout"]["by_condition"].items():
        assert table["uniform"]["loglik_per_step"] == pytest.approx(uniform)
        for name, row in table.items():
            assert 0 <= row["err_argmax"] <= 180 and 0 <= row["err_circmean"] <= 180
            # pooled over conditions (one held-out trial per condition may be an outlier)
            if name != "uniform" and cond == "all":
                assert row["loglik_per_step"] > uniform, (cond, name)
                assert row["err_circmean"] < table["uniform"]["err_circmean"], (cond, name)
    kg = res["heldout"]["by_condition"]["all"]["keep_going"]
    assert kg["err_argmax"] == pytest.approx(kg["err_circmean"])


def test_rollout_holds_together(quick_run):
    _, res, _ = quick_run
    by_h = res["rollout"]["by_horizon"]
    assert set(by_h) == {"1", "2"}
    for c, e in by_h["2"].items():
        err = e["err"]
        # errors grow with the horizon
        assert err["keep_going"] > by_h["1"][c]["err"]["keep_going"], c
        # the persistence-only model's most probable walk is straight on: keep going exactly
        assert err["keep_going_vm_greedy"] == pytest.approx(err["keep_going"], rel=1e-9), c
        assert all(0 < v < 10 for v in err.values()), c
    goal = res["rollout"]["goal"]["expert_vm"]
    assert goal["met"] == all(r["below_keep_going_by_margin"] and r["below_path_following"]
                              for r in goal["by_condition"].values())


def test_ppc_and_zhang_tables(quick_run):
    _, res, _ = quick_run
    for c, e in res["ppc"]["by_condition"].items():
        p = e["person"]
        assert p["path_length"]["mean"] > 5 and p["path_distance"]["mean"] < 1.0, c
        assert set(e["models"]) == {"keep_going_vm", "expert", "expert_vm"}
        for m in e["models"].values():
            assert 0 <= m["reached_end"]["mean"] <= 1
    zs = res["zhang_scored"]
    assert zs["in_sample"]["n_excluded"] > 0 and zs["in_sample"]["n_scored"] > 0
    assert {d["aspect"] for d in res["zhang_differences"]} >= {
        "step length of a candidate move", "objects per module", "path", "heading grid"}


def test_missing_data_folder_says_where_it_looked(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "MODFIT_WALKWAY_DATA"}
    proc = subprocess.run(
        [sys.executable, "-m", "analyses.walkway_human", "--data", str(tmp_path / "nowhere"),
         "--out", str(tmp_path / "out")],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2
    assert "not found" in proc.stderr and str(tmp_path / "nowhere") in proc.stderr
    assert "Traceback" not in proc.stderr
    proc = subprocess.run(
        [sys.executable, "-m", "analyses.walkway_human", "--out", str(tmp_path / "out")],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2 and "MODFIT_WALKWAY_DATA" in proc.stderr
