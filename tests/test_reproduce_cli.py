"""``modfit reproduce`` runs the repository's figure scripts in the clone, and only there."""

from __future__ import annotations

from pathlib import Path

from modfit.cli.main import main
from modfit.cli.reproduce import find_clone

REPO = Path(__file__).resolve().parents[1]


def test_find_clone_from_the_root_and_from_inside():
    assert find_clone(REPO) == REPO
    assert find_clone(REPO / "modfit" / "cli") == REPO


def test_outside_a_clone_it_says_to_run_from_one(tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)
    assert find_clone(tmp_path) is None
    assert main(["reproduce", "fig3", "--out", "o", "--quick"]) == 2
    err = capfd.readouterr().err
    assert "not inside a clone of the modfit repository" in err
    assert "clone the repository" in err
    assert not (tmp_path / "o").exists()


def test_inside_a_clone_it_runs_the_figure_scripts(monkeypatch, capfd, tmp_path):
    # the figure scripts answer (here: their refusal of a missing FIGURE), from any subfolder
    monkeypatch.chdir(REPO / "docs")
    assert main(["reproduce", "--out", str(tmp_path / "o")]) == 2
    assert "give a FIGURE (fig3_4, fig5_7, fig9_10) or --all" in capfd.readouterr().err
    assert main(["reproduce", "fig99", "--out", str(tmp_path / "o")]) == 2
    assert "unknown figure 'fig99'" in capfd.readouterr().err
