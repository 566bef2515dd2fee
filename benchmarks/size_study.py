"""The sample-size study: how much one case's numbers scatter from sample to sample at each size.

    voidfabric study --cases Dr62:0.25 --seeds 5 --particles 4000 --out DIR4000
    voidfabric study --cases Dr62:0.25 --seeds 5 --particles 16000 --out DIR16000
    python benchmarks/size_study.py --case Dr62:0.25 DIR1000 DIR4000 DIR16000 [--json FILE]

Reads each study folder's report (``report/study.json``; ``voidfabric study --report-only``
writes it) and prints, per size, for N_L, HSL E_0 and k, and the largest flow strain: the
number of samples, the mean (N_L: geometric), the coefficient of variation between samples
(N_L: of ln N_L, i.e. the geometric standard deviation minus one), the half-width of the 95 %
interval of the mean relative to the mean, and the number of samples that interval would
need to reach +-10 % (+-25 % for N_L); and the mean wall-clock of one run.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from voidfabric.analysis.study import log_t_interval, t_interval

#: quantity -> (column of study.json's cases, geometric, target relative half-width)
QUANTITIES = {"N_L": ("N_L", True, 0.25), "E_0": ("E_0", False, 0.10),
              "k": ("k", False, 0.10), "gamma_0_max": ("gamma_0_max", False, 0.10)}


def _runs(folder: Path, case: str) -> list[dict[str, Any]]:
    path = folder / "report" / "study.json"
    if not path.is_file():
        raise SystemExit(f"{path}: no study report (run voidfabric study --report-only "
                         f"--out {folder})")
    if path.stat().st_size > 50_000_000:
        raise SystemExit(f"{path}: larger than 50 MB, not a study report")
    data = json.loads(path.read_text())
    return [c for c in data["cases"] if c["case"] == case and c.get("state") == "finished"]


def summarise(values: list[float], geometric: bool, target: float) -> dict[str, float]:
    """Mean, between-sample CV, relative 95 % half-width of the mean, samples for ``target``.

    Geometric quantities are summarised on ln x (the study's :func:`log_t_interval`): the
    mean is exp(mean ln x), the CV the geometric standard deviation minus one, the half-width
    exp(t s / sqrt n) - 1; the others by :func:`t_interval`."""
    x = [v for v in values if v is not None and v > 0]
    iv = (log_t_interval if geometric else t_interval)(x, 0.95)
    if iv.n < 2:
        return {"n": iv.n, "mean": iv.mean, "cv": math.nan, "half_width": math.nan,
                "n_for_target": math.nan}
    if geometric:  # iv.sd is the sd of ln x: the relative sd of the geometric mean
        cv, hw = math.exp(iv.sd) - 1.0, iv.hi / iv.mean - 1.0
        need = (1.96 * iv.sd / math.log1p(target)) ** 2
    else:
        cv, hw = iv.sd / abs(iv.mean), (iv.hi - iv.mean) / abs(iv.mean)
        need = (1.96 * cv / target) ** 2
    return {"n": iv.n, "mean": iv.mean, "cv": cv, "half_width": hw,
            "n_for_target": math.ceil(need)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path, help="study folders, one per size")
    ap.add_argument("--case", default="Dr62:0.25")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    out: dict[str, Any] = {"case": args.case, "sizes": {}}
    print(f"case {args.case}")
    print(f"{'N':>7} {'quantity':<12} {'n':>3} {'mean':>9} {'CV':>7} {'95% +-':>8} "
          f"{'n for':>6} wall s/run")
    for folder in args.folders:
        runs = _runs(folder, args.case)
        if not runs:
            print(f"{folder}: no finished run of {args.case}", file=sys.stderr)
            continue
        size = int(runs[0]["n_particles"])
        walls = [r["wall_s"] for r in runs if r.get("wall_s")]
        wall = sum(walls) / len(walls) if walls else math.nan
        row: dict[str, Any] = {"folder": folder.name, "runs": len(runs), "wall_s": wall,
                               "seeds": sorted(r["seed"] for r in runs)}
        for q, (col, geo, target) in QUANTITIES.items():
            res = summarise([r.get(col) for r in runs], geo, target)
            res["values"] = [r.get(col) for r in runs]
            row[q] = res
            print(f"{size:>7} {q:<12} {res['n']:>3} {res['mean']:>9.4g} {res['cv']:>7.3f} "
                  f"{res['half_width']:>8.3f} {res['n_for_target']:>6}  {wall:>8.0f}")
        out["sizes"][str(size)] = row
    if args.json:
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
