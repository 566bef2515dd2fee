"""measure(rattlers=False): every quantity the same as the full measurement but the two
rattler-free ones; the kinetic stress against a plain loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from voidfabric.dem import Material, Simulation

from .conftest import load_dense200


def test_light_measurement_equals_the_full_one_but_the_rattler_free_coordination():
    sim = Simulation(load_dense200(), Material(friction=0.5), dt=2e-8, skin=2e-5, threads=1)
    sim.L = [[0.0, 300.0], [0.0, 0.0]]
    sim.run(2000)
    full = sim.measure(5.0)
    light = sim.measure(5.0, rattlers=False)
    assert math.isnan(light.Z_no_rattlers) and light.n_rattlers == -1
    assert full.n_rattlers >= 0 and full.Z_no_rattlers >= full.Z
    for name, v in full.__dict__.items():
        if name in ("Z_no_rattlers", "n_rattlers", "extra"):
            continue
        w = getattr(light, name)
        assert np.array_equal(np.asarray(v), np.asarray(w)), name
    # completed afterwards (the counts of the light measurement reused), or from a fresh
    # count: every field equal to the full measurement's
    # (a simulation restored from the state has taken no measurement of it: a fresh count)
    restored = Simulation.from_state(sim.get_state(), threads=1)
    for done in (sim.with_rattlers(light), restored.with_rattlers(light)):
        for name, v in full.__dict__.items():
            if name != "extra":
                assert np.array_equal(np.asarray(v), np.asarray(getattr(done, name))), name
    assert sim.with_rattlers(full) is full
    # the kinetic stress sum m u (x) u / V of the fluctuating velocities, written as a loop
    # (masses and moments of inertia of spheres, docs/explanation/method.md)
    u, w, r = sim.velocities, sim.angular_velocities, sim.radii
    m = 4.0 / 3.0 * math.pi * r**3 * sim.material.density
    sk = np.zeros((2, 2))
    for p in range(sim.n):
        sk += m[p] * np.outer(u[p], u[p])
    sk /= sim.volume
    sk[0, 1] = -sk[0, 1]  # the reported sign convention of the off-diagonal
    sk[1, 0] = -sk[1, 0]
    assert np.allclose(full.kinetic_stress, sk, rtol=1e-12, atol=0.0)
    assert np.isclose(full.kinetic_energy, 0.5 * np.sum(m * np.sum(u**2, axis=1))
                      + 0.5 * np.sum(0.4 * m * r**2 * w**2), rtol=1e-12)


def test_with_rattlers_refuses_a_measurement_of_another_step():
    sim = Simulation(load_dense200(), Material(friction=0.5), dt=2e-8, skin=2e-5, threads=1)
    light = sim.measure(rattlers=False)
    sim.run(10)
    with pytest.raises(ValueError, match="step 0"):
        sim.with_rattlers(light)
