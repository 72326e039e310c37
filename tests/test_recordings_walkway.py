"""Foreign walkway recordings read through a map (issue 24, item 1).

Each recording is written from a real walkway trial of the shared data with
the MCAP ecosystem's own writers (tests/recording_writers.py) and read with a
map from docs/log-format.md. Converted, it gives the log of the trial's
``.data`` file, and the walker's fit of it equals the fit of the ``.data``
trial within 1e-6; resampled, it equals the ``.data`` trial resampled by the
same function (:func:`modfit.formats.walkway_steps.resample_trial`).
"""

from __future__ import annotations

import dataclasses
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import VR

pytest.importorskip("mcap_ros2", reason="needs modfit[recordings]")
pytest.importorskip("mcap_protobuf", reason="needs modfit[recordings]")
pytest.importorskip("foxglove_schemas_protobuf", reason="needs modfit[recordings]")

import recording_writers as rw  # noqa: E402

from modfit.cli.main import main  # noqa: E402
from modfit.fit import fit  # noqa: E402
from modfit.formats.recording_log import read_recording, read_recording_trials  # noqa: E402
from modfit.formats.recording_map import StepRule  # noqa: E402
from modfit.formats.walkway_steps import resample_trial  # noqa: E402
from modfit.formats.walkway_trials import read_walkway_trial  # noqa: E402
from modfit.formats.walkway_vr import read_walkway_vr  # noqa: E402

DOC = Path(__file__).resolve().parents[1] / "docs" / "log-format.md"
TRIALS = ("31_11_4.data", "31_12_4.data")
EVERY, RATE = 10, 90  # a .data sample every 10 ticks of a 90 Hz clock
RESAMPLE = StepRule("resample", dt=0.15)  # between the poses of a 90 Hz or 60 Hz stream


def doc_map(name: str) -> str:
    """The map ``# map: NAME`` of docs/log-format.md, as the docs print it."""
    found = re.search(rf"```toml\n(# map: {re.escape(name)}\n.*?)```", DOC.read_text(), re.S)
    assert found, f"docs/log-format.md has no map {name}"
    return found.group(1)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    if not (Path(VR) / "subj31").is_dir():
        pytest.skip(f"walkway VR data not found at {VR}")
    folder = tmp_path_factory.mktemp("data")
    for name in TRIALS:
        shutil.copy(Path(VR) / "subj31" / name, folder / name)
    trials = [read_walkway_trial(folder / name) for name in TRIALS]
    return folder, trials


def knots(trial) -> np.ndarray:
    return rw.sample_times(trial.n_samples, EVERY, RATE)


def write_map(tmp: Path, name: str, text: str) -> Path:
    p = tmp / f"{name}.toml"
    p.write_text(text)
    return p


def assert_same_log(got, want):
    a, b = got.steps, want.steps
    assert list(a.columns) == list(b.columns)
    assert len(a) == len(b)
    for c in a.columns:
        x, y = a[c], b[c]
        if pd.api.types.is_float_dtype(y.dtype):
            np.testing.assert_allclose(x.to_numpy(float), y.to_numpy(float), rtol=0, atol=1e-9,
                                       err_msg=c)
        else:
            assert x.astype(str).tolist() == y.astype(str).tolist(), c


def assert_same_trials(got, want, atol=1e-9):
    assert got.subject == want.subject and got.trial == want.trial
    assert got.condition == want.condition and got.reversed == want.reversed
    np.testing.assert_allclose(got.xy, want.xy, rtol=0, atol=atol)
    np.testing.assert_allclose(got.heading, want.heading, rtol=0, atol=atol)
    np.testing.assert_allclose(got.waypoints, want.waypoints, rtol=0, atol=1e-12)
    assert len(got.targets) == len(want.targets)
    for kind in ("targets", "obstacles"):
        for g, w in zip(getattr(got, kind), getattr(want, kind), strict=True):
            np.testing.assert_allclose(g, w, rtol=0, atol=1e-12)


def walker_fit(log):
    r = fit(log, "walkway-walker", starts=1, seed=0, progress=False)
    assert not r.failed_, r.failed_
    return r.subjects_.set_index(["subject", "condition"]).sort_index()


def assert_same_fit(a, b):
    names = [c for c in a.columns if c in ("loglik", "n_obs") or c in _params()]
    np.testing.assert_allclose(a[names].to_numpy(float), b[names].to_numpy(float), rtol=1e-6,
                               atol=1e-6)


