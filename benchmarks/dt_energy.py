"""Energy balance against the timestep factor: the same state sheared at several dt factors.

Usage::

    python benchmarks/dt_energy.py STATE [STATE ...] --factors 0.3,0.45,0.6,0.8 --strain 0.04
    python benchmarks/dt_energy.py STATE --factors 0.6 --floors 1e-3,1e-4,1e-5 --strain 0.04

Each STATE is a run folder (its ``checkpoint.vfdata``: the engine state where the run stopped,
e.g. after its post-liquefaction cycles), a ``.vfdata`` checkpoint, or a preparation cache entry
(``$VOIDFABRIC_CACHE/prepared/*.vfdata``: the consolidated sample). For each factor the state
is sheared monotonically at constant volume (L = [[0, rate], [0, 0]], the run's shear rate
unless ``--rate``) through ``--strain`` of shear strain, one engine thread, and the script
prints, per factor:

- the energy-balance error: the change of the engine's energy residual (work on the cell minus
  the change of elastic + kinetic energy minus friction and damping dissipation) over the
  shear, relative to the energy that went through the system (|work| + dissipation), and the
  same per step;
- tau against gamma: its largest and mean absolute difference to the smallest factor's curve
  at the same strains (kPa), next to that curve's mean |tau|;
- the steps and the wall time.

``--floors``: instead, the first factor with each floor of the automatic timestep in turn
(``dt_floor_overlap``, a fraction of r_min; the first floor is the reference). The first
factor is the reference. This is a benchmark (it prints figures), not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np


def load_state(path: Path) -> tuple[dict, float | None]:
    """The engine state of a run folder, checkpoint or preparation cache entry, and the shear
    rate (1/s) of the run if it is known."""
    from voidfabric.cache import CACHE_VERSION
    from voidfabric.errors import DataError
    from voidfabric.io.datafile import read_data
    from voidfabric.store import CHECKPOINT_VERSION

    rate = None
    if path.is_dir():
        from voidfabric.config import RunConfig

        cfg = RunConfig.from_resolved(json.loads((path / "config.json").read_text()))
        rate = float(cfg.shear_rate)
        path = path / "checkpoint.vfdata"
    try:
        data = read_data(path, kind="checkpoint", versions=CHECKPOINT_VERSION)
        return dict(data["engine"]), rate
    except DataError:  # not a checkpoint (another kind): a preparation cache entry
        data = read_data(path, kind="cache.prepared", versions=CACHE_VERSION)
        return dict(data["state"]), rate


def shear(state: dict, factor: float, rate: float, strain: float, n_points: int = 200,
          floor: float | None = None):
    """Shear ``state`` at ``factor`` (and timestep floor ``floor``, None: the state's) through
    ``strain``; (gamma, tau, energy figures)."""
    from voidfabric.dem.simulation import Simulation

    st = dict(state)
    st["dt_safety"] = float(factor)
    sim = Simulation.from_state(st, threads=1)
    sim.use_auto_dt(factor, floor)
    L = np.zeros((2, 2))
    L[0, 1] = rate
    sim.L = L
    m0 = sim.measure(rate)
    t_end = strain / rate
    gam, tau = [0.0], [m0.tau]
    t0 = time.perf_counter()
    steps = 0
    for k in range(1, n_points + 1):
        while sim.time - m0.time < t_end * k / n_points:
            left = (m0.time + t_end * k / n_points - sim.time) / sim.dt
            steps += sim.run(max(1, min(2000, int(np.ceil(left)))))
        m = sim.measure(rate)
        gam.append(rate * (m.time - m0.time))
        tau.append(m.tau)
    wall = time.perf_counter() - t0
    d_res = m.energy_residual - m0.energy_residual
    d_work = m.work_on_cell - m0.work_on_cell
    d_diss = (m.dissipated_friction + m.dissipated_damping
              - m0.dissipated_friction - m0.dissipated_damping)
    through = abs(d_work) + abs(d_diss)
    return np.array(gam), np.array(tau), {
        "factor": factor, "floor": sim.dt_floor_overlap, "steps": steps, "wall_s": wall,
        "dt": float(sim.dt),
        "residual_J": d_res, "work_J": d_work, "dissipated_J": d_diss,
        "relative_error": d_res / through if through > 0 else float("nan"),
        "p_start_kPa": m0.pressure / 1e3, "p_end_kPa": m.pressure / 1e3,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("states", nargs="+", type=Path)
    ap.add_argument("--factors", default="0.3,0.45,0.6,0.8")
    ap.add_argument("--strain", type=float, default=0.04, help="shear strain to apply (-)")
    ap.add_argument("--rate", type=float, default=None, help="shear rate (1/s)")
    ap.add_argument("--floors", default="", help="timestep floors (fraction of r_min) at "
                    "the first factor")
    args = ap.parse_args(argv)
    factors = [float(v) for v in args.factors.split(",")]
    floors = [float(v) for v in args.floors.split(",") if v]
    variants = [(factors[0], fl) for fl in floors] if floors else [(f, None) for f in factors]
    print(f"# {platform.node()} {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}, 1 engine thread")
    for path in args.states:
        state, rate = load_state(path)
        rate = args.rate or rate or 10.24
        print(f"\n## {path.name}: {len(state['rad'])} particles, shear rate {rate:g} /s, "
              f"strain {args.strain:g}")
        print("| dt factor | floor | dt (s) | steps | energy error (residual / (|work| + "
              "dissipation)) | per step | max / mean |tau - tau_ref| (kPa) | "
              "mean |tau_ref| (kPa) | p start -> end (kPa) | wall (s) |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        ref = None
        for f, fl in variants:
            g, t, r = shear(state, f, rate, args.strain, floor=fl)
            if ref is None:
                ref = (g, t)
            dt = np.abs(np.interp(ref[0], g, t) - ref[1]) / 1e3
            print(f"| {f:g} | {r['floor']:g} | {r['dt']:.3e} | {r['steps']} | "
                  f"{r['relative_error']:.2e} | "
                  f"{r['relative_error'] / max(r['steps'], 1):.1e} | {dt.max():.2f} / "
                  f"{dt.mean():.2f} | {np.abs(ref[1]).mean() / 1e3:.2f} | "
                  f"{r['p_start_kPa']:.1f} -> {r['p_end_kPa']:.1f} | {r['wall_s']:.1f} |",
                  flush=True)
    print(f"# load {os.getloadavg()[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
