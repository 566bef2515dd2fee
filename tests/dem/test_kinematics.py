"""Periodic-cell kinematics: mean-field flow, contacts across the boundary, lattice stress."""

from __future__ import annotations

import math

import numpy as np

from voidfabric.dem import Material, Simulation
from voidfabric.snapshot import Snapshot

MAT = Material()


def test_gas_under_L_keeps_zero_fluctuation_and_H_follows_LH():
    rng = np.random.default_rng(3)
    side = 0.01
    n = 30
    pos = rng.random((n, 2)) * side
    rad = np.full(n, 1e-5)  # far apart: no contact
    snap = Snapshot(np.eye(2) * side, pos, rad)
    sim = Simulation(snap, MAT, dt=1.5e-8, threads=1)  # below the critical step of 10 um disks
    rate = 50.0
    sim.L = [[0.0, rate], [0.0, 0.0]]
    h0 = sim.H
    s0 = np.linalg.solve(sim.H, sim.positions.T).T
    sim.run(20_000)
    assert np.all(sim.velocities == 0.0) and np.all(sim.angular_velocities == 0.0)
    t = sim.time
    assert math.isclose(sim.H[0, 1], h0[0, 1] + rate * t * h0[1, 1], rel_tol=1e-12)
    assert sim.H[0, 0] == h0[0, 0] and sim.H[1, 1] == h0[1, 1] and sim.H[1, 0] == 0.0
    s1 = np.linalg.solve(sim.H, sim.positions.T).T
    ds = s1 - s0
    ds -= np.round(ds)
    assert np.abs(ds).max() < 1e-9  # particles ride the mean field exactly
    # a general velocity gradient: H follows expm(L t) H0 (first-order steps)
    sim.L = [[-3.0, 10.0], [4.0, 2.0]]
    h1 = sim.H
    sim.run(10_000)
    lt = sim.L * (10_000 * sim.dt)
    expm = np.eye(2) + lt + lt @ lt / 2 + lt @ lt @ lt / 6
    assert np.allclose(sim.H, expm @ h1, rtol=1e-6)
    assert np.all(sim.velocities == 0.0)


def test_contact_across_boundary_in_sheared_cell_equals_interior_pair():
    r1, r2 = 0.3e-3, 0.2e-3
    side = 0.004
    h = np.array([[side, 0.37 * side], [0.0, side]])
    rate = 200.0
    # interior pair
    xi = np.array([0.0015, 0.002])
    d = np.array([np.cos(0.7), np.sin(0.7)]) * (r1 + r2 - 2e-7)
    xj = xi + d
    vel = np.array([[1e-3, -2e-3], [-4e-3, 1e-3]])
    omega = np.array([3.0, -5.0])

    def forces(x_j_stored):
        snap = Snapshot(h, np.array([xi, x_j_stored]), [r1, r2], velocities=vel,
                        angular_velocities=omega, wrap=False)
        sim = Simulation(snap, MAT, dt=2e-9, threads=1)
        sim.L = [[0.0, rate], [0.0, 0.0]]
        sim.run(200)
        pairs, _, f, ov = sim.contacts()
        assert len(pairs) == 1
        sign = 1.0 if pairs[0][0] == 0 else -1.0
        return sign * f[0], sim.net_forces(), sim.angular_velocities, ov[0]

    f_in, net_in, w_in, ov_in = forces(xj)
    # the same pair with j stored one lattice vector away (diagonal image): the contact now
    # goes across the boundary and j's image carries the mean-field velocity L H n
    n = np.array([1, -1])
    f_b, net_b, w_b, ov_b = forces(xj - h @ n)
    assert np.allclose(f_b, f_in, rtol=1e-9, atol=0)
    assert np.allclose(net_b, net_in, rtol=1e-9)
    assert np.allclose(w_b, w_in, rtol=1e-9)
    assert math.isclose(ov_b, ov_in, rel_tol=1e-9)
    assert abs(f_in[1]) > 0  # tangential force present


def test_square_lattice_stress_by_hand():
    r = 0.3e-3
    delta = 1e-6
    a = 2 * r - delta
    k = 6
    g = (np.arange(k) + 0.5) * a
    pos = np.array([[x, y] for x in g for y in g])
    snap = Snapshot(np.eye(2) * k * a, pos, np.full(k * k, r))
    t = 1e-3
    sim = Simulation(snap, MAT, thickness=t, dt=1e-9, threads=1)
    m = sim.measure()
    f = 4.0 / 3.0 * MAT.e_star * math.sqrt(r / 2) * delta**1.5
    # per cell of area a^2: one x-contact with f l_x = f a; sigma_xx = f a / (a^2 t)
    expect = f / (a * t)
    assert m.n_contacts == 2 * k * k
    assert math.isclose(m.Z, 4.0)
    assert math.isclose(m.stress[0, 0], expect, rel_tol=1e-12)
    assert math.isclose(m.stress[1, 1], expect, rel_tol=1e-12)
    assert abs(m.stress[0, 1]) < 1e-9 * expect
    assert math.isclose(m.elastic_energy, 2 * k * k * 8.0 / 15.0 * MAT.e_star
                        * math.sqrt(r / 2) * delta**2.5, rel_tol=1e-12)
    assert m.unbalanced_force < 1e-9
    # a default thickness of one mean diameter
    assert math.isclose(Simulation(snap, MAT, dt=1e-9).thickness, 2 * r)
