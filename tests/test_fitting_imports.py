"""What ``modfit --help`` and the fitting path import (a fresh interpreter each; no timing)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numba", "pandas", "scipy", "scipy.stats", "cvxpy", "matplotlib", "dask", "tqdm")


def loaded_after(code: str) -> set[str]:
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout
    return set(json.loads(out.strip().splitlines()[-1])) & set(HEAVY)


def test_help_loads_no_heavy_library():
    code = ("import contextlib, io\nfrom modfit.cli.main import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    try:\n        main(['--help'])\n    except SystemExit:\n        pass")
    assert loaded_after(code) == set()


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


def test_convert_knows_every_readable_format():
    from modfit.cli.convert import READ_FORMAT_NAMES
    from modfit.formats.detect import READ_FORMATS

    assert READ_FORMAT_NAMES == tuple(sorted(READ_FORMATS))
