"""``modfit decompose`` on a log file."""

import pandas as pd
import pytest

from modfit.cli.main import main
from modfit.formats import write_log
from modfit.simulation import simulate_log


@pytest.fixture(scope="module")
def log_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("logs") / "grid.csv"
    write_log(simulate_log("gridworld", n_episodes=40, seed=5), path)
    return path


def test_decompose_prints_summary_and_writes_table(log_file, tmp_path, capsys):
    out = tmp_path / "table.csv"
    assert main(["decompose", str(log_file), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "rank" in text and "distance to truth" in text and "agent0" in text
    frame = pd.read_csv(out)
    assert list(frame.columns) == [
        "module",
        "state",
        "action",
        "estimate",
        "identified",
        "n_visits",
        "truth",
    ]
    assert frame["n_visits"].min() >= 1
    ident = frame[frame["identified"]]
    assert (ident["estimate"] - ident["truth"]).abs().max() < 1e-6
    # no silent overwrite
    assert main(["decompose", str(log_file), "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err


def test_decompose_options_and_user_errors(log_file, capsys):
    assert main(["decompose", str(log_file), "--subject", "s01", "--nonneg", "--bounds=-1,20"]) == 0
    assert "subject to r >= 0 and -1 <= r <= 20" in capsys.readouterr().out
    assert main(["decompose", str(log_file), "--bounds", "5"]) == 2
    assert "--bounds" in capsys.readouterr().err
    assert main(["decompose", str(log_file), "--subject", "zz"]) == 2
    assert "no subject" in capsys.readouterr().err
    assert main(["decompose", str(log_file), "--solver", "NOSUCH"]) == 2
    assert "NOSUCH" in capsys.readouterr().err
