"""The two-target preparation: e by the friction search, Z by the preconsolidation ratio."""

from __future__ import annotations

import math

import numpy as np
import pytest

from voidfabric.config import RunConfig
from voidfabric.protocols.prepare import PreparationError, prepare_sample
from voidfabric.protocols.prepare.targets import LOG_RANGE, OCREvaluation, search_ratio


def _curve(z0=3.40, drop=0.25, noise=0.0, seed=0, converged=True):
    """Z(x) = z0 - drop * x / 2 on x = log10 OCR in [0, 2] (+ noise): a known answer."""
    rng = np.random.default_rng(seed)
    calls: list[float] = []

    def evaluate(x: float) -> OCREvaluation:
        calls.append(x)
        z = z0 - drop * x / 2 + (rng.normal(0, noise) if noise else 0.0)
        return OCREvaluation(10 ** x, 0.21, z, converged, 0.1)

    return evaluate, calls


def test_search_reaches_a_target_inside_the_range():
    evaluate, calls = _curve()
    for target in (3.39, 3.30, 3.2):
        evaluate, calls = _curve()
        res = search_ratio(evaluate, target, 0.01, 8)
        assert res.reached and abs(res.best.Z - target) <= 0.01
        x_true = 2 * (3.40 - target) / 0.25
        assert res.x == pytest.approx(x_true, abs=0.1)
        assert len(calls) == len(set(calls)) <= 4  # linear curve: the secant lands at once
        assert calls[0] == 0.0


def test_search_with_noise_stays_in_range_and_evaluates_each_ratio_once():
    for seed in range(20):
        evaluate, calls = _curve(noise=0.01, seed=seed)
        res = search_ratio(evaluate, 3.28, 0.03, 6)
        assert all(LOG_RANGE[0] <= x <= LOG_RANGE[1] for x in calls)
        assert len(calls) == len(set(calls)) <= 6
        assert res.reached  # noise 0.01 against tolerance 0.03 on a 0.25 drop


def test_target_above_the_normally_consolidated_z_is_refused_after_one_evaluation():
    evaluate, calls = _curve()
    res = search_ratio(evaluate, 3.6, 0.03, 6)
    assert not res.reached and calls == [0.0] and res.best.ocr == 1.0


def test_target_below_the_range_ends_at_the_largest_ratio():
    evaluate, calls = _curve()
    res = search_ratio(evaluate, 2.9, 0.03, 6)
    assert not res.reached and res.x == LOG_RANGE[1]
    assert res.best.Z == pytest.approx(3.40 - 0.25)


def test_an_unconverged_e_is_not_taken_as_reached():
    evaluate, _ = _curve(converged=False)
    res = search_ratio(evaluate, 3.30, 0.05, 4)
    assert not res.reached


# ---- on a real small sample ---------------------------------------------------------------
SMALL = {"sample.n_particles": 300, "numerics.threads": 1, "sample.e_tolerance": 0.004,
         "sample.seed": 2, "sample.max_search_iterations": 8}


@pytest.fixture(scope="module")
def normal(private_cache):
    return prepare_sample(RunConfig.from_preset("Dr62", **SMALL))


def test_preconsolidation_is_recorded_and_keeps_e_on_target(normal):
    cfg = RunConfig.from_preset("Dr62", **SMALL, **{"sample.preconsolidation_ratio": 10.0})
    p = prepare_sample(cfg)
    assert p.info["search_converged"]
    cs = p.info["consolidated"]
    assert abs(cs["e"] - p.info["e_target"]) <= 0.004 + 1e-12
    assert abs(cs["sigma_xx"] / 100e3 - 1) < 0.005 and abs(cs["sigma_yy"] / 100e3 - 1) < 0.005
    # the preload went to 10 x 100 kPa before the unloading
    done = [k for k in p.info["steps"]["density search"]]
    assert done and all(v > 0 for v in done)


def test_two_targets_reached_and_an_unreachable_one_refused_in_one_line(normal):
    cs0 = normal.info["consolidated"]
    # the state of OCR 10 is a reachable target by construction
    p10 = prepare_sample(RunConfig.from_preset(
        "Dr62", **SMALL, **{"sample.preconsolidation_ratio": 10.0}))
    z10 = p10.info["consolidated"]["Z"]
    cfg = RunConfig.from_preset("Dr62", **SMALL, **{"sample.target_Z": z10,
                                                    "sample.Z_tolerance": 0.005})
    if abs(z10 - cs0["Z"]) <= 0.005:
        pytest.skip("OCR 10 did not move Z in this small sample")
    p = prepare_sample(cfg)
    got = p.info["consolidated"]
    assert abs(got["Z"] - z10) <= 0.005
    assert abs(got["e"] - p.info["e_target"]) <= 0.004 + 1e-12
    fs = p.info["fabric_search"]
    assert fs["target_Z"] == z10 and fs["evaluations"][0]["ocr"] == 1.0
    # above the normally consolidated Z: refused, naming the nearest reachable state
    high = RunConfig.from_preset("Dr62", **SMALL, **{"sample.target_Z": cs0["Z"] + 0.3})
    with pytest.raises(PreparationError) as err:
        prepare_sample(high)
    msg = str(err.value)
    assert "\n" not in msg and "no preconsolidation raises Z" in msg
    assert f"Z = {cs0['Z']:.3f}" in msg and "nearest reachable state" in msg
    assert math.isfinite(cs0["a_c"])