def _params():
    from modfit.models.registry import get_model

    return [p.name for p in get_model("walkway-walker").parameters_for(None)]


def test_ros2_at_the_data_times_is_the_data_file_and_fits_the_same(data, tmp_path):
    folder, trials = data
    trial = trials[0]
    rec = tmp_path / "ros2.mcap"
    rw.write_ros2(rec, trial, knots(trial))
    m = write_map(tmp_path, "ros2", doc_map("ros2-walkway"))
    got = read_recording(rec, m)
    want = read_walkway_vr(folder / TRIALS[0])
    assert_same_log(got, want)
    assert got.meta.source == f"recording:{rec}"
    assert_same_trials(read_recording_trials(rec, m)[("31", 11)], trial)
    assert_same_fit(walker_fit(got), walker_fit(want))


@pytest.mark.parametrize("dt", [0.15, 0.1])
def test_ros2_at_90_hz_resampled_is_the_data_trial_resampled(data, tmp_path, dt):
    _, trials = data
    trial = trials[0]
    text = doc_map("ros2-walkway").replace('rule = "native"', f'rule = "resample"\ndt = {dt}')
    m = write_map(tmp_path, "ros2-90", text)
    fast, slow = tmp_path / "fast" / "90hz.mcap", tmp_path / "slow" / "knots.mcap"
    fast.parent.mkdir()
    slow.parent.mkdir()
    rw.write_ros2(fast, trial, None, (EVERY, RATE))
    rw.write_ros2(slow, trial, knots(trial))
    want, _ = resample_trial(trial, knots(trial), StepRule("resample", dt=dt))
    assert want.n_samples == int((trial.n_samples - 1) * EVERY / RATE / dt + 1e-9) + 1
    for rec in (fast, slow):
        assert_same_trials(read_recording_trials(rec, m)[("31", 11)], want)
    if dt == 0.1:  # every step on a 90 Hz tick: the same numbers, so the same fit
        assert_same_fit(walker_fit(read_recording(fast, m)), walker_fit(read_recording(slow, m)))


def test_foxglove_protobuf_named_by_file_fits_the_same(data, tmp_path):
    folder, trials = data
    trial = trials[1]
    rec = tmp_path / "31_12_4.mcap"
    rw.write_protobuf(rec, trial, knots(trial))
    m = write_map(tmp_path, "fox", doc_map("foxglove-walkway"))
    got = read_recording(rec, m)
    want = read_walkway_vr(folder / TRIALS[1])
    assert_same_log(got, want)
    assert_same_fit(walker_fit(got), walker_fit(want))


def test_json_recording_of_a_subject_holds_both_trials(data, tmp_path):
    folder, trials = data
    rec = tmp_path / "subject31.mcap"
    rw.write_json(rec, trials, knots)
    m = write_map(tmp_path, "json", doc_map("json-walkway"))
    got = read_recording(rec, m)
    want = read_walkway_vr(folder)
    assert_same_log(got, want)
    by_key = read_recording_trials(rec, m)
    for t in trials:
        assert_same_trials(by_key[("31", t.trial)], t)
    assert_same_fit(walker_fit(got), walker_fit(want))


# A map written from docs/log-format.md alone for a layout none of the examples has: WebXR
# axes (y up, right-handed, facing -z), centimetres, a yaw in radians, 60 Hz, other topic
# names, the labels in a metadata record with values of the lab's own.
UNSEEN_MAP = """
kind = "walkway"

[frame]
units = "cm"
up = "y"
handedness = "right"

[steps]
rule = "resample"
dt = 0.15

[walker]
topic = "/xr/viewer"
position = "position"
yaw = "yaw"
yaw_unit = "rad"
forward = "-z"

[targets]
topic = "/xr/objects"
items = "objects"
where = { kind = "coin" }
position = "at"

[obstacles]
topic = "/xr/objects"
items = "objects"
where = { kind = "rock" }
position = "at"

[path]
topic = "/xr/route"
points = "vertices"

[labels]
subject = { metadata = "session", key = "participant" }
trial = { metadata = "session", key = "block" }
condition = { metadata = "session", key = "instruction" }
"""


