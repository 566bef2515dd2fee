"""e_max and e_min at the same time against one after the other: wall-clock of the limits.

Runs :func:`voidfabric.protocols.prepare.void_ratio_limits` without the cache, back to back in
one process, in each mode:

* ``together``: the two compactions at the same time, one engine thread each (the one left
  alone then takes the automatic thread count): what ``threads=None`` does on two CPUs;
* ``apart``: one after the other, the automatic thread count (the schedule before);
* ``apart1``: one after the other on one thread (what a sweep worker with one core does).

The results must be the same bits in every mode (checked and printed); wall-clock depends on
the machine and its load, printed with it. Usage::

    python benchmarks/bench_limits.py                       # default case, together,apart
    python benchmarks/bench_limits.py --n 1000 --modes together,apart,apart1
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

from bench_prepare import machine  # the same one-line description of the machine

from voidfabric.config import RunConfig
from voidfabric.protocols import prepare as prep

MODES: dict[str, tuple[bool, int | None]] = {"together": (True, None), "apart": (False, None),
                                             "apart1": (False, 1)}


def one(n: int, seed: int, mode: str) -> dict[str, Any]:
    together, threads = MODES[mode]
    cfg = RunConfig.from_preset(**{"sample.n_particles": n, "sample.seed": seed,
                                   "numerics.threads": threads})
    old = prep.CONCURRENT_LIMITS
    prep.CONCURRENT_LIMITS = together
    try:
        t0 = time.perf_counter()
        lim = prep.void_ratio_limits(cfg, use_cache=False)
        wall = time.perf_counter() - t0
    finally:
        prep.CONCURRENT_LIMITS = old
    return {"mode": mode, "wall_s": wall, "e_max": lim.e_max, "e_min": lim.e_min,
            "steps_e_max": lim.e_max_compaction.steps, "steps_e_min": lim.e_min_compaction.steps,
            "emax": lim.e_max_compaction.to_dict(), "emin": lim.e_min_compaction.to_dict()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4000, help="disks (default 4000: default case)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--modes", default="together,apart")
    ap.add_argument("--json", default=None, help="also write the results to this file")
    args = ap.parse_args(argv)
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    bad = [m for m in modes if m not in MODES]
    if bad:
        ap.error(f"unknown mode(s) {bad}: expected some of {list(MODES)}")
    rows = []
    for m in modes:
        before = machine()
        r = one(args.n, args.seed, m)
        r["machine_before"], r["machine_after"] = before, machine()
        rows.append(r)
        print(f"{m:<9} {r['wall_s']:8.1f} s   e_max {r['e_max']:.6f} ({r['steps_e_max']} steps)"
              f"   e_min {r['e_min']:.6f} ({r['steps_e_min']} steps)   [{before}]", flush=True)
    same = all(r["emax"] == rows[0]["emax"] and r["emin"] == rows[0]["emin"] for r in rows)
    print(f"N = {args.n}, seed {args.seed}: the same bits in every mode: {same}")
    if len(rows) > 1:
        base = rows[0]["wall_s"]
        print("wall relative to " + rows[0]["mode"] + ": "
              + ", ".join(f"{r['mode']} {r['wall_s'] / base:.2f}" for r in rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"n": args.n, "seed": args.seed, "same_bits": same,
                       "rows": [{k: v for k, v in r.items() if k not in ("emax", "emin")}
                                for r in rows]}, f, indent=1)
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
