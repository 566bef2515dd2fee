"""The preparation, old schedule against new: steps and wall-clock per stage.

Runs :func:`voidfabric.protocols.prepare.prepare_sample` without the cache, back to back in one
process, for each schedule:

* ``old``: the schedule before docs/preparation.md (``sample.prep_dt_safety = "auto"``, i.e.
  the shearing factor ``numerics.dt_safety``, and ``sample.search_shape = "auto"``, the secant
  search);
* ``new``: the defaults (the preparation's own timestep factor, the model-guided search).

Steps are deterministic (the figure to compare); wall-clock depends on the machine and its
load, printed next to it. Usage::

    python benchmarks/bench_prepare.py --n 1000 --seed 1 --dt-safety 0.3 --threads 1
    python benchmarks/bench_prepare.py --n 4000 --schedules new      # the default case
    python benchmarks/bench_prepare.py --n 16000 --schedules new --cache   # kept for reuse

Per stage: steps, particle-steps (steps x the disks compacted: the work, comparable between
sizes; the limits compactions run on the reference cloud of ``sample.limits_particles`` disks)
and wall. ``--limits-particles N`` sets that reference size (the sample's own size: its own
cloud's limits).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from typing import Any

from voidfabric.config import RunConfig
from voidfabric.protocols.prepare import prepare_sample
from voidfabric.protocols.progress import ProgressEvent

SCHEDULES: dict[str, dict[str, Any]] = {
    "old": {"sample.prep_dt_safety": "auto", "sample.search_shape": "auto"},
    "new": {},
}
STAGES = ("e_max", "e_min", "density search", "re-equilibration")
LIMITS = ("e_max", "e_min")


def particle_steps(r: dict[str, Any]) -> dict[str, int]:
    """Particle-steps of each stage of result ``r``: steps x the disks that stage compacts."""
    return {s: r["steps"][s] * (r["limits_particles"] if s in LIMITS else r["particles"])
            for s in STAGES}


def machine() -> str:
    """A one-line description of the machine and its load now."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            names = [ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    return f"{cpu}, {os.cpu_count()} CPUs, load average {load}"


def run(schedule: str, args: argparse.Namespace) -> dict[str, Any]:
    """One preparation; returns steps and wall per stage and the void ratios."""
    over = {"sample.n_particles": args.n, "sample.seed": args.seed,
            "numerics.threads": args.threads, **SCHEDULES[schedule]}
    if args.dt_safety is not None:
        over["numerics.dt_safety"] = args.dt_safety
    if args.dr is not None:
        over["sample.target_dr"] = args.dr
    if args.limits_particles is not None:
        over["sample.limits_particles"] = args.limits_particles
    cfg = RunConfig.from_preset(**over)
    wall: dict[str, float] = dict.fromkeys(STAGES, 0.0)
    last = {"t": time.perf_counter()}

    def progress(info: ProgressEvent) -> None:
        now = time.perf_counter()
        wall[info.phase] = wall.get(info.phase, 0.0) + now - last["t"]
        last["t"] = now

    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    p = prepare_sample(cfg, progress=progress, use_cache=args.cache)
    total = time.perf_counter() - t0
    i = p.info
    st = i["steps"]
    steps = {"e_max": st["e_max"], "e_min": st["e_min"],
             "density search": sum(st["density search"]),
             "re-equilibration": st["re-equilibration"]}
    return {"schedule": schedule, "prep_dt_safety": cfg.prep_dt_safety,
            "shear_dt_safety": cfg.numerics.dt_safety, "search_shape": cfg.sample.search_shape,
            "steps": steps, "search_steps": st["density search"], "wall": wall,
            "wall_total": total, "load_start": load0, "load_end": os.getloadavg()[0],
            "particles": args.n, "cached": bool(i.get("cached")),
            "limits_particles": cfg.limits_particles, "limits_cached": bool(i.get("limits_cached")),
            "e_max": i["e_max"], "e_min": i["e_min"], "e_target": i["e_target"],
            "e_prepared": i["e_prepared"], "e_final": i["e_final"],
            "prep_friction": i["prep_friction"], "converged": i["search_converged"],
            "equilibrium": i["equilibrium"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=1000, help="disks (default 1000; 4000 = default case)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--dr", type=float, default=None, help="target Dr (default: the preset's)")
    ap.add_argument("--dt-safety", type=float, default=None,
                    help="numerics.dt_safety, the shearing factor (default: the config's)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--limits-particles", type=int, default=None,
                    help="sample.limits_particles (default: the config's)")
    ap.add_argument("--schedules", default="old,new")
    ap.add_argument("--json", default=None, help="also write the results to this file")
    ap.add_argument("--cache", action="store_true",
                    help="use the preparation cache (a sample prepared before is not timed "
                         "again; a new one is kept there, e.g. for bench_engine)")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    results = []
    for name in args.schedules.split(","):
        r = run(name.strip(), args)
        results.append(r)
        print(f"\n{name}: prep dt factor {r['prep_dt_safety']}, shear dt factor "
              f"{r['shear_dt_safety']}, search shape {r['search_shape']}; load average "
              f"{r['load_start']:.2f} -> {r['load_end']:.2f}")
        print(f"  {'stage':18s} {'steps':>10s} {'particle-steps':>15s} {'wall (s)':>9s}")
        work = particle_steps(r)
        for s in STAGES:
            extra = f"  {r['search_steps']}" if s == "density search" else ""
            if s in LIMITS and r["limits_particles"] != r["particles"]:
                extra += f"  ({r['limits_particles']} disks"
                extra += ", from the cache: not timed)" if r["limits_cached"] else ")"
            print(f"  {s:18s} {r['steps'][s]:10,d} {work[s]:15.3e} "
                  f"{r['wall'].get(s, 0.0):9.1f}{extra}")
        tot = sum(r["steps"].values())
        print(f"  {'total':18s} {tot:10,d} {sum(work.values()):15.3e} {r['wall_total']:9.1f}"
              + ("  (from the cache: not timed)" if r["cached"] else ""))
        print(f"  e_max {r['e_max']:.6f}  e_min {r['e_min']:.6f}  e_target {r['e_target']:.6f}  "
              f"e_prepared {r['e_prepared']:.6f}  e_final {r['e_final']:.6f}  "
              f"friction {r['prep_friction']:.5f}  converged {r['converged']}")
    if len(results) == 2:
        a, b = results
        sa, sb = sum(a["steps"].values()), sum(b["steps"].values())
        print(f"\nsteps {a['schedule']}/{b['schedule']}: {sa / sb:.2f}x; wall "
              f"{a['wall_total'] / b['wall_total']:.2f}x; e_max {b['e_max'] - a['e_max']:+.6f}, "
              f"e_min {b['e_min'] - a['e_min']:+.6f}, e_final "
              f"{b['e_final'] - a['e_final']:+.6f} ({b['schedule']} - {a['schedule']})")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"machine": machine(), "args": vars(args), "results": results}, fh,
                      indent=1)


if __name__ == "__main__":
    main()
