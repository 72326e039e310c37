"""The per-step steering check (analyses/walkway_steering.py): which steps it scores, the
signs, and what the module's term adds."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analyses import walkway_steering as steer
from modfit.formats.walkway_trials import WalkwayTrial
from modfit.models.registry import get_model


def _trial(target=None, obstacle=None, n=12, turn_at=None):
    """A walk along z = 0 in +x at 0.25 m per sample (a left turn of 10 degrees at sample
    ``turn_at``), on a straight path, with one target and one obstacle standing still."""
    xy = [np.zeros(2)]
    h = 0.0
    for t in range(n - 1):
        if t == turn_at:
            h = np.radians(10.0)
        xy.append(xy[-1] + 0.25 * np.array([np.cos(h), np.sin(h)]))
    xy = np.array(xy)
    obj = lambda p: tuple(np.zeros((0, 2)) if p is None else np.array([p], float)  # noqa: E731
                          for _ in range(n))
    return WalkwayTrial(subject="1", trial=1, task=4, condition="both", file=Path("x"),
                        lines=np.arange(n), xy=xy, heading=np.zeros(n), targets=obj(target),
                        obstacles=obj(obstacle), waypoints=np.array([[0.0, 0.0], [10.0, 0.0]]),
                        reversed=False)


PARAMS = {"w_target": 5.0, "gamma_target": 0.5, "w_obstacle": 5.0, "gamma_obstacle": 0.5}


def test_a_target_to_the_left_is_scored_toward_it_and_its_term_pulls_the_walker_there():
    model = get_model("walkway-walker")
    rows = steer.step_rows(model, PARAMS, _trial(target=(3.0, 0.8), turn_at=5))
    assert rows and {r["kind"] for r in rows} == {"target"}
    # the person turns 10 degrees left (toward the target, positive) once, else straight on
    person = sorted(round(r["person_deg"]) for r in rows)
    assert person.count(10) == 1 and set(person) <= {0, 10}
    for r in rows:
        assert 0.2 <= r["distance_m"] < 3.0
        assert r["walker_deg"] > r["without_deg"]  # the target's term turns it toward it
    off = steer.step_rows(model, {**PARAMS, "w_target": 0.0}, _trial(target=(3.0, 0.8)))
    assert all(r["walker_deg"] == pytest.approx(r["without_deg"]) for r in off)


def test_obstacles_count_only_on_a_collision_course_and_turning_away_is_positive():
    model = get_model("walkway-walker")
    ahead = steer.step_rows(model, PARAMS, _trial(obstacle=(2.6, 0.1)))
    assert ahead and {r["kind"] for r in ahead} == {"obstacle"}
    for r in ahead:
        assert r["distance_m"] < steer.OBSTACLE_MAX_M
        assert r["walker_deg"] > r["without_deg"]  # its term turns the walker away
    aside = steer.step_rows(model, PARAMS, _trial(obstacle=(2.0, 1.0)))  # passes 1 m beside
    assert [r for r in aside if r["distance_m"] > 1.2] == []


def test_an_attending_walker_is_not_scored_and_bins_are_summarised():
    assert steer.step_rows(get_model("walkway-walker-attend"), PARAMS,
                           _trial(target=(3.0, 0.8))) == []
    table = pd.DataFrame([
        {"condition": "targ", "kind": "target", "distance_m": d, "person_deg": p,
         "walker_deg": 1.0, "without_deg": 0.0}
        for d, p in ((0.3, 2.0), (0.5, 4.0), (2.0, 6.0))])
    s = steer.summarise(table, ["targ"])
    first, last = s["targ"]["target"][0], s["targ"]["target"][-1]
    assert first["n"] == 2 and first["person_deg"] == pytest.approx(3.0)
    assert first["person_se_deg"] == pytest.approx(np.std([2.0, 4.0], ddof=1) / np.sqrt(2))
    assert last["n"] == 1 and last["bin_m"] == [1.8, 3.0]
    assert s["targ"]["obstacle"][0]["n"] == 0
    assert any("| targ | target | 0.2-0.7 | 2 | 3.0 ± 1.0 |" in x for x in steer.report(s))


def test_report_reads_a_single_step_bin_back_from_json():
    # JSON has no NaN: the run writes None for a bin's standard error of one step
    s = {"targ": {"target": [{"bin_m": [0.2, 0.7], "n": 1, "person_deg": 20.0,
                              "person_se_deg": None, "walker_deg": 5.0, "without_deg": 1.0}]}}
    assert "| targ | target | 0.2-0.7 | 1 | 20.0 | 5.0 | 1.0 |" in steer.report(s)
