"""The quick run of the human walkway analysis: outputs exist, numbers finite and sensible."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
VR = REPO.parent / "shared" / "data" / "walkway-vr"


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    if not VR.exists():
        pytest.skip(f"walkway VR data not found at {VR}")
    out = tmp_path_factory.mktemp("walkway_human")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "-m", "analyses.walkway_human", "--data", str(VR), "--out", str(out),
         "--quick", "--doc", str(out / "doc.md")],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, json.loads((out / "walkway_human.json").read_text())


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
    out, _ = quick_run
    for name in ("walkway_human.json", "fits_expert.csv", "fits_zhang.csv", "latent_trials.csv",
                 "heldout_summary.csv", "heldout_vs_keep_going.csv", "trajectories.png",
                 "normalised_weights.png", "heldout_errors.png", "doc.md"):
        assert (out / name).stat().st_size > 0, name


def test_json_keys_and_numbers(quick_run):
    _, res = quick_run
    for key in ("settings", "path_direction", "fits", "normalised_weights", "claims", "latent",
                "heldout", "in_sample", "run_time_s"):
        assert key in res
    assert all(math.isfinite(v) for v in _finite_numbers(res))  # NaN is written as null
    assert set(res["fits"]) >= {"expert", "zhang", "expert_fixed_gamma", "expert_vm"}
    assert len(res["fits"]["expert"]) == 8  # 2 subjects x 4 conditions
    # the direction fix: half the trials are walked against the waypoint order
    assert res["path_direction"]["n_reversed"] == res["path_direction"]["n_trials"] // 2
    assert res["path_direction"]["ahead_share_fixed"] > 0.85
    lat = res["latent"]["agreement"]
    assert 0 <= lat["overall"] <= 1 and sum(map(sum, res["latent"]["confusion"]["counts"])) == 32
    for c in ("none", "obst", "targ", "both"):
        wn = res["normalised_weights"]["expert"][c]
        assert sum(wn[f"wn_{m}"]["mean"] for m in ("target", "obstacle", "path")) == (
            pytest.approx(1.0))


def test_every_model_beats_uniform_held_out(quick_run):
    _, res = quick_run
    uniform = -math.log(16)
    for cond, table in res["heldout"]["by_condition"].items():
        assert table["uniform"]["loglik_per_step"] == pytest.approx(uniform)
        for name, row in table.items():
            assert 0 <= row["err_argmax"] <= 180 and 0 <= row["err_circmean"] <= 180
            if name != "uniform":
                assert row["loglik_per_step"] > uniform, (cond, name)
                assert row["err_circmean"] < table["uniform"]["err_circmean"], (cond, name)
    # keep going predicts the previous direction: its two errors are the same
    kg = res["heldout"]["by_condition"]["all"]["keep_going"]
    assert kg["err_argmax"] == pytest.approx(kg["err_circmean"])


def test_missing_data_folder_says_where_it_looked(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "analyses.walkway_human", "--data", str(tmp_path / "nowhere"),
         "--out", str(tmp_path / "out")],
        cwd=REPO, capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2
    assert "not found" in proc.stderr and str(tmp_path / "nowhere") in proc.stderr
