"""Run the engine's benchmark shear in LAMMPS, for comparison (optional dependency).

Needs the ``lammps`` Python package (PyPI wheel; its MPI library comes from the ``mpich``
wheel, preloaded here from the environment's ``lib`` folder). Nothing else in voidfabric
imports this module.

The LAMMPS model is the engine's: ``pair_style granular`` with ``hertz/material E 0 nu``
(E* = E / (2 (1 - nu^2))), ``tangential mindlin/force NULL 0 mu`` (incremental Mindlin spring,
k_t = 8 G* sqrt(R* delta), Coulomb cap), no damping, ``fix nve/sphere`` (I = 2/5 m R^2),
``fix enforce2d``, ``fix deform xy erate rate remap v`` and initial velocities ``L x``. LAMMPS's
2D "volume" is the cell area, so its pressure tensor is divided by the thickness t here.
"""

from __future__ import annotations

import ctypes
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..snapshot import Snapshot
from .material import Material

__all__ = ["lammps_module", "run_lammps_shear"]


def lammps_module():
    """The ``lammps`` module if it can start an instance, else None."""
    for lib in ("libmpi.so.12", "libmpi.so"):
        p = Path(sys.prefix) / "lib" / lib
        if p.exists():
            try:
                ctypes.CDLL(str(p), mode=ctypes.RTLD_GLOBAL)
            except OSError:
                pass
            break
    try:
        import lammps

        lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"]).close()
    except Exception:  # noqa: BLE001 - any failure means "not available"
        return None
    return lammps


def _r(v) -> str:
    """Shortest exact decimal of a float."""
    return repr(float(v))


def run_lammps_shear(snap: Snapshot, material: Material, rate: float, dt: float, steps: int,
                     warmup: int = 0, thickness: float | None = None,
                     threads: int = 1, skin: float | None = None) -> dict:
    """Constant-volume simple shear ``L = [[0, rate], [0, 0]]`` of ``snap`` (at rest in the
    fluctuating frame, no tangential springs) for ``warmup + steps`` steps of ``dt`` (s).

    Returns ``{"stress": 2x2 (Pa, the engine's reported convention), "particle_steps_per_s"
    (timed ``steps`` only), "particle_steps_per_cpu_s" (the same per CPU-second of this
    process, which LAMMPS runs in), "seconds", "threads", "version", "masses" (kg, as LAMMPS has
    them)}``. ``threads > 1`` uses the OPENMP package (``-sf omp``). ``skin`` (m): LAMMPS's
    neighbour skin, default 0.05 x mean radius (the engine's default).
    """
    lammps = lammps_module()
    if lammps is None:
        raise RuntimeError("the lammps package is not available")
    if abs(snap.cell[1, 0]) > 0:
        raise ValueError("LAMMPS comparison needs a cell with H_yx = 0")
    thick = float(thickness) if thickness else 2 * float(np.mean(snap.radii))
    n = snap.n
    mass = 4.0 / 3.0 * math.pi * snap.radii**3 * material.density
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "pack.data"
        _write_data(data, snap, material.density, rate, thick)
        lmp = lammps.lammps(cmdargs=_cmdargs(threads))
        if skin is None:
            skin = 0.05 * float(np.mean(snap.radii))
        for line in _shear_script(data, material, skin, rate, dt).strip().splitlines():
            lmp.command(line)
        lammps_mass = _set_masses(lmp, mass, n)
        el, cpu = _timed_run(lmp, warmup, steps)
        pxx, pyy, pxy = _pair_pressure(lmp)
        version = lmp.version()
        lmp.close()
    # LAMMPS pressure (2D: per unit area) is minus the physical stress: the engine's reported
    # convention is sigma_ii = P_ii / t, tau = -P_xy / t. LAMMPS's P_xy = sum r_x f_y / A (one
    # ordering) corresponds to the engine's stress[1, 0]; both off-diagonals get it here.
    stress = [[pxx / thick, -pxy / thick], [-pxy / thick, pyy / thick]]
    return {"particle_steps_per_s": n * steps / el if el > 0 else math.inf,
            "particle_steps_per_cpu_s": n * steps / cpu if cpu > 0 else math.inf, "stress": stress,
            "threads": threads, "seconds": el, "version": version, "masses": lammps_mass}


