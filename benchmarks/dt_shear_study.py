"""Shear-phase timestep study: shear one run's prepared sample again at other dt factors.

Usage::

    python benchmarks/dt_shear_study.py RUN OUT --factors 0.6,0.8
    python benchmarks/dt_shear_study.py RUN OUT --factors "" --floors 1e-4,1e-5

RUN is a finished run folder whose ``preparation.json`` names its cache entry (``cache_file``,
kept in ``$VOIDFABRIC_CACHE``). Each factor shears that very sample (the same particles,
density and fabric) with ``[numerics] dt_safety = factor`` into ``OUT/f{factor}``; only the
shearing timestep differs from RUN, so no seed or preparation difference enters the
comparison (``benchmarks/dt_factor_study.py`` runs whole cases, preparation included). Then
``voidfabric report`` each and print, per factor, the liquefaction cycle, N_L, the HSL and the
flow strains against RUN's. ``--floors`` does the same for the floor of the automatic
timestep (``[numerics] dt_floor_overlap``, at RUN's factor) into ``OUT/floor{value}``.
Resumable: a finished factor is skipped.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path


def shear(run: Path, out: Path, factor: float | None, floor: float | None = None) -> None:
    """Shear RUN's prepared sample at ``factor`` x the critical timestep (None: RUN's), with
    the timestep floor ``floor`` (None: RUN's), into ``out``."""
    from voidfabric.cache import CACHE_VERSION
    from voidfabric.config import RunConfig
    from voidfabric.io.datafile import read_data
    from voidfabric.protocols import prepare as prep
    from voidfabric.protocols import runner

    info = json.loads((run / "preparation.json").read_text())
    entry = read_data(info["cache_file"], kind="cache.prepared", versions=CACHE_VERSION)
    base = RunConfig.from_resolved(json.loads((run / "config.json").read_text()))

    # the run's own sample, sheared at the new factor (run_test re-estimates the timestep)
    given = prep.Prepared(state=dict(entry["state"]),
                          info=dict(entry["info"], sample_of=str(run)))
    over: dict = {}
    name = base.name
    if factor is not None:
        over["numerics.dt_safety"] = factor
        name += f"_shear_f{factor:g}"
    if floor is not None:
        over["numerics.dt_floor_overlap"] = floor
        name += f"_floor{floor:g}"
    cfg = base.with_overrides(**over, name=name)
    runner.run_test(cfg, out, prepared=given)


def summary(folder: Path) -> dict:
    return json.loads((folder / "report" / "summary.json").read_text())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--factors", default="0.6,0.8")
    ap.add_argument("--floors", default="", help="timestep floor overlaps (fraction of r_min)")
    args = ap.parse_args(argv)
    cli = [sys.executable, "-m", "voidfabric.cli"]
    folders = {"ref": args.run}
    todo = [(f"f{float(v):g}", float(v), "none") for v in args.factors.split(",") if v]
    todo += [(f"floor{float(v):g}", "none", float(v)) for v in args.floors.split(",") if v]
    for label, factor, floor in todo:
        folder = args.out / label
        folders[label] = folder
        if not (folder / "report" / "summary.json").exists():
            if not (folder / "status.json").exists():
                subprocess.run([sys.executable, __file__, "--_shear", str(args.run),
                                str(folder), str(factor), str(floor)], check=True)
            subprocess.run([*cli, "report", str(folder), "--no-pdf", "--out",
                            str(folder / "report")], check=True)
    ref = [f["gamma_0"] for f in summary(args.run)["flow_strains"]]
    print("| run | liq. cycle | N_L | E_0 | k | R^2 | points | accuracy | mean |diff| of gamma_0 "
          "to the reference (%) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, folder in folders.items():
        s = summary(folder)
        h = s["hsl"]
        g = [f["gamma_0"] for f in s["flow_strains"]]
        d = [abs(a - b) for a, b in zip(g, ref, strict=False) if a is not None and b is not None]
        print(f"| {name} | {s['initial_liquefaction_cycle']} | {s['cycles_to_liquefaction']:.2f}"
              f" | {h['E_0']:.4f} | {h['k']:.4f} | {h['r2']:.3f} | {h['n_points']} | "
              f"{h['accuracy']:.3f} | {100 * sum(d) / max(len(d), 1):.2f} |")
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 6 and sys.argv[1] == "--_shear":
        def _value(v: str) -> float | None:
            return None if v == "none" else float(v)

        shear(Path(sys.argv[2]), Path(sys.argv[3]), _value(sys.argv[4]), _value(sys.argv[5]))
    else:
        sys.exit(main())
