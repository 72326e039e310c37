"""``modfit convert LOG --foxglove OUT.mcap [--fits FITS.csv]`` on choice logs.

Issue 24, item 2.

The bundled bandit and bimanual examples are written as one JSON message per
trial and read back with ``mcap``'s reader: every message is validated
against the JSON schema in the file (``jsonschema``), and the choices,
rewards, times and fitted probabilities are checked against the log and
:func:`modfit.predict.predict`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader

from modfit.cli.main import main
from modfit.formats import read_log
from modfit.formats.bandit_csv import read_bandit_csv
from modfit.predict import predict

jsonschema = pytest.importorskip("jsonschema")

DATA = Path(__file__).resolve().parents[1] / "datasets"
BANDIT = ["--arms", "L,R",
          "--columns", "subject=id,episode=block,choice=arm,reward=win,trial=trial"]
PARAMS = {"alpha": 0.3, "beta": 1.0, "tau": 0.5, "gamma": 0.0, "q0": 0.0, "r0": 0.0}


def read_back(path):
    """``{topic: [(log_time, publish_time, sequence, message)]}`` and the schemas."""
    out: dict[str, list] = {}
    schemas = {}
    with open(path, "rb") as f:
        for schema, channel, m in make_reader(f).iter_messages(log_time_order=False):
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            schemas[schema.name] = json.loads(schema.data)
            out.setdefault(channel.topic, []).append(
                (m.log_time, m.publish_time, m.sequence, json.loads(m.data)))
    return out, schemas


def check_against_schema(messages, schemas):
    (schema,) = schemas.values()
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    for rows in messages.values():
        for *_, msg in rows:
            validator.validate(msg)
    return schema


def test_a_bandit_log_with_fitted_probabilities(tmp_path, capsys):
    fits = tmp_path / "fits.csv"
    subjects = ["p1", "p2", "p3"]  # the others have no fit: warned, no probabilities
    pd.DataFrame([{"subject": s, "model": "bandit", **PARAMS, "error": None}
                  for s in subjects]).to_csv(fits, index=False)
    out = tmp_path / "bandit.mcap"
    args = ["convert", str(DATA / "bandit_example.csv"), *BANDIT, "--foxglove", str(out),
            "--fits", str(fits), "--rate", "4"]
    assert main(args) == 0
    assert "no predictions for 5 subject(s)" in capsys.readouterr().err
    messages, schemas = read_back(out)
    schema = check_against_schema(messages, schemas)
    assert {"p", "logp", "p_1"} <= set(schema["properties"])
    log = read_bandit_csv(DATA / "bandit_example.csv", columns=BANDIT[3], arms="L,R")
    with pytest.warns(UserWarning, match="no predictions for 5 subject"):
        pred = predict(log, pd.read_csv(fits)).set_index(["subject", "episode", "step"])
    steps = log.steps
    assert sorted(messages) == sorted(f"/choices/{s}" for s in log.subjects)
    for subject in log.subjects:
        rows = messages[f"/choices/{subject}"]
        mine = steps[steps["subject"] == subject]
        assert len(rows) == len(mine)
        times = [t for t, *_ in rows]
        assert times == [round(k * 1e9 / 4) for k in range(len(mine))]
        assert [p for _, p, *_ in rows] == times
        assert [s for _, _, s, _ in rows] == list(range(len(mine)))
        msgs = [m for *_, m in rows]
        assert [m["trial"] for m in msgs] == list(range(len(mine)))
        assert [m["choice"] for m in msgs] == mine["action"].tolist()
        assert [m["reward"] for m in msgs] == mine["reward"].tolist()
        assert [(m["episode"], m["step"]) for m in msgs] == list(zip(
            mine["episode"], mine["step"], strict=True))
        if subject not in subjects:
            assert not any("p" in m for m in msgs)
            continue
        want = pred.loc[subject]
        p = np.array([m["p"] for m in msgs])
        np.testing.assert_array_equal(p, want.loc[list(zip(mine["episode"], mine["step"],
                                                           strict=True)), "p"].to_numpy())
        np.testing.assert_allclose(np.exp([m["logp"] for m in msgs]), p, rtol=1e-12)
        p1 = np.array([m["p_1"] for m in msgs])
        np.testing.assert_array_equal(p1, np.where(mine["action"] == 1, p, 1.0 - p))
        assert 0.5 < p.mean() < 1.0  # the fit predicts better than chance
    # subjects are laid over each other, in time order within the file
    with open(out, "rb") as f:
        all_times = [m.log_time for _, _, m in make_reader(f).iter_messages(
            log_time_order=False)]
    assert all_times == sorted(all_times)


def test_a_bimanual_log_has_one_choice_per_hand(tmp_path):
    out = tmp_path / "bimanual.mcap"
    assert main(["convert", str(DATA / "bimanual_example.csv"), "--foxglove", str(out)]) == 0
    messages, schemas = read_back(out)
    schema = check_against_schema(messages, schemas)
    assert "p" not in schema["properties"] and "choice" not in schema["properties"]
    log = read_log(DATA / "bimanual_example.csv")
    steps = log.steps
    for subject in log.subjects:
        mine = steps[steps["subject"] == subject]
        msgs = [m for *_, m in messages[f"/choices/{subject}"]]
        assert [t for t, *_ in messages[f"/choices/{subject}"]] == [
            k * 1_000_000_000 for k in range(len(mine))]
        for hand in ("left", "right"):
            assert [m[f"choice_{hand}"] for m in msgs] == mine[f"action_{hand}"].tolist()
            assert [m[f"reward_{hand}"] for m in msgs] == mine[f"reward_{hand}"].tolist()
        assert [m["info_rt_ms"] for m in msgs] == mine["info_rt_ms"].tolist()
        assert {m["condition"] for m in msgs} == set(mine["condition"])
