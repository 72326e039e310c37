"""``modfit convert --foxglove`` refuses bad input in one line and writes nothing.

On a small hand-written walkway trial (no shared data needed): route
predictions that are not usable, options that do not go together, and the
optional extra not installed.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from modfit.cli.main import main

pytest.importorskip("mcap_protobuf", reason="needs modfit[recordings]")
pytest.importorskip("foxglove_schemas_protobuf", reason="needs modfit[recordings]")

DATA = Path(__file__).resolve().parents[1] / "datasets"
HEADER = "trial,origin,target,x,z,subject,condition,n_steps,fit\n"
GRIDWORLD = """# modfit-log 1
# {"task": "gridworld", "modules": [{"name": "a", "n_states": 2, "n_actions": 2}], \
"shared_actions": true, "settings": {}, "source": "", "generator": null, "subjects": {}, \
"notes": [], "schema_version": 1, "modfit_version": "0.1.0"}
subject,episode,step,active,action,state_a,reward
s1,0,0,a,1,0,1.0
"""


@pytest.fixture
def walk(tmp_path):
    """A folder with one trial, 7_1_4 (both): 8 samples walking +x by 0.1 m, lines 0-7."""
    folder = tmp_path / "vr" / "subj7"
    folder.mkdir(parents=True)
    lines = [f"{t}#{0.1 * t:.3f},0.0,90#3,0.5;#4,-0.5;#0,0;2,0;4,0;6,0;#6,0" for t in range(8)]
    (folder / "7_1_4.data").write_text("\n".join(lines) + "\n")
    return tmp_path / "vr"


def convert(capsys, *args):
    code = main(["convert", *map(str, args)])
    return code, capsys.readouterr().err


def routes(tmp_path, text, header=HEADER):
    p = tmp_path / "R.csv"
    p.write_text(header + text)
    return p


@pytest.mark.parametrize("header, rows, message", [
    ("trial,origin,target,subject\n", "7_1_4,1,3,7\n",
     r"R.csv, line 1: no column(s) 'x', 'z'; the file's columns: trial, origin, target, "
     "subject (expected trial, origin, target, x, z: the output of modfit predict --queries)"),
    ("trial,origen,target,x,z\n", "7_1_4,1,3,0.5,0\n",
     "R.csv, line 1: no column(s) 'origin' (did you mean 'origen'?)"),
    (HEADER, "7_1_4,1,3,0.5,0,7,both,2,7@both\n7_9_4,1,3,0.5,0,7,both,2,7@both\n",
     "R.csv, line 3, field 'trial': trial '7_9_4' is not among the trials drawn (7_1_4) "
     "(did you mean '7_1_4'?)"),
    (HEADER, "7_1_4,1,30,0.5,0,7,both,2,7@both\n",
     "R.csv, line 2, field 'target': line 30 of trial 7_1_4 is beyond its last sample "
     "(line 7); lines are 0-based"),
    (HEADER, "7_1_4,-1,3,0.5,0,7,both,2,7@both\n",
     "R.csv, line 2, field 'origin': '-1': expected a 0-based line number"),
    (HEADER, "7_1_4,3,3,0.5,0,7,both,2,7@both\n",
     "R.csv, line 2, field 'target': target line 3 is not after origin line 3"),
    (HEADER, "7_1_4,1,3,east,0,7,both,2,7@both\n",
     "R.csv, line 2, field 'x': 'east': expected a number (metres)"),
    (HEADER, "7_1_4,1,3,0.5,nan,7,both,2,7@both\n",
     "R.csv, line 2, field 'z': 'nan': expected a finite number (metres)"),
    (HEADER, "7_1_4,1,3,0.5\n", "R.csv, line 2: 4 cells, expected 9"),
    (HEADER, "", "R.csv: no predictions (a header and no rows)"),
    ("", "", "R.csv: an empty file"),
])
def test_bad_route_predictions_are_refused_and_nothing_is_written(
        walk, tmp_path, capsys, header, rows, message):
    out = tmp_path / "out.mcap"
    code, err = convert(capsys, walk, "--foxglove", out, "--routes",
                        routes(tmp_path, rows, header))
    assert code == 2
    assert message in err and err.count("\n") == 1, err
    assert not out.exists()
    assert list(tmp_path.glob(".out.mcap.*")) == []  # no temporary file left either


def test_an_existing_output_is_left_as_it_was(walk, tmp_path, capsys):
    out = tmp_path / "out.mcap"
    out.write_bytes(b"before")
    bad = routes(tmp_path, "7_2_4,1,3,0.5,0,7,both,2,7@both\n")
    code, err = convert(capsys, walk, "--foxglove", out, "--routes", bad, "--force")
    assert code == 2 and "trial '7_2_4' is not among the trials drawn" in err
    assert out.read_bytes() == b"before"
    code, err = convert(capsys, walk, "--foxglove", out)
    assert code == 2 and "exists; pass --force to overwrite it" in err
    assert out.read_bytes() == b"before"
    good = routes(tmp_path, "7_1_4,1,3,0.5,0,7,both,2,7@both\n")
    assert convert(capsys, walk, "--foxglove", out, "--routes", good, "--force")[0] == 0
    assert out.read_bytes().startswith(b"\x89MCAP0\r\n")


def test_without_the_extra_the_error_names_it(walk, tmp_path, capsys, monkeypatch):
    for name in [n for n in sys.modules if n.split(".")[0] in (
            "foxglove_schemas_protobuf", "mcap_protobuf")] + ["foxglove_schemas_protobuf"]:
        monkeypatch.setitem(sys.modules, name, None)
    out = tmp_path / "out.mcap"
    code, err = convert(capsys, walk, "--foxglove", out)
    assert code == 2
    assert ("--foxglove needs foxglove-schemas-protobuf and mcap-protobuf-support "
            "(foxglove-schemas-protobuf is not installed): pip install \"modfit[recordings]\""
            ) in err
    assert not out.exists()


@pytest.mark.parametrize("args, message", [
    (["{walk}", "{tmp}/o.csv", "--routes", "R.csv"],
     "--routes: only with --foxglove (modfit convert LOG --foxglove OUT.mcap)"),
    (["{walk}", "{tmp}/o.csv", "--rate", "5"], "--rate: only with --foxglove"),
    (["{walk}", "--foxglove"], "the following arguments are required: OUT"),
    (["{walk}", "--foxglove", "{tmp}/o.csv"],
     "o.csv: --foxglove writes MCAP; expected a file name ending in .mcap"),
    (["{walk}", "--foxglove", "{tmp}/none/o.mcap"], "folder {tmp}/none does not exist"),
    (["{walk}", "--foxglove", "{tmp}/o.mcap", "--rate", "0"],
     "--rate 0.0: expected a positive number of samples per second"),
    (["{walk}", "--foxglove", "{tmp}/o.mcap", "--fits", "F.csv"],
     "--fits adds choice probabilities to a choice log; for a walkway log, draw route "
     "predictions with --routes R.csv"),
    (["{walk}", "--foxglove", "{tmp}/o.mcap", "--model", "bandit"], "--model: only with --fits"),
    ([str(DATA / "bimanual_example.csv"), "--foxglove", "{tmp}/o.mcap", "--routes", "R.csv"],
     "--routes draws walkway route predictions;"),
    ([str(DATA / "bimanual_example.csv"), "--foxglove", "{tmp}/o.mcap", "--fits",
      "{tmp}/nofits.csv"], "nofits.csv"),
])
def test_options_that_do_not_go_together(walk, tmp_path, capsys, args, message):
    args = [a.format(walk=walk, tmp=tmp_path) for a in args]
    try:
        code, err = convert(capsys, *args)
    except SystemExit as done:  # argparse's own refusal
        code, err = done.code, capsys.readouterr().err
    assert code == 2
    assert message.format(tmp=tmp_path) in err, err
    assert not list(tmp_path.glob("o.*"))


def test_a_log_whose_recordings_are_gone(walk, tmp_path, capsys):
    trial = walk / "subj7" / "7_1_4.data"
    (walk / "subj7" / "7_2_1.data").write_text(trial.read_text())
    log = tmp_path / "walk.csv"
    assert convert(capsys, walk, log)[0] == 0
    trial.rename(tmp_path / "elsewhere.data")
    code, err = convert(capsys, log, "--foxglove", tmp_path / "o.mcap")
    assert code == 2 and "7/1 of" in err and "are no longer there" in err, err
    gridworld = tmp_path / "grid.csv"
    gridworld.write_text(GRIDWORLD)
    code, err = convert(capsys, gridworld, "--foxglove", tmp_path / "o.mcap")
    assert code == 2 and "a 'gridworld' log; --foxglove writes walkway-vr logs and choice logs" \
        in err, err
    assert not (tmp_path / "o.mcap").exists()
