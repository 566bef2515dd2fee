"""Neighbour-list rebuild benchmark: milliseconds per rebuild, and its share of a shear.

Usage::

    python benchmarks/bench_rebuild.py [--sizes 4000 16000 64000] [--repeats 200]

The packings are those of ``bench_engine.py``: the default case's sample (4,000 disks, made by
the package's preparation through its cache) and its k x k periodic tilings. Each is sheared
for a few hundred steps first (``L_xy = --rate``), so the springs and the pair list are those
of a running shear. A rebuild (``Simulation._rebuild``: cell re-mapping test, wrap, spatial
sort, pair search, spring transfer, per-pair arrays, timestep) is then timed ``--repeats``
times on one thread; the figure is the best of three rounds, in ms and in microseconds per
particle. The rebuild is serial: it runs on the calling thread whatever the engine's thread
count.

The same state rebuilt again is a rebuild like any other: the particles are sorted already, so
the sort moves nothing, but every stage runs in full. ``--profile`` also prints where the
time goes (cProfile, the largest entries).
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_engine import machine_info, make_packing, tile  # noqa: E402

from voidfabric.dem import Simulation  # noqa: E402


def rebuild_ms(sim: Simulation, repeats: int) -> float:
    """Best of three rounds of ``repeats`` rebuilds, ms per rebuild."""
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(repeats):
            sim._rebuild()
        best = min(best, (time.perf_counter() - t0) / repeats)
    return 1e3 * best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[4000, 16000, 64000],
                    help="disks (multiples k^2 of 4,000: tilings of the 4,000-disk sample)")
    ap.add_argument("--repeats", type=int, default=200, help="rebuilds per round")
    ap.add_argument("--rate", type=float, default=50.0, help="shear rate before timing (1/s)")
    ap.add_argument("--profile", action="store_true", help="print where the time goes")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    base = make_packing(4000, log=lambda s: print(s, file=sys.stderr))
    rows = []
    for n in args.sizes:
        k = int(round((n / base.n) ** 0.5))
        if k < 1 or k * k * base.n != n:
            print(f"bench_rebuild: --sizes {n} is not 4,000 k^2", file=sys.stderr)
            return 2
        sim = Simulation(base if k == 1 else tile(base, k), threads=1, dt_safety=0.6)
        sim.L = np.array([[0.0, args.rate], [0.0, 0.0]])
        sim.run(300)
        reps = max(5, args.repeats * base.n // n)
        sim._rebuild()  # compiled and warm
        ms = rebuild_ms(sim, reps)
        rows.append({"particles": n, "pairs": sim.n_pairs, "rebuild_ms": ms,
                     "us_per_particle": 1e3 * ms / n})
        if args.profile:
            prof = cProfile.Profile()
            prof.enable()
            for _ in range(reps):
                sim._rebuild()
            prof.disable()
            print(f"# where a rebuild of {n} disks goes ({reps} rebuilds):")
            pstats.Stats(prof, stream=sys.stdout).sort_stats("tottime").print_stats(8)
    info = machine_info()
    if args.json:
        print(json.dumps({"machine": info, "rows": rows}))
        return 0
    print(f"machine: {info['cpu']}, {info['logical_cpus']} CPUs, numba {info['numba']}, "
          f"load average {info['loadavg']}")
    print(f"  {'disks':>8} {'pairs':>8} {'ms per rebuild':>15} {'us per disk':>12}")
    for r in rows:
        print(f"  {r['particles']:>8,} {r['pairs']:>8,} {r['rebuild_ms']:>15.3f} "
              f"{r['us_per_particle']:>12.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
