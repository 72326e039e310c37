"""Every command refuses bad input in one line naming the file, exit status 2, --out kept.

Anything a command did not expect is modfit's internal error, also one line
(status 1) unless ``--debug`` asks for the traceback.
"""

from __future__ import annotations

import pandas as pd
import pytest

import modfit
from modfit.cli.main import main
from modfit.errors import LogFormatError
from modfit.formats import read_log, write_log

PRECIOUS = "precious output\n"


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """A bandit log, a bimanual log and the fits of a bimanual model, as files."""
    d = tmp_path_factory.mktemp("cli")
    bandit = d / "bandit.csv"
    write_log(modfit.simulate_log("bandit", "bandit", n_subjects=2, n_episodes=1, seed=1), bandit)
    bimanual = d / "bimanual.csv"
    write_log(modfit.simulate_log("bimanual", "bimanual-credit", n_subjects=2, seed=1), bimanual)
    bim_fits = d / "bim_fits.csv"
    assert main(["fit", str(bimanual), "--model", "bimanual-decomposed", "--starts", "1",
                 "--out", str(bim_fits), "--no-progress"]) == 0
    bandit_fits = d / "bandit_fits.csv"
    assert main(["fit", str(bandit), "--starts", "1", "--out", str(bandit_fits),
                 "--no-progress"]) == 0
    return {"bandit": bandit, "bimanual": bimanual, "bim_fits": bim_fits,
            "bandit_fits": bandit_fits}


def refused(capsys, argv, out, *words, code=2) -> str:
    """Run ``argv``: exit ``code``, one stderr line naming its words, ``out`` untouched."""
    out.write_text(PRECIOUS)
    capsys.readouterr()
    assert main([*argv, "--out", str(out), "--force"]) == code
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    for w in words:
        assert str(w) in err, err
    assert out.read_text() == PRECIOUS
    return err


# ------------------------------------------------------------------ empty and row-less logs
@pytest.mark.parametrize(
    "text,words",
    [
        ("", ["empty"]),
        ("subject,choice,reward\n", ["line 1", "no data rows"]),
        ("subject,choice,reward\r\n\r\n", ["line 1", "no data rows"]),
    ],
)
def test_fit_an_empty_bandit_csv(tmp_path, capsys, text, words):
    log = tmp_path / "b.csv"
    log.write_text(text)
    refused(capsys, ["fit", str(log), "--task", "bandit", "--columns", "subject=subject"],
            tmp_path / "o.csv", log, *words)


@pytest.mark.parametrize("text", ["", "subject,trial,choice_left,choice_right,reward\n"])
def test_fit_an_empty_bimanual_csv(tmp_path, capsys, text):
    log = tmp_path / "b.csv"
    log.write_text(text)
    refused(capsys, ["fit", str(log)], tmp_path / "o.csv", log)


def test_fit_a_canonical_log_without_rows_says_why(tmp_path, capsys, logs):
    log = tmp_path / "h.csv"
    log.write_text("".join(logs["bandit"].read_text().splitlines(keepends=True)[:3]))
    err = refused(capsys, ["fit", str(log)], tmp_path / "o.csv", log, "line 3", "no data rows")
    assert not err.rstrip().endswith(":")


