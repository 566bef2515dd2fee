"""Hertz normal force, Mindlin tangential spring and Coulomb sliding on two disks."""

from __future__ import annotations

import math

import numpy as np

from voidfabric.dem import Material, Simulation
from voidfabric.snapshot import Snapshot

MAT = Material(young=70e9, poisson=0.3, density=2650.0, friction=0.5)


def _pair(r1, r2, gap, v=0.0, mat=MAT, side=0.02, dt=2e-9, vel=None):
    """Two disks on a horizontal line; j approaches i with speed v (m/s), or the two move
    with the velocities ``vel`` (2, 2) (m/s)."""
    x = np.array([[0.5 * side, 0.5 * side], [0.5 * side + r1 + r2 + gap, 0.5 * side]])
    if vel is None:
        vel = np.array([[0.0, 0.0], [-v, 0.0]])
    snap = Snapshot(np.eye(2) * side, x, [r1, r2], velocities=vel)
    return Simulation(snap, mat, dt=dt, threads=1)


def _hertz(mat, r1, r2, delta):
    rs = r1 * r2 / (r1 + r2)
    return 4.0 / 3.0 * mat.e_star * math.sqrt(rs) * delta**1.5


def test_head_on_collision_force_is_hertz_and_energy_conserved():
    r1, r2 = 0.3e-3, 0.2e-3
    mat = MAT.replace(friction=0.0)
    sim = _pair(r1, r2, gap=1e-7, v=0.5, mat=mat)
    e0 = sim.measure().kinetic_energy
    seen = 0
    for _ in range(4000):
        sim.run(1)
        pairs, _, forces, overlaps = sim.contacts()
        if len(pairs):
            seen += 1
            f = np.hypot(*forces[0])
            assert math.isclose(f, _hertz(mat, r1, r2, overlaps[0]), rel_tol=1e-12)
            # force on particle 0 (left) from 1 points to -x
            assert forces[0][0] < 0 and abs(forces[0][1]) < 1e-12 * f
    assert seen > 50  # the collision was resolved over many steps
    m = sim.measure()
    assert m.n_contacts == 0
    assert math.isclose(m.kinetic_energy, e0, rel_tol=1e-6)
    assert m.dissipated_friction == 0.0 and m.dissipated_damping == 0.0
    # momentum: the two velocities exchange as for an elastic collision of unequal masses
    u = sim.velocities
    m1, m2 = r1**3, r2**3
    v2_after = -0.5 * (m2 - m1) / (m1 + m2)
    assert math.isclose(u[1, 0], v2_after, rel_tol=1e-6)


def test_energy_conserved_during_contact_without_damping():
    r = 0.3e-3
    sim = _pair(r, r, gap=1e-8, v=0.2, mat=MAT.replace(friction=0.0), dt=1e-9)
    e0 = sim.measure().kinetic_energy
    worst = 0.0
    for _ in range(300):
        sim.run(5)
        m = sim.measure()
        worst = max(worst, abs(m.kinetic_energy + m.elastic_energy - e0) / e0)
    assert worst < 1e-3  # leapfrog: KE at half steps; bounded, O(dt^2) error


def _spring(sim):
    """Tangential force on particle 1 from particle 0 along t = z x n (n from 0 to 1), from
    the one contact's force and the positions."""
    (a, b), shift, force_on_a, _ = (c[0] for c in sim.contacts())
    x = sim.positions
    branch = x[b] + sim.H_reduced @ shift - x[a]  # from a to b
    if a == 1:  # the contact is listed from particle 1: force on 1 from 0 as given
        f_on_1, n = force_on_a, -branch
    else:
        f_on_1, n = -force_on_a, branch
    n = n / np.hypot(*n)
    return float(f_on_1 @ np.array([-n[1], n[0]]))


def test_mindlin_stiffness_then_coulomb_sliding():
    r1, r2 = 0.3e-3, 0.25e-3
    mat = MAT.replace(density=1e12, friction=0.4)  # heavy disks: kinematics imposed
    delta = 2e-7
    vt = 1e-3  # j slides along +y relative to i
    u = np.zeros((2, 2))
    u[1, 1] = vt
    sim = _pair(r1, r2, gap=-delta, mat=mat, dt=1e-9, vel=u)
    rs = r1 * r2 / (r1 + r2)
    fn = _hertz(mat, r1, r2, delta)
    kt = 8.0 * mat.g_star * math.sqrt(rs * delta)
    steps_to_slide = mat.friction * fn / (kt * vt * sim.dt)
    for k in range(1, int(steps_to_slide) - 2, 7):
        sim.run(7 if k > 1 else 1)
        ft_on_j = _spring(sim)
        slip = vt * sim.dt * sim.step_count
        # incremental spring with the current stiffness: ft = -kt * slip at constant overlap
        assert math.isclose(ft_on_j, -kt * slip, rel_tol=1e-4)
    sim.run(int(steps_to_slide))
    pairs, _, forces, ov = sim.contacts()
    ft_on_j = _spring(sim)
    fn_now = _hertz(mat, r1, r2, ov[0])
    assert math.isclose(abs(ft_on_j), mat.friction * fn_now, rel_tol=1e-12)
    # the total force is Hertz along the normal plus the capped spring along the tangent
    assert math.isclose(np.hypot(*forces[0]), math.hypot(fn_now, ft_on_j), rel_tol=1e-12)
    assert ft_on_j < 0
    assert sim.measure().dissipated_friction > 0.0


def test_tangential_spring_deleted_when_contact_opens():
    r = 0.3e-3
    mat = MAT.replace(density=1e12)
    u = np.zeros((2, 2))
    u[1] = [0.5, 1e-3]  # slides and separates
    sim = _pair(r, r, gap=-1e-7, mat=mat, dt=1e-9, vel=u)
    sim.run(50)
    assert _spring(sim) != 0
    sim.run(300)
    assert sim.measure().n_contacts == 0
    assert np.all(sim._spring == 0)