def _write_data(path: Path, snap: Snapshot, density: float, rate: float, thick: float) -> None:
    """LAMMPS data file of ``snap`` (atom style sphere, diameters and positions in m, the
    ``density`` in kg/m^3), in a slab of thickness ``thick`` (m), each disk moving with the
    shear ``L x`` (``rate``, 1/s)."""
    h = snap.cell
    x = snap.positions
    n = snap.n
    with open(path, "w") as f:
        f.write("voidfabric packing\n\n")
        f.write(f"{n} atoms\n1 atom types\n\n")
        f.write(f"0 {_r(h[0, 0])} xlo xhi\n0 {_r(h[1, 1])} ylo yhi\n")
        f.write(f"{_r(-thick / 2)} {_r(thick / 2)} zlo zhi\n{_r(h[0, 1])} 0 0 xy xz yz\n\n")
        f.write("Atoms # sphere\n\n")
        for k in range(n):
            d = 2 * snap.radii[k]
            f.write(f"{k + 1} 1 {_r(d)} {_r(density)} {_r(x[k, 0])} "
                    f"{_r(x[k, 1])} 0.0\n")
        f.write("\nVelocities\n\n")
        for k in range(n):
            f.write(f"{k + 1} {_r(rate * x[k, 1])} 0.0 0.0 0 0 0\n")


def _cmdargs(threads: int) -> list[str]:
    """LAMMPS's command line: no log, no screen output, no citation note; with ``threads``
    above one, the OPENMP package on that many threads."""
    cmd = ["-log", "none", "-screen", "none", "-nocite"]
    if threads > 1:
        cmd += ["-sf", "omp", "-pk", "omp", str(threads)]
    return cmd


def _shear_script(data: Path, material: Material, skin: float, rate: float, dt: float) -> str:
    """The LAMMPS input (module docstring): read ``data``, the engine's contact law of
    ``material``, neighbour ``skin`` (m), the shear ``rate`` (1/s) with ``fix deform``,
    timestep ``dt`` (s), the pair pressure compute ``pr``; then ``run 0``."""
    normal = f"hertz/material {material.young} 0.0 {material.poisson}"
    tangential = f"tangential mindlin/force NULL 0.0 {material.friction}"
    return f"""
units si
dimension 2
atom_style sphere
atom_modify map array
boundary p p p
comm_modify vel yes
newton off
read_data {data}
pair_style granular
pair_coeff * * {normal} {tangential} damping viscoelastic
neighbor {skin} bin
neigh_modify delay 0 every 1 check yes
fix 1 all nve/sphere
fix 2 all enforce2d
fix 3 all deform 1 xy erate {rate} remap v flip no
timestep {dt}
compute pr all pressure NULL pair
thermo 0
run 0
"""


def _set_masses(lmp: Any, mass: np.ndarray, n: int) -> np.ndarray:
    """Give LAMMPS's atoms the engine's masses ``mass`` (kg, spheres; LAMMPS takes a 2D
    density per area); returns the masses as LAMMPS has them, in the snapshot's order."""
    ids = np.array(lmp.numpy.extract_atom("id")[:n], dtype=np.int64)
    rmass = lmp.numpy.extract_atom("rmass")
    rmass[:n] = mass[ids - 1]
    lammps_mass = np.empty(n)
    lammps_mass[ids - 1] = rmass[:n]
    return lammps_mass


def _timed_run(lmp: Any, warmup: int, steps: int) -> tuple[float, float]:
    """Run ``warmup`` steps untimed, then ``steps`` steps; returns their (wall-clock, CPU)
    seconds."""
    if warmup:
        lmp.command(f"run {warmup}")
    c0 = time.process_time()
    t0 = time.perf_counter()
    lmp.command(f"run {steps}")
    el = time.perf_counter() - t0
    cpu = time.process_time() - c0
    return el, cpu


def _pair_pressure(lmp: Any) -> tuple[float, float, float]:
    """LAMMPS's pair pressure (P_xx, P_yy, P_xy; Pa m in 2D) of the state reached."""
    lmp.command("run 0")
    pr = lmp.numpy.extract_compute("pr", 0, 1)
    return float(pr[0]), float(pr[1]), float(pr[3])
