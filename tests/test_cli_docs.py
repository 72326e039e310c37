"""docs/cli.md is generated from the parsers and must match them."""

from importlib import metadata
from pathlib import Path

import pytest

from modfit.cli.main import build_parser, main
from modfit.cli.reference_doc import render

DOC = Path(__file__).resolve().parents[1] / "docs" / "cli.md"


def test_cli_doc_is_up_to_date():
    fix = "regenerate: python -m modfit.cli.reference_doc > docs/cli.md"
    assert DOC.read_text() == render(), fix


ALL_SUBCOMMANDS = {
    "simulate", "convert", "fit", "compare", "predict", "recover", "decompose", "reproduce",
}


def test_every_subcommand_is_registered():
    # build_parser skips a sub-command whose module is missing: this is what notices
    parser = build_parser()
    names = set(parser._subparsers._group_actions[0].choices)
    assert names == ALL_SUBCOMMANDS


@pytest.mark.parametrize("name", sorted(ALL_SUBCOMMANDS))
def test_every_subcommand_has_help(name, capsys):
    with pytest.raises(SystemExit) as done:
        main([name, "--help"])
    assert done.value.code == 0
    assert f"usage: modfit {name}" in capsys.readouterr().out


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"modfit {metadata.version('modfit')}"
