"""Consolidation: the one servo loop of the package, and the simulations it starts from.

:func:`consolidate` drives sigma_xx and sigma_yy to an isotropic stress with the engine's stress
servo on the diagonal of L and stops at static equilibrium (:class:`ServoSettings`);
:func:`_cloud` is the configuration's particle cloud and :func:`_fresh` a simulation of it with
the preparation's material and timestep factor. SI units throughout.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...cell import void_ratio
from ...config import RunConfig
from ...dem import Material, Simulation, StressServo
from ...snapshot import Snapshot
from ..cloud import make_cloud
from ..progress import ProgressEvent
from .errors import PreparationError
from .journal import _guarded, _Journal

__all__ = ["Check", "Progress", "ServoSettings", "consolidate", "void_ratio_of"]

#: the servo's rate cap is multiplied by this while the mean stress is below GAS_STRESS x p0
GAS_RATE_FACTOR = 1.0
GAS_STRESS = 0.01
#: a progress callback: called with a ProgressEvent after every chunk (may raise to interrupt)
Progress = Callable[[ProgressEvent], None] | None
#: a check callback: called before every chunk (may raise to interrupt)
Check = Callable[[], None] | None


def void_ratio_of(sim: Simulation) -> float:
    """2D void ratio of the simulation's cell (-), :func:`voidfabric.cell.void_ratio`."""
    return void_ratio(np.asarray(sim.H, dtype=float), np.asarray(sim.radii))


@dataclass(frozen=True)
class ServoSettings:
    """The consolidation servo and its end criteria (SI).

    pressure : target isotropic stress p0 (Pa). max_rate : cap of |L_ii| (1/s). gain : servo
    strain rate per unit relative stress error (1/s; None = max_rate). stress_tolerance :
    |sigma_ii / p0 - 1| allowed (-). unbalanced_tolerance : unbalanced-force ratio (-).
    chunk_steps : steps between checks. max_steps : give up after this many steps.
    gas_rate_factor : multiplies max_rate and gain while the mean stress is below
    ``gas_stress`` x p0 (1 = one rate throughout).
    """

    pressure: float
    max_rate: float
    gain: float | None = None
    stress_tolerance: float = 0.005
    unbalanced_tolerance: float = 1e-3
    chunk_steps: int = 2000
    max_steps: int = 20_000_000
    gas_rate_factor: float = GAS_RATE_FACTOR
    gas_stress: float = GAS_STRESS

    @classmethod
    def from_config(cls, cfg: RunConfig) -> ServoSettings:
        """The settings of the run configuration's preparation."""
        s = cfg.sample
        return cls(pressure=cfg.consolidation_stress, max_rate=cfg.prep_strain_rate,
                   gain=s.servo_gain, stress_tolerance=s.stress_tolerance,
                   unbalanced_tolerance=s.unbalanced_tolerance,
                   chunk_steps=cfg.numerics.chunk_steps)

    def servo(self, mean_stress: float) -> StressServo:
        """The servo for the next chunk, given the mean stress now (Pa)."""
        gain = self.gain if self.gain is not None else self.max_rate
        factor = self.gas_rate_factor if mean_stress < self.gas_stress * self.pressure else 1.0
        return StressServo(self.pressure, self.pressure, max_rate=self.max_rate * factor,
                           gain=gain * factor)


def _check_physical(label: str, sim: Simulation, m: Any, e: float, steps: int) -> None:
    sxx, syy = float(m.stress[0, 0]), float(m.stress[1, 1])
    if not (e > 0 and math.isfinite(e) and math.isfinite(sxx) and math.isfinite(syy)):
        mat = sim.material
        raise PreparationError(
            f"{label}: unphysical state at step {steps}: void ratio {e:.4g}, Z {m.Z:.3g}, "
            f"sigma_xx {sxx / 1e3:.4g} kPa (disks overlap beyond the Hertz range; "
            f"material.young = {mat.young:g} Pa is too soft for this stress?)")


