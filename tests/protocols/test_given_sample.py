"""``run_test(..., prepared=...)``: shearing a given prepared sample instead of preparing one.

The same sample given back gives the run that prepares it, bit for bit; given with another
timestep factor, it is sheared at that factor from the first step; a sample that does not fit
the configuration is refused in one line."""

from __future__ import annotations

import json

import numpy as np
import pytest
import tinycase

from voidfabric.errors import ConfigError
from voidfabric.protocols.prepare import Prepared
from voidfabric.protocols.runner import run_test


def test_given_sample_is_the_run_that_prepares_it(tiny_cfg, tiny_prepared, tmp_path):
    ref = run_test(tiny_cfg, tmp_path / "ref")
    given = run_test(tiny_cfg, tmp_path / "given", prepared=tiny_prepared)
    assert given.status["state"] == "finished"
    tinycase.same_run(ref, given)
    info = json.loads((tmp_path / "given" / "preparation.json").read_text())
    assert info["given"] is True
    assert info["e_final"] == tiny_prepared.info["e_final"]


def _start_dt(folder) -> float:
    return json.loads((folder / "preparation.json").read_text())["shear_dt_start"]


def test_given_sample_is_sheared_at_the_configured_factor(tiny_cfg, tiny_prepared, tmp_path):
    assert tiny_prepared.state["dt_safety"] == tiny_cfg.numerics.dt_safety
    factor = 0.5 * tiny_cfg.numerics.dt_safety
    one = {"test.max_cycles": 1}
    ref = run_test(tiny_cfg.with_overrides(**one), tmp_path / "ref")
    cfg = tiny_cfg.with_overrides(**{"numerics.dt_safety": factor, **one})
    run = run_test(cfg, tmp_path / "slow", prepared=tiny_prepared)
    # both runs re-estimate the timestep from the prepared state as it is, with the shear's
    # floor (numerics.dt_floor_overlap; the prepared state has the preparation's): the given
    # one at half the factor, so exactly half the estimate at the old factor
    floor = tiny_cfg.numerics.dt_floor_overlap
    at_old = tiny_prepared.simulation().use_auto_dt(tiny_cfg.numerics.dt_safety, floor)
    assert _start_dt(tmp_path / "ref") == at_old
    np.testing.assert_allclose(_start_dt(tmp_path / "slow") / at_old, 0.5, rtol=1e-12)
    # and the run went at about that timestep (rebuilds follow the contact stiffness)
    for r, folder in ((ref, tmp_path / "ref"), (run, tmp_path / "slow")):
        s = r.series
        mean_dt = (s["t"].iloc[-1] - s["t"].iloc[0]) / (s["step"].iloc[-1] - s["step"].iloc[0])
        np.testing.assert_allclose(mean_dt, _start_dt(folder), rtol=0.3)
    # the given state itself is left as it was
    assert tiny_prepared.state["dt_safety"] == tiny_cfg.numerics.dt_safety


def test_a_sample_that_does_not_fit_is_refused(tiny_cfg, tiny_prepared, tmp_path):
    other = tiny_cfg.with_overrides(**{"sample.n_particles": 41})
    with pytest.raises(ConfigError, match="40 particles.*n_particles = 41"):
        run_test(other, tmp_path / "a", prepared=tiny_prepared)
    with pytest.raises(ConfigError, match="Prepared sample, got dict"):
        run_test(tiny_cfg, tmp_path / "b", prepared=dict(tiny_prepared.state))
    with pytest.raises(ConfigError, match="give no config, overrides or prepared"):
        run_test(out=tmp_path / "c", resume=True,
                 prepared=Prepared(tiny_prepared.state, tiny_prepared.info))
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_the_shear_takes_the_configured_timestep_floor_and_the_sample_keeps_its_own(
        tiny_cfg, tiny_prepared, tmp_path):
    """``numerics.dt_floor_overlap`` reaches the shear's engine (and its checkpoint, so a
    resume keeps it); the prepared state and the cache keys do not depend on it."""
    from voidfabric.io.datafile import read_data
    from voidfabric.store import CHECKPOINT_FILE, CHECKPOINT_VERSION

    assert tiny_prepared.state["dt_floor_overlap"] == 1e-3
    assert tiny_cfg.numerics.dt_floor_overlap == 1e-4  # the shear's default
    cfg = tiny_cfg.with_overrides(**{"numerics.dt_floor_overlap": 2e-5,
                                     "test.max_cycles": 1})
    assert cfg.prepared_key() == tiny_cfg.prepared_key()
    assert cfg.sample_key() == tiny_cfg.sample_key()
    run_test(cfg, tmp_path / "low", prepared=tiny_prepared)
    engine = read_data(tmp_path / "low" / CHECKPOINT_FILE, kind="checkpoint",
                       versions=CHECKPOINT_VERSION)["engine"]
    assert engine["dt_floor_overlap"] == 2e-5 and engine["dt_safety"] == 0.6
    assert tiny_prepared.state["dt_floor_overlap"] == 1e-3  # left as it was
