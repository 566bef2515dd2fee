"""The science-regression table: a guard on the numbers the study reports.

:data:`CASES` are small (1,000 disks), three independently prepared samples each, one loose and
one dense case at one CSR, run a few cycles past initial liquefaction at the package's default
protocol. :func:`measure` runs (or resumes) them into a folder and returns per case and
quantity (:data:`QUANTITIES`) the mean over the seeds and its 95 % t interval (N_L on the log
scale, as the study reports it). :func:`compare` holds a measurement against a stored table
(``tests/data/science_regression.json``): a quantity whose seed mean differs from the stored
one by more than two samples of the same science do is a change of the science. A deliberate
protocol change re-bases the table in the same commit (:func:`write_table`) and says so in
the CHANGELOG; an accidental one fails the check.

Why a two-sample test. Another machine (numba builds the kernels for its CPU) or a change
of the order of summation gives other seeds' runs of the same science: a new sample, with a
scatter of its own. Its mean falls outside the stored mean's interval for about one
quantity in ten by chance alone (with three seeds a side), so of twelve quantities usually
one; a rerun of the same bits always matches. So :func:`compare` tests the difference of
the two means against both samples' scatter (Welch), at a false-alarm rate of
:data:`ALPHA` for the whole table (Bonferroni over its quantities).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["ALPHA", "CASES", "LOG_SCALE", "QUANTITIES", "Deviation", "compare", "measure",
           "read_table", "write_table"]

#: (sample, CSR) of the guarded cases
CASES: tuple[tuple[str, float], ...] = (("Dr46", 0.18), ("Dr74", 0.35))
#: seeds per case
SEEDS = 3
#: run settings shared by the cases (the rest are the preset's defaults)
OVERRIDES: dict[str, Any] = {"particles": 1000, "post_cycles": 5}
#: false-alarm rate of :func:`compare` over the whole table: the chance that a measurement
#: of the same science is flagged somewhere
ALPHA = 0.05
#: quantities whose interval is on the log scale (geometric mean)
LOG_SCALE = frozenset({"N_L"})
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
    """A guarded quantity whose measured seed mean differs from the stored one: ``measured``
    lies outside [lo, hi], the band around the stored mean that a measurement of the same
    science reaches (or the stored interval, where the measurement has no scatter)."""

    case: str
    quantity: str
    measured: float
    lo: float
    hi: float

    def __str__(self) -> str:
        return (f"{self.case} {self.quantity} ({QUANTITIES.get(self.quantity, '')}): "
                f"{self.measured:.5g} outside [{self.lo:.5g}, {self.hi:.5g}], the band of the "
                "stored seed mean that the same science reaches")


def _scale(q: str, iv: dict[str, float]) -> tuple[float, float, int] | None:
    """(centre, seed standard deviation, n) of an interval on its own scale (the log for
    :data:`LOG_SCALE`), from its mean, t interval and seed count; None without a scatter."""
    from scipy import stats

    n = int(iv.get("n", 0) or 0)
    mean, lo, hi = (float(iv.get(k, math.nan)) for k in ("mean", "lo", "hi"))
    if n < 2 or not all(math.isfinite(v) for v in (mean, lo, hi)):
        return None
    if q in LOG_SCALE:
        if min(mean, lo, hi) <= 0:
            return None
        mean, lo, hi = math.log(mean), math.log(lo), math.log(hi)
    sd = 0.5 * (hi - lo) * math.sqrt(n) / float(stats.t.ppf(0.975, n - 1))
    return mean, sd, n


def _band(q: str, stored: dict[str, float], measured: dict[str, float], alpha: float
          ) -> tuple[float, float]:
    """The values of the measured mean that a Welch test at ``alpha`` (two-sided) accepts as
    the stored mean's, on the quantity's own scale; the stored interval where either side
    has no scatter."""
    from scipy import stats

    a, b = _scale(q, stored), _scale(q, measured)
    if a is None or b is None:
        lo, hi = stored["lo"], stored["hi"]
        if not (math.isfinite(lo) and math.isfinite(hi)):
            lo = hi = stored["mean"]
        return lo, hi
    (c1, s1, n1), (_, s2, n2) = a, b
    v1, v2 = s1 * s1 / n1, s2 * s2 / n2
    se = math.sqrt(v1 + v2)
    if se == 0.0:
        lo = hi = c1
    else:
        dof = (v1 + v2) ** 2 / (v1 * v1 / (n1 - 1) + v2 * v2 / (n2 - 1))
        h = float(stats.t.ppf(1.0 - alpha / 2, dof)) * se
        lo, hi = c1 - h, c1 + h
    if q in LOG_SCALE:
        return math.exp(lo), math.exp(hi)
    return lo, hi


def compare(measured: dict[str, dict[str, dict[str, float]]],
            stored: dict[str, dict[str, dict[str, float]]],
            alpha: float = ALPHA) -> list[Deviation]:
    """Every stored (case, quantity) whose measured seed mean differs from the stored one
    (Welch's two-sample t test of the two seed samples, the whole table at false-alarm rate
    ``alpha``), or that is missing or not finite where the stored one is."""
    pairs = sum(len(qs) for qs in stored.values())
    out = []
    for case, quantities in stored.items():
        for q, iv in quantities.items():
            got = (measured.get(case) or {}).get(q, {})
            m = float(got.get("mean", math.nan))
            lo, hi = _band(q, iv, got, alpha / max(pairs, 1))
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