def consolidate(sim: Simulation, settings: ServoSettings | RunConfig, *,
                label: str = "consolidation", progress: Progress = None, check: Check = None,
                start_steps: int = 0, journal: _Journal | None = None,
                stage: str | None = None) -> dict[str, Any]:
    """Servo the simulation to the isotropic stress ``settings.pressure`` and static equilibrium.

    The engine's StressServo on the diagonal of L (see :class:`ServoSettings`; a RunConfig
    gives its preparation settings). It ends when both stresses are within
    ``stress_tolerance`` of the target and the unbalanced-force ratio is below
    ``unbalanced_tolerance``, checked every ``chunk_steps`` steps; then L = 0.
    ``start_steps`` > 0 continues a saved stage (its end test is applied first, so the
    continuation takes the same decisions as a run never stopped); ``journal`` is told of
    every chunk boundary (as stage ``stage``, default ``label``), and ``check`` /
    ``progress`` (called before / after each chunk) may raise to interrupt.

    Returns {"steps", "sigma_xx", "sigma_yy", "unbalanced_force", "void_ratio", "Z"} (SI).
    Raises PreparationError after ``max_steps`` steps without convergence or when the state
    becomes unphysical (negative void ratio, non-finite stress).
    """
    st = settings if isinstance(settings, ServoSettings) else ServoSettings.from_config(settings)
    p0 = st.pressure
    steps = int(start_steps)
    m = sim.measure()

    def ended() -> bool:
        err = max(abs(m.stress[0, 0] / p0 - 1.0), abs(m.stress[1, 1] / p0 - 1.0))
        return err < st.stress_tolerance and m.unbalanced_force < st.unbalanced_tolerance

    if not (steps > 0 and ended()):
        while True:
            _guarded(check, journal)
            servo = st.servo(0.5 * (m.stress[0, 0] + m.stress[1, 1]))
            steps += int(sim.run(st.chunk_steps, servo=servo))
            m = sim.measure()
            e = void_ratio_of(sim)
            _check_physical(label, sim, m, e, steps)
            if journal is not None:
                journal.tick(stage or label, sim, steps)
            if progress is not None:
                _guarded(progress, journal, ProgressEvent(
                    phase=label, sigma_xx=float(m.stress[0, 0]),
                    sigma_yy=float(m.stress[1, 1]), Z=float(m.Z),
                    unbalanced=float(m.unbalanced_force), void_ratio=e, steps=steps))
            if ended():
                break
            if steps >= st.max_steps:
                raise PreparationError(
                    f"{label}: no equilibrium at {p0 / 1e3:g} kPa after {steps} steps "
                    f"(sigma_xx = {m.stress[0, 0] / 1e3:.3f} kPa, sigma_yy = "
                    f"{m.stress[1, 1] / 1e3:.3f} kPa, unbalanced force ratio "
                    f"{m.unbalanced_force:.2e})")
    sim.L = np.zeros((2, 2))
    return {"steps": steps, "sigma_xx": float(m.stress[0, 0]),
            "sigma_yy": float(m.stress[1, 1]), "unbalanced_force": float(m.unbalanced_force),
            "void_ratio": void_ratio_of(sim), "Z": float(m.Z)}


def _fresh(cfg: RunConfig, cloud: Snapshot, friction: float, local: float,
           threads: int | None = None) -> Simulation:
    """A simulation of ``cloud`` with the preparation's material (``threads``: the
    configuration's unless given)."""
    mat = cfg.material
    material = Material(young=mat.young, poisson=mat.poisson, density=mat.density,
                        friction=friction, local_damping=local,
                        viscous_damping=mat.viscous_damping)
    return Simulation(cloud, material, thickness=cfg.thickness, dt=cfg.numerics.dt,
                      dt_safety=cfg.prep_dt_safety,
                      threads=cfg.numerics.threads if threads is None else threads)


def _cloud(cfg: RunConfig) -> Snapshot:
    """The configuration's particle cloud (:func:`~voidfabric.protocols.cloud.make_cloud`)."""
    s = cfg.sample
    return make_cloud(s.n_particles, s.r_min, s.r_max, s.cloud_fraction, s.seed)