def test_a_layout_not_seen_converts_correctly_from_a_map_of_the_docs(data, tmp_path):
    _, trials = data
    trial = trials[1]
    rec = tmp_path / "session.mcap"
    every, rate = 6, 60
    rw.write_webxr(rec, trial, None, (every, rate))
    m = write_map(tmp_path, "unseen", UNSEEN_MAP)
    got = read_recording_trials(rec, m)[("P31", 12)]
    want, _ = resample_trial(trial, rw.sample_times(trial.n_samples, every, rate), RESAMPLE)
    assert_same_trials(got, dataclasses.replace(want, subject="P31"), atol=1e-9)


def test_commands_convert_and_fit_a_recording(data, tmp_path, capsys):
    folder, trials = data
    rec = tmp_path / "recs"
    rec.mkdir()
    for t in trials:  # a folder of recordings, one per trial
        rw.write_protobuf(rec / f"{t.subject}_{t.trial}_{t.task}.mcap", t, knots(t))
    m = write_map(tmp_path, "fox", doc_map("foxglove-walkway"))
    out = tmp_path / "log.csv"
    assert main(["convert", str(rec), "--map", str(m), str(out)]) == 0
    assert_same_log(read_recording(rec, m), read_walkway_vr(folder))
    assert "through the map" in capsys.readouterr().out
    fits = tmp_path / "fits.csv"
    assert main(["fit", str(rec), "--map", str(m), "--starts", "1", "--no-progress",
                 "--out", str(fits)]) == 0
    fits_csv = tmp_path / "fits_csv.csv"  # the converted log fits the same: the map is in it
    assert main(["fit", str(out), "--starts", "1", "--no-progress", "--out",
                 str(fits_csv)]) == 0
    a, b = pd.read_csv(fits), pd.read_csv(fits_csv)
    np.testing.assert_allclose(a["loglik"], b["loglik"], rtol=1e-9)
    np.testing.assert_allclose(a["loglik"], walker_fit(read_walkway_vr(folder))["loglik"],
                               rtol=1e-6)
    pred = tmp_path / "pred.csv"
    assert main(["predict", str(rec), "--map", str(m), "--fits", str(fits),
                 "--out", str(pred)]) == 0
    assert len(pd.read_csv(pred)) > 0


def test_route_queries_on_a_recording_equal_those_on_its_data_files(data, tmp_path):
    # one recording holds both trials: they are named SUBJECT_TRIAL_TASK, as the .data files;
    # each query names the same samples by each source's own lines
    folder, trials = data
    rec = tmp_path / "subject31.mcap"
    rw.write_json(rec, trials, knots)
    m = write_map(tmp_path, "json", doc_map("json-walkway"))
    fits = tmp_path / "fits.csv"
    assert main(["fit", str(folder), "--by-condition", "--starts", "1", "--no-progress",
                 "--out", str(fits)]) == 0
    from_rec = read_recording_trials(rec, m)

    def queries(path, lines_of):
        rows = [(f"{t.subject}_{t.trial}_{t.task}", lines_of(t)[o], lines_of(t)[o + n])
                for t in trials for o, n in ((5, 10), (20, 15))]
        pd.DataFrame(rows, columns=["trial", "origin", "target"]).to_csv(path, index=False)
        return path

    q_data = queries(tmp_path / "q_data.csv", lambda t: t.lines)
    q_rec = queries(tmp_path / "q_rec.csv", lambda t: from_rec[(t.subject, t.trial)].lines)
    r_data, r_rec = tmp_path / "r_data.csv", tmp_path / "r_rec.csv"
    assert main(["predict", str(folder), "--fits", str(fits), "--queries", str(q_data),
                 "--out", str(r_data)]) == 0
    assert main(["predict", str(rec), "--map", str(m), "--fits", str(fits), "--queries",
                 str(q_rec), "--out", str(r_rec)]) == 0
    a, b = pd.read_csv(r_data), pd.read_csv(r_rec)
    assert len(a) == len(b) == 4
    np.testing.assert_allclose(b[["x", "z"]], a[["x", "z"]], atol=1e-9)


def test_two_trials_under_one_name_are_refused():
    import modfit.routes as routes
    from modfit.errors import UserError

    t = read_walkway_trial(Path(VR) / "subj31" / TRIALS[0])
    with pytest.raises(UserError, match="two trials are named '31_11_4'"):
        routes._trials([t, dataclasses.replace(t, trial=99)])
