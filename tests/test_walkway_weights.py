"""analyses.walkway_weights: the comparisons of the instructed weights, on a hand-made table."""

from analyses.walkway_weights import compare, report


def _table():
    def w(t, o):
        return {"w_target": t, "w_obstacle": o}
    return {
        "1": {"none": w(0, 0), "obst": w(1, 5), "targ": w(4, 1), "both": w(3, 6)},  # rises
        "2": {"none": w(1, 2), "obst": w(5, 1), "targ": w(6, 3), "both": w(4, 4)},
    }


def test_strict_and_mean_readings():
    res = compare(_table())
    t = res["w_target"]
    assert t["walkers"]["1"]["rises"] and not t["walkers"]["2"]["rises"]  # 4 < 5 in both > obst
    assert t["walkers"]["2"]["mean_rises"]  # (6 + 4) / 2 > (1 + 5) / 2
    assert t["share_rising"] == 0.5 and t["share_mean_rising"] == 1.0
    assert t["share_per_comparison"] == {"targ>none": 1.0, "both>obst": 0.5}
    assert not t["goal_met"] and t["goal_met_mean_reading"]
    o = res["w_obstacle"]
    assert not o["walkers"]["2"]["rises"]  # obst 1 < none 2
    assert o["walkers"]["1"]["rises"]


def test_report_names_every_walker():
    summary = {"command": "x", "data": "d", "gamma": 0.5, "n_walkers": 2, "seconds": 1.0,
               "comparison": compare(_table())}
    text = report(summary)
    assert "| 1 |" in text and "| 2 |" in text and "not met" in text


def test_report_shows_both_readings_and_marks_weights_at_a_bound():
    table = _table()
    summary = {"command": "x", "data": "d", "gamma": 0.5, "n_walkers": 2, "seconds": 1.0,
               "comparison": compare(table), "bound": {"1": {"targ": ["w_target", "lapse"]}},
               "own": {"discounts": {"1": {"gamma_target": 0.9, "gamma_obstacle": 0.2},
                                     "2": {"gamma_target": 0.5, "gamma_obstacle": 0.5}},
                       "weights": table, "comparison": compare(table), "bound": {}}}
    text = report(summary)
    fixed, own = text.split("## Discounts held at each walker's own")
    assert "## Discounts held at 0.5 per m" in fixed
    assert "| 1 | 0 | 1 | 4* | 3 |" in fixed  # w_target at its bound in targ
    assert "(1 of the weights above)" in fixed
    assert "| 1 | 0.9 | 0.2 |" in own and "4*" not in own and "(0 of the weights above)" in own
