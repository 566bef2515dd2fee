"""Timestep-factor study: the same case at several ``dt_safety`` factors and seeds.

Usage::

    python benchmarks/dt_factor_study.py OUT [--factors 0.3,0.45,0.6,0.8] [--seeds 1,2,3]
        [--quick] [--sample Dr62] [--csr 0.25]

Each run is ``voidfabric run`` with ``[numerics] dt_safety = factor`` (the automatic timestep is
``factor x`` the critical estimate) into ``OUT/f{factor}_s{seed}``, then ``voidfabric report``
(``--no-pdf --no-snapshots``). Resumable: a run whose report exists is skipped, an unfinished
run folder is resumed (``voidfabric resume``). The table printed at the end (and written to
``OUT/dt_factor_table.md``) has, per run, the cycles to initial liquefaction, the HSL E_0, k,
R^2, the flow strains gamma_0 of the post-liquefaction half cycles, and the largest relative
energy-balance error of the records where the series has it; then, per factor, the mean and
the spread (max - min) over seeds, to compare with the spread at the current factor.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path


def _run(cmd: list[str]) -> int:
    print("#", " ".join(cmd), flush=True)
    return subprocess.run(cmd).returncode


def run_one(out: Path, factor: float, seed: int, args) -> Path:
    """Run (or resume) one case and report it; returns the run folder."""
    folder = out / f"f{factor:g}_s{seed}"
    summary = folder / "report" / "summary.json"
    if summary.exists():
        return folder
    cli = [sys.executable, "-m", "voidfabric.cli"]
    status = folder / "status.json"
    if status.exists():
        state = json.loads(status.read_text()).get("state")
        if state != "finished":
            _run([*cli, "resume", str(folder), "--no-progress"])
    else:
        cfg = out / f"f{factor:g}{'_quick' if args.quick else ''}.toml"
        preset = 'preset = "quick"\n' if args.quick else ""
        cfg.write_text(f"{preset}[numerics]\ndt_safety = {factor!r}\n")
        cmd = [*cli, "run", "--config", str(cfg), "--seed", str(seed), "--out", str(folder),
               "--no-progress"]
        if args.sample:
            cmd += ["--sample", args.sample]
        if args.csr is not None:
            cmd += ["--csr", str(args.csr)]
        _run(cmd)
    if status.exists():
        _run([*cli, "report", str(folder), "--no-pdf", "--no-snapshots",
              "--out", str(folder / "report")])
    return folder


def _energy_error(folder: Path) -> float:
    """Largest |energy residual| / energy turnover over the records (NaN if not recorded)."""
    try:
        from voidfabric.store import load_run

        s = load_run(folder).series
    except Exception:  # noqa: BLE001 - an unreadable run just has no figure
        return math.nan
    if "energy_residual" not in s.columns or "work_on_cell" not in s.columns:
        return math.nan
    turnover = s["work_on_cell"].abs().clip(lower=1e-300)
    return float((s["energy_residual"].abs() / turnover).max())


def row(folder: Path, factor: float, seed: int) -> dict:
    path = folder / "report" / "summary.json"
    if not path.exists():
        return {"factor": factor, "seed": seed, "missing": True}
    s = json.loads(path.read_text())
    hsl = s.get("hsl") or {}
    flows = [f.get("gamma_0") for f in s.get("flow_strains") or [] if f.get("post_cycle", -1) >= 0]
    return {"factor": factor, "seed": seed, "missing": False,
            "N_liq": s.get("cycles_to_liquefaction"),
            "E_0": hsl.get("E_0"), "k": hsl.get("k"), "R2": hsl.get("r2"),
            "n_jamming": hsl.get("n"), "flow_gamma_0": flows,
            "energy_error": _energy_error(folder)}


def _f(v, spec=".4g") -> str:
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def table(rows: list[dict]) -> str:
    lines = ["| dt factor | seed | N to liq. | E_0 | k | R^2 | jamming pts | flow gamma_0 per "
             "half cycle (%) | energy error |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["missing"]:
            lines.append(f"| {r['factor']:g} | {r['seed']} | not finished | | | | | | |")
            continue
        flows = " ".join(_f(100 * g, ".2f") for g in r["flow_gamma_0"] if g is not None)
        jam = "–" if r["n_jamming"] is None else str(r["n_jamming"])
        lines.append(f"| {r['factor']:g} | {r['seed']} | {_f(r['N_liq'])} | {_f(r['E_0'])} | "
                     f"{_f(r['k'])} | {_f(r['R2'])} | {jam} | {flows} | "
                     f"{_f(r['energy_error'], '.2e')} |")
    lines += ["", "| dt factor | runs | N to liq. mean (spread) | E_0 mean (spread) | "
              "k mean (spread) |", "|---|---|---|---|---|"]
    for factor in sorted({r["factor"] for r in rows}):
        done = [r for r in rows if r["factor"] == factor and not r["missing"]]

        def stat(key, done=done):
            v = [r[key] for r in done if r[key] is not None and math.isfinite(r[key])]
            if not v:
                return "–"
            return f"{_f(sum(v) / len(v))} ({_f(max(v) - min(v))})"

        lines.append(f"| {factor:g} | {len(done)} | {stat('N_liq')} | {stat('E_0')} | "
                     f"{stat('k')} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--factors", default="0.3,0.45,0.6,0.8")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--quick", action="store_true", help="the quick case (voidfabric run --quick)")
    ap.add_argument("--sample", default=None)
    ap.add_argument("--csr", type=float, default=None)
    ap.add_argument("--table-only", action="store_true", help="print the table of what exists")
    args = ap.parse_args(argv)
    factors = [float(v) for v in args.factors.split(",")]
    seeds = [int(v) for v in args.seeds.split(",")]
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.table_only:  # seed by seed, so that a first look at every factor comes early
        for seed in seeds:
            for factor in factors:
                run_one(args.out, factor, seed, args)
    rows = [row(args.out / f"f{factor:g}_s{seed}", factor, seed)
            for factor in factors for seed in seeds]
    text = table(rows)
    (args.out / "dt_factor_table.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
