"""The science-regression table: a guard on the numbers the study reports.

:data:`CASES` are small (1,000 disks), three independently prepared samples each, one loose and
one dense case at one CSR, run a few cycles past initial liquefaction at the package's default
protocol. :func:`measure` runs (or resumes) them into a folder and returns per case and
quantity (:data:`QUANTITIES`) the mean over the seeds and its 95 % t interval (N_L on the log
scale, as the study reports it). :func:`compare` holds a measurement against a stored table
(``tests/data/science_regression.json``): a quantity whose seed mean leaves the stored interval
is a change of the science. A deliberate protocol change re-bases the table in the same commit
(:func:`write_table`) and says so in the CHANGELOG; an accidental one fails the check.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["CASES", "QUANTITIES", "Deviation", "compare", "measure", "read_table",
           "write_table"]

#: (sample, CSR) of the guarded cases
CASES: tuple[tuple[str, float], ...] = (("Dr46", 0.18), ("Dr74", 0.35))
#: seeds per case
SEEDS = 3
#: run settings shared by the cases (the rest are the preset's defaults)
OVERRIDES: dict[str, Any] = {"particles": 1000, "post_cycles": 5}
#: the guarded quantities: column of the study's case table -> description
QUANTITIES: dict[str, str] = {
    "N_L": "cycles to initial liquefaction (geometric mean)",
    "E_d_liq": "E_d at initial liquefaction",
    "A_d_liq": "A_d at initial liquefaction",
    "E_0": "HSL intercept E_0",
    "k": "HSL slope k",
    "gamma_0_max": "largest flow strain gamma_0 (fraction)",
}


def measure(out: str | Path, *, workers: int | None = None, progress: bool = False
            ) -> dict[str, dict[str, dict[str, float]]]:
    """Run or resume :data:`CASES` x :data:`SEEDS` into ``out`` (a study folder) and return
    ``{case: {quantity: {"mean", "lo", "hi", "n"}}}``."""
    from ..analysis.study import case_spread
    from ..study import collect_cases
    from ..sweep import Case, run_sweep

    cases = [Case(s, c, seed) for s, c in CASES for seed in range(1, SEEDS + 1)]
    res = run_sweep(cases, out, workers=workers, overrides=dict(OVERRIDES), progress=progress,
                    compare=False, title="science regression")
    if res.failed:
        raise RuntimeError(f"science regression: {len(res.failed)} case(s) failed: "
                           + "; ".join(f"{r.case}: {r.reason}" for r in res.failed))
    names = {c.name for c in cases}
    tables, problems = collect_cases(out, only=sorted(names))
    found = set(tables["cases"]["run"]) if len(tables["cases"]) else set()
    if found != names:
        raise RuntimeError("science regression: not analysed: "
                           + ", ".join(sorted(names - found))
                           + (f" ({'; '.join(problems)})" if problems else ""))
    sp = case_spread(tables["cases"])
    out_table: dict[str, dict[str, dict[str, float]]] = {}
    for r in sp.to_dict("records"):
        out_table[r["case"]] = {q: {"mean": _f(r[q]), "lo": _f(r[f"{q}_lo"]),
                                    "hi": _f(r[f"{q}_hi"]), "n": int(r[f"{q}_n"])}
                                for q in QUANTITIES}
    return out_table


def _f(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


@dataclass(frozen=True)
class Deviation:
    """A guarded quantity whose measured seed mean left the stored interval."""

    case: str
    quantity: str
    measured: float
    lo: float
    hi: float

    def __str__(self) -> str:
        return (f"{self.case} {self.quantity} ({QUANTITIES.get(self.quantity, '')}): "
                f"{self.measured:.5g} outside the stored interval [{self.lo:.5g}, {self.hi:.5g}]")


def compare(measured: dict[str, dict[str, dict[str, float]]],
            stored: dict[str, dict[str, dict[str, float]]]) -> list[Deviation]:
    """Every stored (case, quantity) whose measured mean lies outside its stored [lo, hi]
    (or that is missing or not finite where the stored one is)."""
    out = []
    for case, quantities in stored.items():
        for q, iv in quantities.items():
            m = (measured.get(case) or {}).get(q, {}).get("mean", math.nan)
            lo, hi = iv["lo"], iv["hi"]
            if not (math.isfinite(lo) and math.isfinite(hi)):
                lo = hi = iv["mean"]
            if not (math.isfinite(m) and lo <= m <= hi):
                out.append(Deviation(case, q, m, lo, hi))
    return out


def read_table(path: str | Path) -> dict[str, dict[str, dict[str, float]]]:
    """The stored table (JSON: ``{"cases": {case: {quantity: {mean, lo, hi, n}}}, ...}``)."""
    data = json.loads(Path(path).read_text(encoding="utf-8"))
    return {c: {q: {k: (math.nan if v is None else v) for k, v in iv.items()}
                for q, iv in qs.items()} for c, qs in data["cases"].items()}


def write_table(path: str | Path, measured: dict[str, dict[str, dict[str, float]]],
                note: str) -> None:
    """Store ``measured`` as the table, with ``note`` (what protocol, why re-based)."""
    from .._json import to_plain

    doc = {"note": note, "cases_run": [f"{s}:{c:g}" for s, c in CASES], "seeds": SEEDS,
           "overrides": OVERRIDES, "cases": to_plain(measured)}
    Path(path).write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n", encoding="utf-8")
