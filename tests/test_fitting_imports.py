"""What ``modfit --help`` and the fitting path import (a fresh interpreter each; no timing)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from benchmarks.likelihood import cli_code, write_bandit_csv  # pytest pythonpath "."
from modfit.formats import BehaviourLog

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numba", "pandas", "scipy", "scipy.stats", "cvxpy", "matplotlib", "dask", "tqdm")


def loaded_after(code: str) -> set[str]:
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout
    return set(json.loads(out.strip().splitlines()[-1])) & set(HEAVY)


def test_help_loads_no_heavy_library():
    assert loaded_after(cli_code(["--help"])) == set()


def test_import_modfit_is_light_and_fit_stays_the_function():
    assert loaded_after("import modfit") == set()
    code = ("import modfit, types\nimport modfit.fit\nfrom modfit.fit import prepare_datasets\n"
            "assert callable(modfit.fit) and not isinstance(modfit.fit, types.ModuleType)")
    loaded_after(code)


def test_fitting_path_loads_only_what_it_uses():
    # scipy's optimiser is imported only by fits the compiled one does not run,
    # numba only once a compiled kernel is called
    loaded = loaded_after("import modfit.fitting.optimize, modfit.fitting.hierarchical")
    assert loaded == set(), loaded


def test_fit_results_need_no_pandas(tmp_path):
    # what `modfit fit` does with one model's result: summary, failures, FITS.csv + sidecar
    code = f"""
import modfit.cli.fit, modfit.fitting.results, modfit.models.expert, modfit.models.registry
from modfit.fitting.results import FitResult, SubjectFit
ok = SubjectFit(subject="s1", model="m", method="mle", params={{"a": 0.1, "b": 2.0}},
                se={{"a": 1e-05}}, loglik=-3.0, logpost=-3.0, n_obs=10, k=1, aic=8.0,
                bic=8.3, lme=-4.0, converged=True, at_bound=True, n_starts=2,
                bound_params=("a",), free=("a",), fev_per_start=(3, 4))
bad = SubjectFit.failed("s2", "m", "mle", ("a", "b"), ("a",), "no data, none")
r = FitResult([ok, bad], model="m", method="mle", names=("a", "b"), free=("a",))
r.summary(), r.evaluations(), repr(r), r["s1"], r.n_subjects, r.failed_
r.to_csv({str(tmp_path / "fits.csv")!r})
"""
    assert "pandas" not in loaded_after(code)
    assert (tmp_path / "fits.csv.json").exists()


def test_convert_knows_every_readable_format():
    from modfit.cli.convert import READ_FORMAT_NAMES
    from modfit.formats.detect import READ_FORMATS

    assert READ_FORMAT_NAMES == tuple(sorted(READ_FORMATS))


def test_plain_bandit_fit_job_loads_no_pandas(tmp_path):
    # issue 8's job, in small: read a plain bandit CSV, fit, summary, FITS.csv + sidecar
    csv = tmp_path / "bandit.csv"
    write_bandit_csv(csv, n_subjects=3, n_blocks=2)
    args = ["fit", str(csv), "--task", "bandit", "--columns",
            "subject=subject,episode=block,choice=choice,reward=reward", "--starts", "2",
            "--no-progress", "--out", str(tmp_path / "fits.csv")]
    assert "pandas" not in loaded_after(cli_code(args))
    assert (tmp_path / "fits.csv").read_text().count("\n") == 4


@pytest.mark.parametrize("suffix", [".csv", ".mcap"])
def test_canonical_log_fit_loads_no_pandas(tmp_path, suffix):
    import modfit
    from modfit.formats import write_log

    log = modfit.simulate_log("bandit", "bandit", n_subjects=2, n_episodes=2, seed=3)
    log.steps["info_gap"] = pd.array([1, None] * (len(log) // 2) + [1] * (len(log) % 2), "Int64")
    path = tmp_path / f"log{suffix}"
    write_log(BehaviourLog(log.steps, log.meta), path)
    args = ["fit", str(path), "--model", "bandit", "--starts", "2", "--no-progress",
            "--out", str(tmp_path / "fits.csv")]
    assert "pandas" not in loaded_after(cli_code(args))
    assert (tmp_path / "fits.csv").read_text().count("\n") == 3
