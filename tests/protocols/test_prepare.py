"""Preparation: the cloud, the consolidation servo, e_max / e_min, the density search, caching."""

from __future__ import annotations

import numpy as np
import pytest

from voidfabric.protocols import _engine as eng
from voidfabric.protocols.cloud import make_cloud
from voidfabric.protocols.prepare import (
    _fresh,
    cache_dir,
    consolidate,
    prepare_sample,
    void_ratio_limits,
)


def test_cloud_is_seeded_nonoverlapping_and_square():
    a = make_cloud(200, 0.15e-3, 0.45e-3, 0.4, seed=5)
    b = make_cloud(200, 0.15e-3, 0.45e-3, 0.4, seed=5)
    c = make_cloud(200, 0.15e-3, 0.45e-3, 0.4, seed=6)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert not np.array_equal(a.positions, c.positions)
    assert a.cell[0, 0] == a.cell[1, 1] and a.cell[0, 1] == 0 == a.cell[1, 0]
    assert a.radii.min() >= 0.15e-3 and a.radii.max() <= 0.45e-3
    assert 1.0 / (1.0 + a.void_ratio) == pytest.approx(0.4)
    side = a.cell[0, 0]
    d = a.positions[:, None, :] - a.positions[None, :, :]
    d -= side * np.round(d / side)
    dist = np.hypot(d[..., 0], d[..., 1])
    np.fill_diagonal(dist, np.inf)
    assert np.all(dist >= a.radii[:, None] + a.radii[None, :])


def test_servo_reaches_target_stress(tiny_cfg):
    s = tiny_cfg.sample
    cloud = make_cloud(s.n_particles, s.r_min, s.r_max, s.cloud_fraction, s.seed)
    sim = _fresh(tiny_cfg, cloud, 0.3, s.prep_local_damping)
    info = consolidate(sim, tiny_cfg)
    p0 = tiny_cfg.consolidation_stress
    m = eng.measure(sim)
    assert abs(m.sxx / p0 - 1) < s.stress_tolerance
    assert abs(m.syy / p0 - 1) < s.stress_tolerance
    assert m.unbalanced < s.unbalanced_tolerance
    assert np.all(sim.L == 0)
    assert info["void_ratio"] == pytest.approx(sim.to_snapshot().void_ratio)


def test_limits_and_density_search(tiny_cfg, tiny_prepared, private_cache):
    info = tiny_prepared.info
    assert info["e_max"] > info["e_min"] > 0
    e_t = info["e_max"] - tiny_cfg.sample.target_dr * (info["e_max"] - info["e_min"])
    assert info["e_target"] == pytest.approx(e_t)
    assert info["search_converged"]
    assert abs(info["e_prepared"] - e_t) <= tiny_cfg.sample.e_tolerance
    assert tiny_cfg.sample.emin_friction <= info["prep_friction"] <= tiny_cfg.sample.emax_friction
    # shearing friction restored, re-equilibrated at p0
    eq = info["equilibrium"]
    p0 = tiny_cfg.consolidation_stress
    assert abs(eq["sigma_xx"] / p0 - 1) < tiny_cfg.sample.stress_tolerance
    assert abs(eq["sigma_yy"] / p0 - 1) < tiny_cfg.sample.stress_tolerance
    assert eq["unbalanced_force"] < tiny_cfg.sample.unbalanced_tolerance
    sim = tiny_prepared.simulation()
    assert sim.friction == tiny_cfg.material.friction
    assert sim.material.local_damping == tiny_cfg.material.local_damping
    # cached, and reused bit for bit
    assert str(cache_dir()) == str(private_cache)
    limits = void_ratio_limits(tiny_cfg)
    assert limits["cached"] and limits["e_max"] == info["e_max"]
    again = prepare_sample(tiny_cfg)
    assert again.info["cached"]
    for k, v in tiny_prepared.state.items():
        if isinstance(v, np.ndarray):
            np.testing.assert_array_equal(v, again.state[k])
