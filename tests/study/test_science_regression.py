"""The science-regression table: the comparison (fast) and the real cases (slow)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from voidfabric.analysis.study import log_t_interval, t_interval
from voidfabric.testing import regression as R

TABLE = Path(__file__).resolve().parents[1] / "data" / "science_regression.json"


def _iv(mean, lo, hi):
    return {"mean": mean, "lo": lo, "hi": hi, "n": 3}


def _sample(values, q="E_0"):
    """A seed sample's table entry, as the study's case table makes it."""
    iv = (log_t_interval if q in R.LOG_SCALE else t_interval)(values)
    return {"mean": iv.mean, "lo": iv.lo, "hi": iv.hi, "n": iv.n}


def test_compare_flags_exactly_what_moved():
    stored = {"Dr46:0.18": {"N_L": _sample([5.0, 8.0, 12.0], "N_L"),
                            "E_0": _sample([0.119, 0.121, 0.122])},
              "Dr74:0.35": {"k": _iv(0.02, math.nan, math.nan)}}
    same = {"Dr46:0.18": {"N_L": _sample([4.0, 9.0, 11.0], "N_L"),
                          "E_0": _sample([0.120, 0.1215, 0.1205])},
            "Dr74:0.35": {"k": _iv(0.02, math.nan, math.nan)}}
    assert R.compare(same, stored) == []
    moved = {"Dr46:0.18": {"N_L": _sample([0.2, 0.3, 0.25], "N_L"),
                           "E_0": _sample([0.120, 0.1215, 0.1205])},
             "Dr74:0.35": {"k": _iv(0.021, math.nan, math.nan)}}
    dev = R.compare(moved, stored)
    assert {(d.case, d.quantity) for d in dev} == {("Dr46:0.18", "N_L"), ("Dr74:0.35", "k")}
    assert "outside" in str(dev[0]) and "same science" in str(dev[0])
    # a quantity that is no longer measured is a deviation too
    assert [d.quantity for d in R.compare({}, {"Dr46:0.18": {"N_L": _iv(8.0, 5, 12)}})] == ["N_L"]
    # a measurement without a scatter of its own (one seed) is held against the stored interval
    one = {"Dr46:0.18": {"E_0": {"mean": 0.13, "lo": math.nan, "hi": math.nan, "n": 1}}}
    assert [d.quantity for d in R.compare(one, {"Dr46:0.18": stored["Dr46:0.18"]})] == ["N_L",
                                                                                       "E_0"]


def test_same_science_is_flagged_at_the_stated_rate_and_a_real_change_is_caught():
    # tables of the guarded shape (2 cases x 6 quantities, 3 seeds a side) drawn twice from
    # one distribution: the whole table is flagged in at most ALPHA of the draws (Bonferroni
    # is conservative), where "the new mean inside the stored mean's interval" flags most
    rng = np.random.default_rng(11)
    trials, flagged, flagged_naive = 400, 0, 0
    for _ in range(trials):
        tables = []
        for _side in range(2):
            t = {}
            for case in ("a", "b"):
                t[case] = {}
                for q in R.QUANTITIES:
                    x = rng.normal(0.0, 1.0, R.SEEDS)
                    t[case][q] = _sample(np.exp(x) if q in R.LOG_SCALE else x, q)
            tables.append(t)
        flagged += bool(R.compare(tables[1], tables[0]))
        flagged_naive += any(not (iv["lo"] <= tables[1][c][q]["mean"] <= iv["hi"])
                             for c, qs in tables[0].items() for q, iv in qs.items())
    assert flagged / trials <= R.ALPHA + 0.03
    assert flagged_naive / trials > 0.4
    # a shift of ten seed standard deviations in one quantity is caught
    caught = 0
    for _ in range(100):
        base = rng.normal(0.0, 1.0, R.SEEDS)
        new = rng.normal(10.0, 1.0, R.SEEDS)
        caught += bool(R.compare({"a": {"E_0": _sample(new)}}, {"a": {"E_0": _sample(base)}}))
    assert caught >= 80


def test_table_round_trip(tmp_path):
    m = {"Dr46:0.18": {q: _iv(1.0, 0.5, 2.0) for q in R.QUANTITIES}}
    m["Dr46:0.18"]["k"] = _iv(0.02, math.nan, math.nan)
    p = tmp_path / "t.json"
    R.write_table(p, m, "test")
    back = R.read_table(p)
    assert back["Dr46:0.18"]["N_L"] == m["Dr46:0.18"]["N_L"]
    assert math.isnan(back["Dr46:0.18"]["k"]["lo"])
    assert R.compare(m, back) == []


def test_the_stored_table_covers_every_guarded_case_and_quantity():
    stored = R.read_table(TABLE)
    assert set(stored) == {f"{s}:{c:g}" for s, c in R.CASES}
    for case, qs in stored.items():
        assert set(qs) == set(R.QUANTITIES), case
        for q, iv in qs.items():
            assert iv["n"] == R.SEEDS, (case, q)
            assert iv["lo"] <= iv["mean"] <= iv["hi"], (case, q)


@pytest.mark.slow
def test_science_regression_holds(tmp_path):
    if not TABLE.is_file():
        pytest.fail(f"{TABLE}: no stored table yet; store one with "
                    "python benchmarks/science_regression.py --out DIR --rebase")
    measured = R.measure(tmp_path / "regression", workers=2)
    deviations = R.compare(measured, R.read_table(TABLE))
    assert not deviations, "\n".join(str(d) for d in deviations)
