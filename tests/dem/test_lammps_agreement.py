"""Stress after the same constant-volume shear agrees with LAMMPS (optional: needs lammps)."""

from __future__ import annotations

import numpy as np
import pytest

from voidfabric.dem import Material, Simulation
from voidfabric.dem.compare_lammps import lammps_module, run_lammps_shear
from voidfabric.snapshot import Snapshot

from .conftest import load_dense200

pytestmark = pytest.mark.optional


@pytest.fixture(scope="module")
def lammps():
    mod = lammps_module()
    if mod is None:
        pytest.skip("lammps is not installed (optional extra)")
    return mod


def test_stress_agrees_with_lammps_within_one_percent(lammps):
    base = load_dense200()
    snap = Snapshot(base.cell, base.positions, base.radii)  # no springs, at rest
    mat = Material(friction=0.5)
    rate, dt, steps = 100.0, 1.46e-8, 3000  # shear strain 4.4e-3
    sim = Simulation(snap, mat, dt=dt)
    sim.L = [[0.0, rate], [0.0, 0.0]]
    sim.run(steps)
    ours = sim.measure().stress
    ref = np.asarray(run_lammps_shear(snap, mat, rate=rate, dt=dt, steps=steps)["stress"])
    p = 0.5 * (ref[0, 0] + ref[1, 1])
    # LAMMPS's virial P_xy = sum r_x f_y / A is the engine's S_yx component: stress[1, 0]
    assert abs(ours[0, 0] - ref[0, 0]) < 0.01 * ref[0, 0]
    assert abs(ours[1, 1] - ref[1, 1]) < 0.01 * ref[1, 1]
    assert abs(ours[1, 0] - ref[1, 0]) < 0.01 * abs(ref[1, 0])
    assert abs(ours[1, 0]) > 0.1 * p  # a real shear stress was built up
