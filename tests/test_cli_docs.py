"""docs/cli.md is generated from the parsers and must match them."""

from pathlib import Path

from modfit.cli.main import build_parser, main
from modfit.cli.reference_doc import render

DOC = Path(__file__).resolve().parents[1] / "docs" / "cli.md"


def test_cli_doc_is_up_to_date():
    fix = "regenerate: python -m modfit.cli.reference_doc > docs/cli.md"
    assert DOC.read_text() == render(), fix


def test_every_subcommand_is_registered():
    parser = build_parser()
    names = set(parser._subparsers._group_actions[0].choices)
    assert {"simulate", "convert", "fit", "compare", "predict"} <= names


def test_version(capsys):
    assert main(["--version"]) == 0
    assert "modfit" in capsys.readouterr().out
