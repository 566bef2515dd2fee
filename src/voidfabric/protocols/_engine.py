"""The thin layer between the soil-mechanics protocols and the engine ``voidfabric.dem``.

Everything the protocols need from the engine goes through these functions, so that the
protocols stay engine-agnostic and an engine API change is absorbed here.

Sign convention: the engine's reported stress ``Measurement.stress`` has its diagonal
compression positive and its off-diagonal already flipped, ``stress[0, 1] = -S_xy / V`` (S the
contact sum of f (x) l, so the compression-positive Cauchy sigma_xy is ``-stress[0, 1]``): it is
positive when the packing resists a positive shear rate L_xy > 0, which is METHOD.md's tau. Hence
``tau = TAU_SIGN * stress[0, 1]`` with ``TAU_SIGN = +1``, and the engine's ``stop_when`` acts on
the same quantity. ``tests/protocols/test_shear.py::test_tau_sign`` checks that tau > 0 in
loading from rest at gamma_dot > 0. The record column ``sigma_xy`` is the unflipped
compression-positive Cauchy component (``Measurement.stress_tensor[0, 1]`` = -tau).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..snapshot import Snapshot

__all__ = ["TAU_SIGN", "Meas", "make_material", "make_simulation", "measure", "set_damping",
           "make_servo", "stop_tau", "restore", "state_of"]

#: tau = TAU_SIGN * Measurement.stress[0, 1] (the engine's flipped off-diagonal); see above
TAU_SIGN = 1.0


@dataclass
class Meas:
    """One measurement, plain floats (SI; stresses compression positive)."""

    sxx: float
    syy: float
    sxy: float  # compression-positive Cauchy sigma_xy (Pa) = -tau
    tau: float  # METHOD.md tau (Pa)
    Z: float
    Z_nr: float
    n_contacts: int
    unbalanced: float
    kinetic: float
    elastic: float

    @property
    def p(self) -> float:
        """Mean stress (Pa)."""
        return 0.5 * (self.sxx + self.syy)


def _dem() -> Any:
    import voidfabric.dem as dem

    return dem


def make_material(young: float, poisson: float, density: float, friction: float,
                  local_damping: float, viscous_damping: float) -> Any:
    """An engine Material (SI)."""
    return _dem().Material(young=young, poisson=poisson, density=density, friction=friction,
                           local_damping=local_damping, viscous_damping=viscous_damping)


def make_simulation(snapshot: Snapshot, material: Any, thickness: float, dt: float | None,
                    dt_safety: float, threads: int | None) -> Any:
    """An engine Simulation of ``snapshot``."""
    dem = _dem()
    kw: dict[str, Any] = {"thickness": thickness, "dt": dt, "threads": threads}
    params = inspect.signature(dem.Simulation).parameters
    if "dt_safety" in params:
        kw["dt_safety"] = dt_safety
    return dem.Simulation(snapshot, material, **kw)


def set_damping(sim: Any, local: float, viscous: float) -> None:
    """Change the damping of a running simulation."""
    if hasattr(sim, "set_damping"):
        try:
            sim.set_damping(local=local, viscous=viscous)
        except TypeError:
            sim.set_damping(local, viscous)
        return
    mat = sim.material.replace(local_damping=local, viscous_damping=viscous)
    if hasattr(sim, "set_material"):
        sim.set_material(mat)
    else:
        sim.material = mat


def make_servo(target_xx: float, target_yy: float, max_rate: float,
               gain: float | None = None) -> Any:
    """A stress servo on the diagonal of L (targets in Pa, compression positive; max_rate and
    gain in 1/s; gain None = the engine's default)."""
    dem = _dem()
    return dem.StressServo(target_xx, target_yy, max_rate=max_rate, gain=gain)


def measure(sim: Any) -> Meas:
    """Measure the simulation (no side effects on the state)."""
    m = sim.measure()
    s = np.asarray(m.stress, dtype=float)
    c = np.asarray(m.stress_tensor, dtype=float)
    return Meas(sxx=float(s[0, 0]), syy=float(s[1, 1]), sxy=float(c[0, 1]),
                tau=TAU_SIGN * float(s[0, 1]), Z=float(m.Z),
                Z_nr=float(m.Z_no_rattlers), n_contacts=int(m.n_contacts),
                unbalanced=float(m.unbalanced_force), kinetic=float(m.kinetic_energy),
                elastic=float(getattr(m, "elastic_energy", np.nan)))


def stop_tau(threshold: float, sense: int) -> tuple[str, float, int]:
    """Engine stop condition for ``tau >= threshold`` (sense +1) or ``tau <= threshold`` (-1)."""
    return ("xy", TAU_SIGN * threshold, int(TAU_SIGN) * int(sense))


def tau_reached(meas: Meas, threshold: float, sense: int) -> bool:
    """Whether the stop condition of :func:`stop_tau` holds for ``meas`` (same comparison)."""
    return meas.tau >= threshold if sense > 0 else meas.tau <= threshold


def state_of(sim: Any) -> Any:
    """The engine's bit-exact state."""
    return sim.get_state()


def restore(state: Any, threads: int | None = None) -> Any:
    """A Simulation continuing ``state`` bit for bit."""
    dem = _dem()
    params = inspect.signature(dem.Simulation.from_state).parameters
    if "threads" in params:
        return dem.Simulation.from_state(state, threads=threads)
    return dem.Simulation.from_state(state)
