"""The size study's summary: known answers for the between-sample spread it reports."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "size_study.py"
_spec = importlib.util.spec_from_file_location("size_study", _PATH)
size_study = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(size_study)


def test_arithmetic_summary_matches_the_textbook_interval():
    x = [1.0, 2.0, 3.0, 4.0, 5.0]  # mean 3, sd sqrt(2.5)
    r = size_study.summarise(x, geometric=False, target=0.10)
    assert r["n"] == 5 and r["mean"] == pytest.approx(3.0)
    assert r["cv"] == pytest.approx(math.sqrt(2.5) / 3.0)
    # t(0.975, 4) = 2.776445
    assert r["half_width"] == pytest.approx(2.776445 * math.sqrt(2.5) / math.sqrt(5) / 3.0,
                                            rel=1e-6)
    assert r["n_for_target"] == math.ceil((1.96 * math.sqrt(2.5) / 3.0 / 0.10) ** 2)


def test_geometric_summary_is_the_arithmetic_one_of_the_logarithms():
    x = [10.0, 20.0, 40.0, 80.0]
    r = size_study.summarise(x, geometric=True, target=0.25)
    logs = [math.log(v) for v in x]
    m = sum(logs) / 4
    s = math.sqrt(sum((v - m) ** 2 for v in logs) / 3)
    assert r["mean"] == pytest.approx(math.sqrt(20.0 * 40.0))  # exp(mean ln x)
    assert r["cv"] == pytest.approx(math.exp(s) - 1)
    # scaling every value scales the mean, and leaves the spread alone
    r2 = size_study.summarise([3 * v for v in x], geometric=True, target=0.25)
    assert r2["mean"] == pytest.approx(3 * r["mean"])
    assert r2["cv"] == pytest.approx(r["cv"]) and r2["half_width"] == pytest.approx(
        r["half_width"])


def test_one_sample_has_no_spread_and_missing_values_are_left_out():
    r = size_study.summarise([None, 7.0], geometric=False, target=0.1)
    assert r["n"] == 1 and r["mean"] == 7.0 and math.isnan(r["cv"])
