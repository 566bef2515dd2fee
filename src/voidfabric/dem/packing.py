"""Small helpers to make packings for tests and benchmarks (SI units).

The study's preparation protocol (e_min / e_max, density calibration) lives in
``voidfabric.protocols``; these are the engine's own minimal tools: a non-overlapping random
cloud and an isotropic servo compression to a target stress.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..errors import ConfigError
from ..snapshot import Snapshot
from .material import Material
from .simulation import Simulation, StressServo

__all__ = ["random_cloud", "compress_isotropic", "dense_packing"]


@njit(cache=True)
def _rsa(radii, side, u, ntries):
    n = radii.shape[0]
    rmax = radii.max()
    nb = max(1, int(side // (2.0 * rmax)))
    w = side / nb
    cap = 64
    grid = -np.ones((nb, nb, cap), dtype=np.int64)
    cnt = np.zeros((nb, nb), dtype=np.int64)
    pos = np.empty((n, 2))
    t = 0
    for i in range(n):
        ok = False
        while t < u.shape[0]:
            px = u[t, 0] * side
            py = u[t, 1] * side
            t += 1
            bx = min(int(px / w), nb - 1)
            by = min(int(py / w), nb - 1)
            ok = True
            for dx in range(-1, 2):
                for dy in range(-1, 2):
                    cx = (bx + dx) % nb
                    cy = (by + dy) % nb
                    for q in range(cnt[cx, cy]):
                        j = grid[cx, cy, q]
                        ddx = px - pos[j, 0]
                        ddy = py - pos[j, 1]
                        ddx -= side * round(ddx / side)
                        ddy -= side * round(ddy / side)
                        rr = radii[i] + radii[j]
                        if ddx * ddx + ddy * ddy < rr * rr:
                            ok = False
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if ok:
                if cnt[bx, by] >= cap:
                    ok = False
                    continue
                pos[i, 0] = px
                pos[i, 1] = py
                grid[bx, by, cnt[bx, by]] = i
                cnt[bx, by] += 1
                break
        if not ok:
            return pos, i
    return pos, n


def random_cloud(n: int, rng: np.random.Generator, rmin: float = 0.15e-3, rmax: float = 0.45e-3,
                 solid_fraction: float = 0.4) -> Snapshot:
    """A non-overlapping random cloud of ``n`` disks with radii uniform in [rmin, rmax] (m) in
    a square periodic cell at the given 2D solid fraction (random sequential addition,
    largest first)."""
    if n < 1 or not 0 < solid_fraction < 0.55:
        raise ConfigError(f"random_cloud: need n >= 1 and 0 < solid_fraction < 0.55 "
                          f"(got n={n}, solid_fraction={solid_fraction})")
    radii = np.sort(rng.uniform(rmin, rmax, n))[::-1].copy()
    side = math.sqrt(np.pi * np.sum(radii**2) / solid_fraction)
    u = rng.random((200 * n + 1000, 2))
    pos, placed = _rsa(radii, side, u, 200)
    if placed < n:
        raise ConfigError(f"random_cloud: could place only {placed} of {n} disks")
    perm = rng.permutation(n)
    return Snapshot(np.eye(2) * side, pos[perm], radii[perm], source="random_cloud")


def compress_isotropic(sim: Simulation, pressure: float = 100e3, max_rate: float = 20.0,
                       tol: float = 0.01, unbalanced: float = 1e-3, chunk: int = 2000,
                       max_steps: int = 2_000_000) -> int:
    """Servo-compress ``sim`` isotropically to ``pressure`` (Pa) until both diagonal stresses
    are within ``tol`` (relative) and the unbalanced-force ratio is below ``unbalanced``.
    Returns the steps done; L is zeroed at the end."""
    servo = StressServo(pressure, pressure, max_rate=max_rate)
    done = 0
    while done < max_steps:
        done += sim.run(chunk, servo=servo)
        m = sim.measure()
        err = max(abs(m.stress[0, 0] - pressure), abs(m.stress[1, 1] - pressure)) / pressure
        if err < tol and m.unbalanced_force < unbalanced:
            break
    sim.L = np.zeros((2, 2))
    return done


def dense_packing(n: int, seed: int = 0, pressure: float = 100e3, friction: float = 0.5,
                  prep_friction: float = 0.0, material: Material | None = None,
                  threads: int | None = None, tol: float = 0.01,
                  unbalanced: float = 1e-3) -> Snapshot:
    """A dense packing of ``n`` disks (METHOD.md radii) at ``pressure`` (Pa): random cloud,
    servo compression with ``prep_friction`` and local damping 0.3 under the automatic
    timestep, then ``friction`` restored. Returns the snapshot (at rest)."""
    mat = material if material is not None else Material()
    rng = np.random.default_rng(seed)
    snap = random_cloud(n, rng)
    sim = Simulation(snap, mat.replace(friction=prep_friction, local_damping=0.3), dt=None,
                     threads=threads)
    compress_isotropic(sim, pressure, tol=tol, unbalanced=unbalanced)
    sim.set_friction(friction)
    out = sim.to_snapshot()
    out.velocities = np.zeros_like(out.velocities)
    out.angular_velocities = np.zeros_like(out.angular_velocities)
    out.metadata.update(prep_friction=prep_friction, pressure=pressure, seed=seed)
    return out
