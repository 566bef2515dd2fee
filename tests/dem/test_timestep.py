"""The automatic timestep and its floor; a fixed timestep above the critical estimate is
refused (it would blow up)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from voidfabric.dem import Material, Simulation
from voidfabric.errors import ConfigError, DataError
from voidfabric.snapshot import Snapshot

from .conftest import load_dense200


def test_fixed_dt_above_the_critical_estimate_is_refused_with_one_line():
    snap = load_dense200()
    crit = Simulation(snap, Material(), dt=None).critical_timestep()
    with pytest.raises(ConfigError) as err:
        Simulation(snap, Material(), dt=1.01 * crit)
    msg = str(err.value)
    assert "\n" not in msg and "critical" in msg and f"{crit:.4g}" in msg
    sim = Simulation(snap, Material(), dt=0.99 * crit)  # just below: accepted
    assert sim.dt == 0.99 * crit



def _cloud(n: int = 40) -> Snapshot:
    """Disks far apart (no contact): the critical estimate is the floor alone."""
    rng = np.random.default_rng(3)
    side = 40.0e-3
    g = int(np.ceil(np.sqrt(n)))
    ij = np.array([(a, b) for a in range(g) for b in range(g)][:n], dtype=float)
    pos = (ij + 0.5) * side / g
    radii = rng.uniform(0.15e-3, 0.45e-3, n)
    return Snapshot(np.diag([side, side]), pos, radii)


def test_the_timestep_floor_is_the_hertz_contact_of_the_two_smallest_disks():
    """Without contacts the estimate is 2 / omega of two smallest disks touching at
    ``dt_floor_overlap x r_min``: omega^2 = k_n 2/m + k_t (2/m + 2 a^2 / I), k_n =
    2 E* sqrt(R* delta), k_t = 8 G* sqrt(R* delta) (written out here from the contact law), so
    it scales as overlap^(-1/4)."""
    mat = Material()
    snap = _cloud()
    sim = Simulation(snap, mat, dt=None)
    assert sim.dt_floor_overlap == 1e-3
    r = float(snap.radii.min())
    m = 4.0 / 3.0 * math.pi * r**3 * mat.density
    inertia = 0.4 * m * r * r
    for overlap in (1e-3, 1e-4, 3e-6):
        sim = Simulation(snap, mat, dt=None, dt_floor_overlap=overlap)
        delta = overlap * r
        root = math.sqrt(0.5 * r * delta)  # sqrt(R* delta), R* = r / 2
        a = r - 0.5 * delta
        omega2 = (2 * mat.e_star * root * 2 / m
                  + 8 * mat.g_star * root * (2 / m + 2 * a * a / inertia))
        assert sim.critical_timestep() == pytest.approx(2 / math.sqrt(omega2), rel=1e-12)
        assert sim.dt == pytest.approx(sim.dt_safety * sim.critical_timestep(), rel=1e-12)
    low = Simulation(snap, mat, dt=None, dt_floor_overlap=1e-4).critical_timestep()
    high = Simulation(snap, mat, dt=None, dt_floor_overlap=1e-3).critical_timestep()
    assert low / high == pytest.approx(10**0.25, rel=1e-3)


def test_a_floor_below_the_contacts_does_not_change_a_loaded_packing():
    """In a packing at 100 kPa the contacts set the estimate, not the floor: a lower floor
    gives the same timestep; a floor above the contacts' overlaps lowers it."""
    snap = load_dense200()
    base = Simulation(snap, Material(), dt=None)
    assert Simulation(snap, Material(), dt=None, dt_floor_overlap=1e-5).dt == base.dt
    stiff = Simulation(snap, Material(), dt=None, dt_floor_overlap=0.05)
    assert stiff.dt < base.dt


@pytest.mark.parametrize("bad", [0.0, -1e-4, 0.2, float("nan"), float("inf")])
def test_an_impossible_floor_is_refused_with_one_line(bad):
    snap = _cloud(10)
    with pytest.raises(ConfigError) as err:
        Simulation(snap, Material(), dt=None, dt_floor_overlap=bad)
    assert "dt_floor_overlap" in str(err.value) and "\n" not in str(err.value)
    sim = Simulation(snap, Material(), dt=None)
    with pytest.raises(ConfigError):
        sim.use_auto_dt(floor_overlap=bad)
    assert sim.dt_floor_overlap == 1e-3


def test_the_floor_travels_with_the_state():
    snap = _cloud()
    sim = Simulation(snap, Material(), dt=None)
    dt = sim.use_auto_dt(floor_overlap=1e-4)
    assert dt > 1.7 * Simulation(snap, Material(), dt=None).dt
    st = sim.get_state()
    again = Simulation.from_state(st)
    assert again.dt_floor_overlap == 1e-4 and again.dt == sim.dt
    del st["dt_floor_overlap"]  # a state without its floor is another engine's
    with pytest.raises(DataError, match="dt_floor_overlap"):
        Simulation.from_state(st)