def test_convert_an_empty_file(tmp_path, capsys):
    log = tmp_path / "z.mcap"
    log.write_bytes(b"")
    capsys.readouterr()
    assert main(["convert", str(log), str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err
    assert str(log) in err and "empty" in err and len(err.strip().splitlines()) == 1


# ------------------------------------------------------------------ predict checks its fits
def test_predict_with_a_log_as_fits(tmp_path, capsys, logs):
    refused(capsys, ["predict", str(logs["bandit"]), "--fits", str(logs["bandit"])],
            tmp_path / "p.csv", logs["bandit"], "not a fits table")


@pytest.mark.parametrize("content", ["", "a,b\n1,2\n", "subject,model\n"])
def test_predict_with_other_csv_as_fits(tmp_path, capsys, logs, content):
    fits = tmp_path / "f.csv"
    fits.write_text(content)
    refused(capsys, ["predict", str(logs["bandit"]), "--fits", str(fits)], tmp_path / "p.csv",
            fits)


def test_predict_with_fits_of_a_bimanual_model_on_a_bandit_log(tmp_path, capsys, logs):
    refused(capsys, ["predict", str(logs["bandit"]), "--fits", str(logs["bim_fits"])],
            tmp_path / "p.csv", logs["bim_fits"], "another task", "'bimanual'", "'bandit'")


def test_predict_without_the_sidecar_still_checks_the_model(tmp_path, capsys, logs):
    fits = tmp_path / "fits.csv"
    fits.write_text(logs["bim_fits"].read_text())
    refused(capsys, ["predict", str(logs["bandit"]), "--fits", str(fits)], tmp_path / "p.csv",
            "another task", "bimanual-decomposed")


def test_predict_with_walkway_fits_on_a_bandit_log(tmp_path, capsys, logs):
    fits = tmp_path / "walkway.csv"
    pd.DataFrame({"subject": ["s01"], "model": ["walkway-expert"], "w_path": [1.0]}).to_csv(
        fits, index=False
    )
    err = refused(capsys, ["predict", str(logs["bandit"]), "--fits", str(fits)],
                  tmp_path / "p.csv", "another task", "walkway")
    assert "condition" not in err


def test_predict_with_a_parameter_column_missing(tmp_path, capsys, logs):
    fits = tmp_path / "fits.csv"
    pd.read_csv(logs["bandit_fits"]).drop(columns="tau").to_csv(fits, index=False)
    refused(capsys, ["predict", str(logs["bandit"]), "--fits", str(fits)], tmp_path / "p.csv",
            "'tau'")


def test_predict_names_subjects_without_a_fit(tmp_path, capsys, logs):
    fits = tmp_path / "fits.csv"
    table = pd.read_csv(logs["bandit_fits"])
    table[table["subject"] == "s01"].to_csv(fits, index=False)
    out = tmp_path / "p.csv"
    assert main(["predict", str(logs["bandit"]), "--fits", str(fits), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "s02" in err
    assert set(pd.read_csv(out)["subject"]) == {"s01"}


def test_predict_with_matching_fits_works(tmp_path, logs):
    out = tmp_path / "p.csv"
    argv = ["predict", str(logs["bandit"]), "--fits", str(logs["bandit_fits"]), "--out", str(out)]
    assert main(argv) == 0
    assert len(pd.read_csv(out)) == len(read_log(logs["bandit"]))


# ------------------------------------------------------------------ option values
@pytest.mark.parametrize(
    "option,words",
    [
        (["--param", "alpha=abc"], ["--param alpha=abc", "'abc'", "number"]),
        (["--param", "alpha=0.2,tau=x"], ["--param tau=x", "number"]),
        (["--task-setting", "n_arms=two"], ["--task-setting n_arms=two"]),
        (["--param", "alpha"], ["--param 'alpha'", "NAME=VALUE"]),
        (["--param", "alpha=-1"], ["--param alpha=-1", "[0.0, 1.0]"]),
    ],
)
def test_simulate_names_the_option_and_parameter(tmp_path, capsys, option, words):
    refused(capsys, ["simulate", "bandit", "--no-progress", *option], tmp_path / "s.csv", *words)


# ------------------------------------------------------------------ the catch-all and --debug
def _broken_write(*args, **kwargs):
    raise RuntimeError("the disk\nis on fire")


def test_unexpected_exception_is_one_internal_error_line(tmp_path, capsys, logs, monkeypatch):
    import modfit.fitting.results as results

    monkeypatch.setattr(results.FitResult, "to_csv", _broken_write)
    out = tmp_path / "o.csv"
    err = refused(capsys, ["fit", str(logs["bandit"]), "--starts", "1", "--no-progress"], out,
                  logs["bandit"], "RuntimeError", "the disk is on fire", "--debug", code=1)
    assert err.startswith("modfit fit: error: internal error of modfit while working on ")
    assert "report it" in err and "did not expect this input" not in err


@pytest.mark.parametrize("where", ["before", "after"])
def test_debug_shows_the_traceback(tmp_path, capsys, logs, monkeypatch, where):
    import modfit.fitting.results as results

    monkeypatch.setattr(results.FitResult, "to_csv", _broken_write)
    argv = ["fit", str(logs["bandit"]), "--starts", "1", "--no-progress",
            "--out", str(tmp_path / "o.csv")]
    argv = ["--debug", *argv] if where == "before" else [*argv, "--debug"]
    with pytest.raises(RuntimeError, match="on fire"):
        main(argv)


def test_debug_shows_the_traceback_of_a_user_error_too(tmp_path, capsys):
    log = tmp_path / "b.csv"
    log.write_text("")
    assert main(["fit", str(log), "--debug", "--out", str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and err.strip().splitlines()[-1].startswith("modfit fit: error:")


def test_read_log_turns_a_reader_crash_into_a_log_format_error(tmp_path, monkeypatch, logs):
    import modfit.formats.csv_log as csv_log

    def crash(path):
        raise KeyError("boom")

    monkeypatch.setattr(csv_log, "read_csv_log", crash)
    with pytest.raises(LogFormatError) as info:
        read_log(logs["bandit"])
    assert str(logs["bandit"]) in str(info.value) and "KeyError" in str(info.value)
    assert isinstance(info.value.__cause__, KeyError)


def test_predict_with_an_unknown_or_absent_model(tmp_path, capsys, logs):
    base = ["predict", str(logs["bandit"]), "--fits", str(logs["bandit_fits"])]
    refused(capsys, [*base, "--model", "bandt"], tmp_path / "p.csv", "bandt")
    refused(capsys, [*base, "--model", "modular"], tmp_path / "p.csv", "no fits of model",
            "'modular'")


@pytest.mark.parametrize("param", ["alpha=True", "tau=false", "beta=[0.1,0.2]"])
def test_simulate_param_that_is_not_a_number_is_refused(tmp_path, capsys, param):
    out = tmp_path / "sim.csv"
    assert main(["simulate", "bandit", "--subjects", "1", "--param", param,
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--param {param.split('=')[0]}=" in err and "expected a number" in err
    assert not out.exists()


def test_simulate_expert_param_that_is_not_a_number_is_refused(tmp_path, capsys):
    out = tmp_path / "walk.csv"
    assert main(["simulate", "walkway", "--model", "walkway-expert", "--subjects", "1",
                 "--episodes", "1", "--param", "kappa=True", "--out", str(out)]) == 2
    assert "--param kappa=True: expected a number" in capsys.readouterr().err  # not 1.0
    assert not out.exists()
