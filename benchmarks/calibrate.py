"""The calibration screen: Dr46's cycles to initial liquefaction at its three CSRs, with the
parameters the publication does not state varied one (or two) at a time.

    python benchmarks/calibrate.py run --out DIR [--variants NAME,...] [--workers 2]
    python benchmarks/calibrate.py table --out DIR [--json FILE]

``run`` shears every (variant, CSR, seed) to initial liquefaction (no post-liquefaction
cycles, a 600-cycle limit; a seed that does not liquefy is reported as N_L > cycles reached)
into ``DIR/<variant>_Dr46_<CSR>_s<seed>``; a finished folder is read back, a stopped one
resumed. ``table`` prints the sensitivity table (markdown) of what is in DIR: per variant the
sample state at the start of shearing and N_L per CSR (each seed, and the geometric mean of
the liquefied seeds), against the published 345 / 46 / 16.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

#: the published cycles to initial liquefaction of the Dr46 sample per CSR
PUBLISHED = {0.16: 345.0, 0.18: 46.0, 0.20: 16.0}
PUB_LIMITS = {"sample.e_max": 0.272, "sample.e_min": 0.178}
BASE = {"sample.n_particles": 1000, "test.post_cycles": 0, "test.max_cycles": 600,
        "numerics.threads": 1, "checkpoint_every": 60.0}

#: variant name -> (overrides, seeds): "pub" variants state the publication's e_max, e_min;
#: "own" ones use the engine's (the package's default); the rest is the package's defaults
#: (shearing friction 0.5, local damping 0.02, I = 1e-3)
VARIANTS: dict[str, tuple[dict[str, Any], tuple[int, ...]]] = {
    "pub": (PUB_LIMITS, (1, 2, 3)),
    "pub-damp0.1": ({**PUB_LIMITS, "material.local_damping": 0.1}, (1,)),
    "pub-damp0.2": ({**PUB_LIMITS, "material.local_damping": 0.2}, (1,)),
    "pub-damp0.7": ({**PUB_LIMITS, "material.local_damping": 0.7}, (1,)),
    "pub-mu0.8": ({**PUB_LIMITS, "material.friction": 0.8}, (1,)),
    "pub-mu1.0": ({**PUB_LIMITS, "material.friction": 1.0}, (1,)),
    "pub-rate0.5": ({**PUB_LIMITS, "test.rate_factor": 0.5}, (1,)),
    "pub-mu0.8damp0.2": ({**PUB_LIMITS, "material.friction": 0.8,
                          "material.local_damping": 0.2}, (1,)),
    "pub-mu1.0damp0.2": ({**PUB_LIMITS, "material.friction": 1.0,
                          "material.local_damping": 0.2}, (1,)),
    "own": ({}, (1, 2, 3)),
    "own-damp0.2": ({"material.local_damping": 0.2}, (1,)),
    "own-mu0.8": ({"material.friction": 0.8}, (1, 2, 3)),
    "own-mu0.8damp0.05": ({"material.friction": 0.8, "material.local_damping": 0.05},
                          (1, 2, 3)),
    "own-mu0.8damp0.2": ({"material.friction": 0.8, "material.local_damping": 0.2}, (1,)),
    "own-mu0.8damp0.1": ({"material.friction": 0.8, "material.local_damping": 0.1},
                         (1, 2, 3)),
    "own-mu0.65damp0.2": ({"material.friction": 0.65, "material.local_damping": 0.2},
                          (1, 2, 3)),
    # the protocol itself (every seed at seed 1's limits, e within 0.001), and a weaker twin
    "published": ({"protocol": "published"}, (1, 2, 3, 4, 5)),
    "published-damp0.02": ({"protocol": "published", "material.local_damping": 0.02},
                           (1, 2, 3, 4, 5)),
    # the same with the coordination fixed too (two-target preparation, Z within 0.01)
    "published-Z3.08": ({"protocol": "published", "sample.target_Z": 3.08,
                         "sample.Z_tolerance": 0.01}, (1, 2, 3, 4, 5)),
}
CSRS = (0.16, 0.18, 0.20)


def _name(v: str, csr: float, seed: int, n: int) -> str:
    return f"{v}_Dr46_{csr:g}_s{seed}" + ("" if n == BASE["sample.n_particles"] else f"_N{n}")


def jobs(names: list[str], n: int = 1000, seeds: tuple[int, ...] | None = None,
         max_cycles: int | None = None, csrs: tuple[float, ...] = CSRS
         ) -> list[dict[str, Any]]:
    """The runs of the variants ``names`` at ``n`` disks (``seeds``: instead of the
    variant's own), the highest CSR first (the shortest runs: an interrupted screen has
    every seed of the CSRs it reached)."""
    out = []
    for v in names:
        ov, own_seeds = VARIANTS[v]
        for csr in sorted(csrs, reverse=True):
            for seed in seeds or own_seeds:
                job_ov = {**BASE, **ov, "sample.seed": seed, "sample.n_particles": n}
                if max_cycles is not None:
                    job_ov["test.max_cycles"] = max_cycles
                out.append({"name": _name(v, csr, seed, n), "variant": v, "csr": csr,
                            "seed": seed, "overrides": job_ov})
    return out


def one(job: dict[str, Any], out: str) -> dict[str, Any]:
    """Run, resume or read back one job; never raises."""
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    import warnings

    warnings.simplefilter("ignore")
    from voidfabric.config import RunConfig
    from voidfabric.protocols import run_test

    folder = Path(out) / job["name"]
    t0 = time.time()
    try:
        status = folder / "status.json"
        st = json.loads(status.read_text()) if status.is_file() else {}
        if st.get("state") != "finished":
            if folder.is_dir() and (folder / "config.json").is_file():
                run_test(None, out=folder, resume=True)
            else:
                ov = dict(job["overrides"])
                cfg = RunConfig.from_preset("Dr46", job["csr"],
                                            protocol=ov.pop("protocol", "voidfabric"), **ov)
                run_test(cfg, out=folder)
        return {"name": job["name"], "state": "finished", "wall_s": time.time() - t0}
    except Exception as exc:  # one failed job must not stop the screen
        return {"name": job["name"], "state": "error", "error": f"{type(exc).__name__}: {exc}"}


def read(folder: Path) -> dict[str, Any] | None:
    """N_L (continuous), cycles reached and the consolidated state of one finished job."""
    from voidfabric.analysis.study import case_tables
    from voidfabric.analysis.summary import analyze
    from voidfabric.store import load_run

    if not (folder / "status.json").is_file():
        return None
    st = json.loads((folder / "status.json").read_text())
    if st.get("state") != "finished":
        return None
    run = load_run(folder)
    t = case_tables(analyze(run, describe=False), preparation=run.preparation)["cases"]
    r = t.iloc[0].to_dict()
    return {"N_L": r["N_L"], "liquefied": bool(r["liquefied"]), "N_reached": r["N_reached"],
            "e": r["e_cons"], "Z": r["Z_cons"], "Z_nr": r["Z_nr_cons"],
            "dr": r["dr_achieved"], "wall_s": st.get("wall_elapsed")}


def table(out: Path, n: int = 1000, seeds: tuple[int, ...] | None = None
          ) -> tuple[str, dict[str, Any]]:
    rows, data = [], {}
    for v, (ov, own_seeds) in VARIANTS.items():
        var_seeds = seeds or own_seeds
        per_csr, state = {}, None
        for csr in CSRS:
            vals = []
            for seed in var_seeds:
                r = read(out / _name(v, csr, seed, n))
                if r is None:
                    vals.append(None)
                    continue
                state = state or r
                vals.append(r)
            per_csr[csr] = vals
        if state is None:
            continue
        cells = []
        for csr in CSRS:
            vals = [r for r in per_csr[csr] if r is not None]
            liq = [r["N_L"] for r in vals if r["liquefied"]]
            gm = math.exp(sum(math.log(x) for x in liq) / len(liq)) if liq else math.nan
            txt = " / ".join(f"{r['N_L']:.3g}" if r["liquefied"] else f"> {r['N_reached']:.0f}"
                             for r in vals)
            if len(vals) > 1 and liq:
                txt += f" (geo. mean {gm:.3g})"
            cells.append(txt or "–")
            data.setdefault(v, {})[f"{csr:g}"] = {
                "N_L": [r["N_L"] if r["liquefied"] else None for r in vals],
                "N_reached": [r["N_reached"] for r in vals], "geometric_mean": gm}
        limits = "published" if "sample.e_max" in ov else "engine"
        if "protocol" in ov:
            from voidfabric.config import PROTOCOLS

            ov = {**PROTOCOLS[ov["protocol"]], **ov}
        mat = {k.split(".")[1]: x for k, x in ov.items()
               if k.startswith(("material", "test", "sample.limits_seed",
                                "sample.e_tolerance", "sample.target_Z", "sample.Z_tol"))}
        data[v]["state"] = {"e": state["e"], "Z": state["Z"], "Z_no_rattlers": state["Z_nr"],
                            "limits": limits, "changed": mat, "seeds": list(var_seeds)}
        changed = ", ".join(f"{k} {x:g}" for k, x in mat.items()) or "defaults"
        rows.append(f"| {v} | {limits} | {changed} | {state['e']:.4f} | {state['Z']:.2f} | "
                    + " | ".join(cells) + " |")
    head = ("| variant | e_max, e_min | changed | e | Z | N_L at CSR 0.16 | 0.18 | 0.20 |\n"
            "|---|---|---|---|---|---|---|---|\n"
            f"| published | | | | | {PUBLISHED[0.16]:g} | {PUBLISHED[0.18]:g} | "
            f"{PUBLISHED[0.20]:g} |\n")
    return head + "\n".join(rows) + "\n", data


def per_seed(out: Path, variant: str, n: int, seeds: tuple[int, ...]) -> tuple[str, list]:
    """One row per seed of ``variant``: its state at the start of shearing (from its first
    finished run) and N_L per CSR; then the rank correlation of N_L with Z per CSR."""
    from scipy import stats

    rows, data = [], []
    for seed in seeds:
        rs = {csr: read(out / _name(variant, csr, seed, n)) for csr in CSRS}
        st = next((r for r in rs.values() if r is not None), None)
        if st is None:
            continue
        cells = [("–" if r is None else f"{r['N_L']:.3g}" if r["liquefied"]
                  else f"> {r['N_reached']:.0f}") for r in (rs[c] for c in CSRS)]
        rows.append(f"| {seed} | {st['e']:.4f} | {st['Z']:.3f} | {st['Z_nr']:.3f} | "
                    + " | ".join(cells) + " |")
        data.append({"seed": seed, "e": st["e"], "Z": st["Z"], "Z_no_rattlers": st["Z_nr"],
                     "N_L": {f"{c:g}": (None if rs[c] is None else
                                        rs[c]["N_L"] if rs[c]["liquefied"] else None)
                             for c in CSRS},
                     "N_reached": {f"{c:g}": None if rs[c] is None else rs[c]["N_reached"]
                                   for c in CSRS}})
    corr = []
    for c in CSRS:
        pts = [(d["Z"], d["N_reached"][f"{c:g}"]) for d in data
               if d["N_reached"][f"{c:g}"] is not None]
        if len(pts) >= 3:
            rho, p = stats.spearmanr([z for z, _ in pts], [x for _, x in pts])
            corr.append(f"CSR {c:g}: Spearman rho(Z, N) = {rho:.2f} (p = {p:.2g}, "
                        f"{len(pts)} seeds)")
    head = ("| seed | e | Z | Z without rattlers | N_L at CSR 0.16 | 0.18 | 0.20 |\n"
            "|---|---|---|---|---|---|---|\n")
    return head + "\n".join(rows) + "\n\n" + "\n".join(corr) + "\n", data


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--out", required=True)
    r.add_argument("--variants", default=",".join(VARIANTS))
    r.add_argument("--workers", type=int, default=2)
    r.add_argument("--max-cycles", type=int, default=None,
                   help="cycle limit of each run (default 600)")
    r.add_argument("--csrs", default=None, help="e.g. 0.2,0.18 (default: all three)")
    for p in (r, t := sub.add_parser("table")):
        p.add_argument("--particles", type=int, default=1000)
        p.add_argument("--seeds", default=None, help="e.g. 1,2,3 (default: the variant's)")
    t.add_argument("--out", required=True)
    t.add_argument("--json", default=None)
    t.add_argument("--per-seed", default=None, metavar="VARIANT",
                   help="one row per seed of VARIANT (its state and N_L) instead")
    args = ap.parse_args()
    out = Path(args.out)
    seeds = tuple(int(x) for x in args.seeds.split(",")) if args.seeds else None
    if args.cmd == "run":
        csrs = tuple(float(x) for x in args.csrs.split(",")) if args.csrs else CSRS
        todo = jobs([v for v in args.variants.split(",") if v], args.particles, seeds,
                    args.max_cycles, csrs)
        out.mkdir(parents=True, exist_ok=True)
        with ProcessPoolExecutor(args.workers) as ex:
            for res in ex.map(one, todo, [str(out)] * len(todo)):
                print(json.dumps(res), flush=True)
        return 0
    if args.per_seed:
        md, rows = per_seed(out, args.per_seed, args.particles,
                            seeds or VARIANTS[args.per_seed][1])
        print(md)
        if args.json:
            Path(args.json).write_text(json.dumps(rows, indent=1, default=str) + "\n")
        return 0
    md, data = table(out, args.particles, seeds)
    print(md)
    if args.json:
        Path(args.json).write_text(json.dumps(data, indent=1, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
