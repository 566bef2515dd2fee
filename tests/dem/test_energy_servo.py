"""Energy balance over a shear of a dense packing, stress servo, stop_when, timestep."""

from __future__ import annotations

import math

import numpy as np
import pytest

from voidfabric.dem import Material, Simulation, StressServo
from voidfabric.errors import ConfigError, DataError
from voidfabric.snapshot import Snapshot

from .conftest import load_dense200


@pytest.mark.parametrize("mat", [Material(friction=0.5),
                                 Material(friction=0.5, local_damping=0.1,
                                          viscous_damping=0.05)])
def test_energy_balance_over_shear_of_dense_packing(mat):
    sim = Simulation(load_dense200(), mat, dt=1.5e-8, threads=1)
    m0 = sim.measure()
    sim.L = [[0.0, 100.0], [0.0, 0.0]]
    sim.run(20_000)  # shear strain 0.03
    m = sim.measure()
    work = m.work_on_cell - m0.work_on_cell
    stored = (m.elastic_energy + m.kinetic_energy) - (m0.elastic_energy + m0.kinetic_energy)
    dissipated = (m.dissipated_friction + m.dissipated_damping
                  - m0.dissipated_friction - m0.dissipated_damping)
    assert work > 0 and m.dissipated_friction > 0
    assert abs(work - stored - dissipated) < 0.01 * work
    assert abs(m.energy_residual) < 0.01 * abs(m.work_on_cell)


def test_servo_reaches_target_and_stop_when_triggers():
    sim = Simulation(load_dense200(), Material(friction=0.3, local_damping=0.2), dt=2e-8)
    servo = StressServo(150e3, 150e3, max_rate=20.0)
    for _ in range(30):
        sim.run(4000, servo=servo)
        m = sim.measure()
        if abs(m.sigma_xx / 150e3 - 1) < 0.01 and abs(m.sigma_yy / 150e3 - 1) < 0.01:
            break
    assert abs(m.sigma_xx / 150e3 - 1) < 0.01 and abs(m.sigma_yy / 150e3 - 1) < 0.01
    assert abs(sim.L[0, 0]) <= 20.0
    sim.L = [[0.0, 50.0], [0.0, 0.0]]
    tau0 = sim.measure().tau
    target = tau0 + 10e3
    done = sim.run(10**6, stop_when=("xy", target, +1))
    assert done < 10**6
    m = sim.measure()
    assert m.tau >= target
    assert m.gamma_total > 0  # tau rises with positive shear (soil sign of tau)
    # one step before, tau was still below the target: replay from a state
    sim.L = [[0.0, -50.0], [0.0, 0.0]]
    st = sim.get_state()
    done = sim.run(10**6, stop_when=("xy", tau0, -1))
    assert sim.measure().tau <= tau0
    again = Simulation.from_state(st)
    again.run(done - 1)
    assert again.measure().tau > tau0


def test_auto_timestep_is_larger_than_pwave_estimate_at_100kpa():
    sim = Simulation(load_dense200(), Material(), dt=None, dt_safety=0.3)
    fixed = 0.5 * sim.pwave_timestep()
    assert math.isclose(fixed, 1.46e-8, rel_tol=0.01)
    assert sim.auto_dt and sim.dt > fixed
    assert math.isclose(sim.dt, 0.3 * sim.critical_timestep())


def test_user_errors():
    with pytest.raises(ConfigError, match="friction"):
        Material(friction=-1.0)
    with pytest.raises(ConfigError, match="poisson"):
        Material(poisson=0.7)
    snap = Snapshot(np.eye(2) * 0.01, [[0.005, 0.005], [0.0052, 0.005]], [3e-4, 3e-4],
                    source="two.npz")
    with pytest.raises(DataError, match="two.npz"):
        Simulation(snap, Material())
    sim = Simulation(load_dense200(), Material(), dt=1e-8)
    with pytest.raises(ConfigError):
        sim.run(10, stop_when=("yy", 1.0, 1))
    with pytest.raises(ConfigError):
        sim.set_friction(-0.1)
