"""Statistics across the cases of a study (the study's Table 1): pure functions on tables.

A study is many runs, one per case (sample, CSR) and sample seed. :func:`case_tables` turns one
run's :class:`~voidfabric.analysis.summary.RunAnalysis` into five small tables (pandas
DataFrames, SI units, strains as fractions); :func:`concat_tables` stacks them over runs. Every
other function here takes those tables and returns tables or small result objects, so the
statistics are testable without any run:

* ``cases`` -- one row per run: ``case`` (``Dr62:0.25``), ``sample``, ``dr`` (fraction),
  ``csr``, ``seed``, ``liquefied``, ``N_L`` (continuous cycles to initial liquefaction; NaN if
  not liquefied), ``N_reached`` (cycles completed), ``cycle_limit`` (``test.max_cycles``),
  ``E_d_liq``, ``A_d_liq``, ``Z_cons`` (at the end of consolidation), ``Z_liq``,
  ``gamma_0_max``, the run's own HSL ``E_0``, ``k``, ``E_0_se``, ``k_se``, ``hsl_n``, ``hsl_r2``;
* ``jamming`` -- the jamming points: ``abs_A_d``, ``E_d``;  (these four tables also carry the
  case columns and ``run``, the run's folder name)
* ``flow`` -- the post-liquefaction half cycles: ``A_d_at_unloading`` (signed), ``gamma_0``;
* ``trajectory`` -- E_d and A_d against ``N_post`` = N - N_L (thinned);
* ``stages`` -- the gamma shape ``a`` and scale ``b`` of e_d / E_d at the stages of :data:`STAGES`.

Spread over seeds is a mean with a two-sided t interval (:func:`t_interval`; 95 % by default):
mean +- t_{0.975, n-1} s / sqrt(n); one seed gives the value with no interval.

Cross-case findings:

* :func:`resistance_curve` / :func:`fit_resistance` -- CSR against N_L per density; a case that
  did not liquefy within its cycle limit is kept as censored (N_L > N_reached), never dropped;
  the fit CSR = A N_L^(-b) (least squares in log-log over the liquefied cases) and the CSR that
  liquefies in 15 cycles;
* :func:`hsl_uniqueness` -- separate HSLs per CSR against one pooled line: the extra-sum-of-
  squares F-test F = [(RSS_pooled - RSS_sep) / (2g - 2)] / [RSS_sep / (n - 2g)] with g groups and
  n points, p = P(F_{2g-2, n-2g} > F); a large p means one line serves every CSR;
* :func:`density_lines` -- the pooled HSL per density, and E_0 against Dr;
* :func:`flow_strain_fits` / :func:`largest_flow_strains` -- gamma_0 against |A_d| at unloading
  per density and sign of A_d (all CSRs together), and the largest gamma_0 per case and density;
* :func:`case_spread`, :func:`stage_spread` -- per case means and intervals over seeds;
* :func:`validate_reference` / :func:`compare_reference` -- published values side by side with
  the measured ones and their ratio.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from .._json import to_plain
from ..errors import ConfigError
from .fits import HSLFit, fit_flow_strain, fit_hsl
from .summary import config_value

__all__ = [
    "CASE_QUANTITIES",
    "SAMPLE_QUANTITIES",
    "STAGES",
    "Interval",
    "Resistance",
    "Uniqueness",
    "case_key",
    "case_spread",
    "case_tables",
    "compare_reference",
    "concat_tables",
    "density_lines",
    "duplicate_runs",
    "fit_resistance",
    "flow_strain_fits",
    "hsl_uniqueness",
    "largest_flow_strains",
    "measured_values",
    "resistance_curve",
    "stage_key",
    "stage_spread",
    "t_interval",
    "validate_reference",
]

#: the fabric stages of a run, in time order: key -> label
STAGES: dict[str, str] = {
    "start": "start of shearing",
    "before": "before initial liquefaction",
    "liquefaction": "at initial liquefaction",
    "jammed": "post-liquefaction, jammed",
    "flowing": "post-liquefaction, flowing",
}

#: the per-case numbers a reference file may state (with their meaning and unit)
CASE_QUANTITIES: dict[str, str] = {
    "N_L": "cycles to initial liquefaction (-)",
    "E_d_liq": "E_d at initial liquefaction (-)",
    "A_d_liq": "A_d at initial liquefaction (-)",
    "Z_cons": "Z at the end of consolidation (-)",
    "Z_liq": "Z at initial liquefaction (-)",
    "E_0": "HSL intercept E_0 of the case (-)",
    "k": "HSL slope k of the case (-)",
    "gamma_0_max": "largest flow strain gamma_0 (fraction)",
    **{f"{p}_{s}": f"gamma {'shape a' if p == 'a' else 'scale b'} of e_d/E_d, {lab} (-)"
       for s, lab in STAGES.items() for p in ("a", "b")},
}

#: the per-density numbers a reference file may state
SAMPLE_QUANTITIES: dict[str, str] = {
    "E_0": "pooled HSL intercept E_0 of the density (-)",
    "k": "pooled HSL slope k of the density (-)",
    "gamma_0_max": "largest flow strain gamma_0 of the density (fraction)",
    "CSR_15": "CSR that liquefies in 15 cycles (-)",
    "e_max": "maximum void ratio of the engine's own e_max compaction (-)",
    "e_min": "minimum void ratio of the engine's own e_min compaction (-)",
}

_KEYS = ["case", "sample", "dr", "csr", "seed"]


def case_key(sample: str, csr: float) -> str:
    """The case's name in tables and reference files, as ``--cases`` writes it: ``Dr62:0.25``."""
    return f"{sample}:{float(csr):g}"


def stage_key(label: str) -> str | None:
    """The :data:`STAGES` key of a stage label of :func:`analysis.summary.analyze` (None if the
    label is not one of them, e.g. 'last snapshot')."""
    s = label.lower()
    if s.startswith("start"):
        return "start"
    if s.startswith("before"):
        return "before"
    if s.startswith("initial liquefaction") or s.startswith("at initial"):
        return "liquefaction"
    if "jammed" in s:
        return "jammed"
    if "flow" in s:
        return "flowing"
    return None


def _num(v: Any) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return math.nan
    return f


# ------------------------------------------------------------------------------------------
# one run -> tables
# ------------------------------------------------------------------------------------------
def _software_text(sw: dict[str, Any]) -> str | None:
    """``voidfabric 0.1.0, engine <fingerprint>, commit <hash>`` (``+changes`` where the
    checkout had uncommitted ones) from a run's software record; None without one."""
    if not sw:
        return None
    text = f"voidfabric {sw.get('voidfabric', '?')}, engine {sw.get('engine', '?')}"
    if sw.get("commit"):
        text += f", commit {sw['commit']}" + ("+changes" if sw.get("dirty") else "")
    return text


def _case_identity(a: Any) -> dict[str, Any]:
    """The key columns of a run's rows: case, sample, dr, csr and seed from its config."""
    cfg = a.config or {}
    sample = str(config_value(cfg, "sample", "name", default=a.sample))
    dr = _num(config_value(cfg, "sample", "target_dr", default=math.nan))
    csr = _num(config_value(cfg, "test", "csr", default=math.nan))
    seed = int(config_value(cfg, "sample", "seed", default=0) or 0)
    return {"case": case_key(sample, csr), "sample": sample, "dr": dr, "csr": csr, "seed": seed}


def _column(s: pd.DataFrame, name: str) -> np.ndarray:
    """A series column as floats; empty where the series lacks it or has no records."""
    return s[name].to_numpy(dtype=float) if name in s.columns and len(s) else np.empty(0)


def _run_figures(a: Any, n_col: np.ndarray, g0: np.ndarray, consolidation_Z: float | None,
                 wall_s: float) -> dict[str, Any]:
    """The measured numbers of one run in the cases table: its state, liquefaction, flow
    strains and HSL fit (``n_col``: the series' cycle count N, ``g0``: the flow strains)."""
    cfg = a.config or {}
    liq = a.events.liquefaction
    z = _column(a.series, "Z")
    z_cons = _num(consolidation_Z) if consolidation_Z is not None else (
        float(z[0]) if z.size else math.nan)
    n_reached = float(np.nanmax(n_col)) if n_col.size and np.isfinite(n_col).any() else 0.0
    g0_fin = g0[np.isfinite(g0)]
    hsl: HSLFit = a.hsl
    return {
        "run": a.label, "path": a.path, "state": str(a.status.get("state", "?")),
        "wall_s": _num(wall_s if math.isfinite(_num(wall_s))
                       else a.status.get("wall_elapsed", math.nan)),
        "n_particles": config_value(cfg, "sample", "n_particles"),
        "liquefied": liq is not None,
        "N_L": float(n_col[liq.index]) if liq is not None and n_col.size else math.nan,
        "liq_cycle": liq.cycle if liq is not None else None,
        "N_reached": n_reached,
        "cycle_limit": _num(config_value(cfg, "test", "max_cycles", default=math.nan)),
        "E_d_liq": liq.E_d if liq is not None else math.nan,
        "A_d_liq": liq.A_d if liq is not None else math.nan,
        "Z_cons": z_cons,
        "Z_liq": liq.Z if liq is not None else math.nan,
        "gamma_0_max": float(g0_fin.max()) if g0_fin.size else math.nan,
        "post_half_cycles": int(len(g0)),
        "E_0": hsl.E_0, "k": hsl.k, "E_0_se": hsl.E_0_se, "k_se": hsl.k_se,
        "hsl_n": hsl.n_points, "hsl_r2": hsl.r2,
        "hsl_accuracy": a.classification.accuracy,
    }


def _preparation_figures(preparation: dict[str, Any] | None) -> dict[str, Any]:
    """The consolidated state, the engine's limits and the software of a preparation record
    (NaN or None where it lacks them)."""
    prep = preparation or {}
    cons = prep.get("consolidated") or {}
    sw = prep.get("software") if isinstance(prep.get("software"), dict) else {}
    return {
        "e_cons": _num(cons.get("e", prep.get("e_final"))),
        "dr_achieved": _num(cons.get("dr", prep.get("dr_final"))),
        "Z_nr_cons": _num(cons.get("Z_no_rattlers")),
        "a_c_cons": _num(cons.get("a_c")),
        "E_d_cons": _num(cons.get("E_d")),
        "A_d_cons": _num(cons.get("A_d")),
        "e_max_engine": _num(prep.get("e_max")),
        "e_min_engine": _num(prep.get("e_min")),
        "software": _software_text(sw),
    }


def _jamming_table(ev: Any) -> pd.DataFrame:
    """|A_d| and E_d of every jamming point."""
    jf = ev.jamming_frame()
    return pd.DataFrame({
        "abs_A_d": np.abs(jf["A_d"].to_numpy(dtype=float)) if len(jf) else np.empty(0),
        "E_d": jf["E_d"].to_numpy(dtype=float) if len(jf) else np.empty(0)})


def _flow_table(hc: pd.DataFrame, g0: np.ndarray) -> pd.DataFrame:
    """A_d at unloading and the flow strain of every half cycle where both are finite."""
    flow = pd.DataFrame({
        "A_d_at_unloading": hc["A_d_at_unloading"].to_numpy(dtype=float) if len(hc)
        else np.empty(0),
        "gamma_0": g0})
    return flow[np.isfinite(flow["gamma_0"]) & np.isfinite(flow["A_d_at_unloading"])]


def _trajectory_table(s: pd.DataFrame, liq: Any, n_col: np.ndarray, max_points: int
                      ) -> pd.DataFrame:
    """E_d and A_d against the cycles since liquefaction, thinned to about ``max_points``
    records with the liquefaction record kept; empty for a run that did not liquefy."""
    if liq is None or not len(s):
        return pd.DataFrame({"N_post": [], "E_d": [], "A_d": []})
    step = max(1, math.ceil(len(s) / max_points))
    idx = np.union1d(np.arange(0, len(s), step), [liq.index])
    return pd.DataFrame({"N_post": n_col[idx] - n_col[liq.index],
                         "E_d": s["E_d"].to_numpy(dtype=float)[idx],
                         "A_d": s["A_d"].to_numpy(dtype=float)[idx]})


def _stages_table(stages: Any) -> pd.DataFrame:
    """The gamma fit (a, b, n), Z and N of every fabric stage of :data:`STAGES`."""
    st_rows = []
    for st in stages:
        k = stage_key(st.label)
        if k is None:
            continue
        st_rows.append({"stage": k, "a": st.gamma_fit.a, "b": st.gamma_fit.b,
                        "n": st.gamma_fit.n, "Z": st.Z, "N": st.cycles})
    return pd.DataFrame(st_rows, columns=["stage", "a", "b", "n", "Z", "N"])


def case_tables(analysis: Any, *, consolidation_Z: float | None = None, wall_s: float = math.nan,
                max_points: int = 600, preparation: dict[str, Any] | None = None
                ) -> dict[str, pd.DataFrame]:
    """The five study tables (module docstring) of one run's RunAnalysis.

    ``preparation``: the run's preparation record (``preparation.json``); its measured
    consolidated state gives ``e_cons`` and ``dr_achieved`` (Dr from the achieved void ratio and
    the limits the target was stated with, beside the nominal ``dr``), ``Z_nr_cons`` (Z
    without rattlers), ``a_c_cons`` (contact-normal anisotropy), ``E_d_cons`` and
    ``A_d_cons``; NaN where the record lacks them.
    ``consolidation_Z``: Z at the end of consolidation when known from the preparation record;
    else the first record's Z (the consolidated state :func:`analyze` keeps before shearing).
    ``max_points`` thins the trajectory table (every k-th record, the liquefaction record kept).
    """
    a = analysis
    key = _case_identity(a)
    s = a.series
    ev = a.events
    n_col = _column(s, "N")
    hc = ev.half_cycles_frame()
    g0 = hc["gamma_0"].to_numpy(dtype=float) if len(hc) else np.empty(0)
    row = {**key, **_run_figures(a, n_col, g0, consolidation_Z, wall_s),
           **_preparation_figures(preparation)}
    out = {"cases": pd.DataFrame([row])}
    for name, df in (("jamming", _jamming_table(ev)), ("flow", _flow_table(hc, g0)),
                     ("trajectory", _trajectory_table(s, ev.liquefaction, n_col, max_points)),
                     ("stages", _stages_table(a.stages))):
        df = df.reset_index(drop=True)
        for i, (kk, v) in enumerate({**key, "run": a.label}.items()):
            df.insert(i, kk, v)
        out[name] = df
    return out


TABLES = ("cases", "jamming", "flow", "trajectory", "stages")


def concat_tables(parts: Iterable[dict[str, pd.DataFrame]]) -> dict[str, pd.DataFrame]:
    """Stack the tables of many runs (each a :func:`case_tables` result)."""
    parts = list(parts)
    out = {}
    for name in TABLES:
        frames = [p[name] for p in parts if name in p and len(p[name])]
        out[name] = (pd.concat(frames, ignore_index=True) if frames
                     else pd.DataFrame(columns=_KEYS))
    return out


# ------------------------------------------------------------------------------------------
# spread over seeds
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Interval:
    """Mean of n values with a two-sided t confidence interval [lo, hi] (NaN bounds if n < 2)."""

    mean: float
    lo: float
    hi: float
    n: int
    sd: float = math.nan
    confidence: float = 0.95

    @property
    def half_width(self) -> float:
        """(hi - lo) / 2."""
        return 0.5 * (self.hi - self.lo)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict (NaN as None)."""
        return to_plain({"mean": self.mean, "lo": self.lo, "hi": self.hi, "n": self.n,
                      "sd": self.sd, "confidence": self.confidence})


def t_interval(values: Any, confidence: float = 0.95) -> Interval:
    """Mean and t interval of the finite ``values``: mean +- t_{(1+c)/2, n-1} s / sqrt(n)."""
    x = np.asarray(values, dtype=float).ravel()
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return Interval(math.nan, math.nan, math.nan, 0, math.nan, confidence)
    m = float(x.mean())
    if n == 1:
        return Interval(m, math.nan, math.nan, 1, math.nan, confidence)
    sd = float(x.std(ddof=1))
    h = float(stats.t.ppf(0.5 + confidence / 2, n - 1)) * sd / math.sqrt(n)
    return Interval(m, m - h, m + h, n, sd, confidence)


def log_t_interval(values: Any, confidence: float = 0.95) -> Interval:
    """Geometric mean and interval of the finite positive ``values``: the t interval of their
    logarithms, mapped back (``exp``). For counts that scatter by factors (N_L): the
    interval stays positive and is symmetric on a log axis; ``sd`` is that of the logs."""
    x = np.asarray(values, dtype=float).ravel()
    x = x[np.isfinite(x) & (x > 0)]
    iv = t_interval(np.log(x), confidence)
    if iv.n == 1:  # the value itself, not exp(log(value)) with its rounding
        return Interval(float(x[0]), math.nan, math.nan, 1, math.nan, confidence)
    return Interval(math.exp(iv.mean) if iv.n else math.nan,
                    math.exp(iv.lo) if math.isfinite(iv.lo) else math.nan,
                    math.exp(iv.hi) if math.isfinite(iv.hi) else math.nan, iv.n, iv.sd,
                    confidence)


#: columns whose spread over seeds is taken on the log scale (:func:`log_t_interval`)
LOG_SCALE = ("N_L",)


def _spread(df: pd.DataFrame, by: Sequence[str], columns: Sequence[str],
            confidence: float) -> pd.DataFrame:
    """Per group: n_seeds and for each column its mean, lo, hi, n (``col``, ``col_lo`` ...)."""
    rows = []
    if not len(df):
        return pd.DataFrame(columns=[*by, "n_seeds"])
    for keys, g in df.groupby(list(by), sort=True, dropna=False):
        keys = keys if isinstance(keys, tuple) else (keys,)
        r: dict[str, Any] = dict(zip(by, keys, strict=True))
        r["n_seeds"] = len(g)  # runs (one per seed; see duplicate_runs)
        for c in columns:
            interval = log_t_interval if c in LOG_SCALE else t_interval
            iv = interval(g[c].to_numpy(dtype=float) if c in g else [], confidence)
            r[c], r[f"{c}_lo"], r[f"{c}_hi"], r[f"{c}_n"] = iv.mean, iv.lo, iv.hi, iv.n
        rows.append(r)
    return pd.DataFrame(rows)


def duplicate_runs(cases: pd.DataFrame) -> list[str]:
    """One line per (case, seed) found in more than one run folder: those runs are not
    independent samples, yet every statistic counts each of them."""
    out = []
    for (case, seed), g in cases.groupby(["case", "seed"], sort=True):
        if len(g) > 1:
            names = ", ".join(str(x) for x in g.get("run", pd.Series(["?"] * len(g))))
            out.append(f"{case} seed {seed} is in {len(g)} run folders ({names}): "
                       f"counted as {len(g)} samples")
    return out


_CASE_COLS = ("N_L", "E_d_liq", "A_d_liq", "Z_cons", "Z_liq", "gamma_0_max", "E_0", "k",
              "hsl_n", "wall_s", "e_cons", "dr_achieved", "Z_nr_cons", "a_c_cons", "E_d_cons",
              "A_d_cons", "e_max_engine", "e_min_engine")


def case_spread(cases: pd.DataFrame, confidence: float = 0.95) -> pd.DataFrame:
    """Per case (sample, dr, csr): mean and t interval over its seeds of the per-run numbers
    (N_L over the liquefied seeds only, geometric: :func:`log_t_interval`), ``n_seeds``,
    ``n_liquefied`` and ``N_reached_max``."""
    out = _spread(cases, ["case", "sample", "dr", "csr"], _CASE_COLS, confidence)
    if not len(out):
        return out
    g = cases.groupby("case")
    out["n_liquefied"] = out["case"].map(g["liquefied"].sum()).astype(int)
    out["N_reached_max"] = out["case"].map(g["N_reached"].max())
    out["cycle_limit"] = out["case"].map(g["cycle_limit"].max())
    return out.sort_values(["dr", "csr"]).reset_index(drop=True)


def stage_spread(stages: pd.DataFrame, confidence: float = 0.95) -> pd.DataFrame:
    """Per case and stage: mean and t interval over seeds of the gamma shape a and scale b;
    rows in the order of :data:`STAGES`."""
    if not len(stages):
        return pd.DataFrame(columns=["case", "sample", "dr", "csr", "stage", "n_seeds", "a",
                                     "b"])
    out = _spread(stages, ["case", "sample", "dr", "csr", "stage"], ("a", "b"), confidence)
    order = {k: i for i, k in enumerate(STAGES)}
    out["_o"] = out["stage"].map(order)
    return out.sort_values(["dr", "csr", "_o"]).drop(columns="_o").reset_index(drop=True)


# ------------------------------------------------------------------------------------------
# liquefaction resistance
# ------------------------------------------------------------------------------------------
def resistance_curve(cases: pd.DataFrame, confidence: float = 0.95) -> pd.DataFrame:
    """CSR against N_L per case: ``N_L`` geometric mean and interval over the liquefied seeds
    (:func:`log_t_interval`),
    ``n_seeds``, ``n_liquefied``, ``censored`` (some seed did not liquefy) and ``N_bound``
    (the most cycles a non-liquefied seed reached: N_L > N_bound for it; NaN if all liquefied).
    """
    rows = []
    for (case, sample, dr, csr), g in cases.groupby(["case", "sample", "dr", "csr"]):
        liq = g[g["liquefied"].astype(bool)]
        iv = log_t_interval(liq["N_L"], confidence)
        notl = g[~g["liquefied"].astype(bool)]
        rows.append({"case": case, "sample": sample, "dr": dr, "csr": csr,
                     "n_seeds": int(len(g)), "n_liquefied": int(len(liq)),
                     "N_L": iv.mean, "N_L_lo": iv.lo, "N_L_hi": iv.hi,
                     "censored": bool(len(notl)),
                     "N_bound": float(notl["N_reached"].max()) if len(notl) else math.nan,
                     "cycle_limit": float(g["cycle_limit"].max())})
    cols = ["case", "sample", "dr", "csr", "n_seeds", "n_liquefied", "N_L", "N_L_lo", "N_L_hi",
            "censored", "N_bound", "cycle_limit"]
    return pd.DataFrame(rows, columns=cols).sort_values(["dr", "csr"]).reset_index(drop=True)


@dataclass(frozen=True)
class Resistance:
    """CSR = A N_L^(-b) for one density with ``CSR_15`` the CSR that liquefies in 15 cycles.

    Fitted as log N_L = alpha + beta log CSR by least squares over every liquefied run of the
    density (the CSR is set, N_L is what scatters: seeds are replicate points), so
    b = -1 / beta and A = exp(-alpha / beta). ``n`` is the number of cases (CSRs), ``n_runs``
    the number of runs fitted; the intervals (``b_lo``, ``b_hi``, ``CSR_15_lo``,
    ``CSR_15_hi``, at ``confidence``) use the t distribution with ``n_runs - 2`` degrees of
    freedom (b by the delta method, CSR_15 by inverting the confidence band of the line) and
    are NaN without residual degrees of freedom. ``few_points`` flags a fit from fewer than
    four runs or fewer than three CSRs, whose line and R^2 say little. NaN with fewer than
    two CSRs.
    """

    sample: str
    dr: float
    A: float
    b: float
    n: int
    r2: float
    CSR_15: float
    n_runs: int = 0
    b_lo: float = math.nan
    b_hi: float = math.nan
    CSR_15_lo: float = math.nan
    CSR_15_hi: float = math.nan
    confidence: float = 0.95

    @property
    def few_points(self) -> bool:
        """Fewer than four runs or fewer than three CSRs behind the fit."""
        return self.n_runs < 4 or self.n < 3

    def csr_at(self, N: Any) -> np.ndarray:
        """CSR on the fitted curve at N cycles."""
        return self.A * np.asarray(N, dtype=float) ** (-self.b)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict."""
        return to_plain({**self.__dict__, "few_points": self.few_points})


def _inverse_band(alpha: float, beta: float, x: np.ndarray, s: float, t: float, y0: float,
                  ) -> tuple[float, float]:
    """The x range where the confidence band of the mean of y = alpha + beta x contains
    ``y0`` (searched on a fine grid one unit of x beyond the data); NaN bounds when the band
    leaves the grid (the interval is unbounded there)."""
    n = x.size
    xm, sxx = float(x.mean()), float(((x - x.mean()) ** 2).sum())
    grid = np.linspace(x.min() - 1.0, x.max() + 1.0, 4001)
    half = t * s * np.sqrt(1.0 / n + (grid - xm) ** 2 / sxx)
    inside = np.abs(alpha + beta * grid - y0) <= half
    if not inside.any():
        return math.nan, math.nan
    idx = np.flatnonzero(inside)
    lo = math.nan if idx[0] == 0 else float(grid[idx[0]])
    hi = math.nan if idx[-1] == grid.size - 1 else float(grid[idx[-1]])
    return lo, hi


def fit_resistance(cases: pd.DataFrame, confidence: float = 0.95) -> list[Resistance]:
    """:class:`Resistance` per density from the per-run ``cases`` table (its liquefied runs:
    ``sample``, ``dr``, ``csr``, ``liquefied``, ``N_L``)."""
    out = []
    nan = math.nan
    for (sample, dr), g in cases.groupby(["sample", "dr"], sort=False):
        liq = g[g["liquefied"].astype(bool)]
        liq = liq[np.isfinite(liq["N_L"].to_numpy(dtype=float)) & (liq["N_L"] > 0)]
        x = np.log(liq["csr"].to_numpy(dtype=float))
        y = np.log(liq["N_L"].to_numpy(dtype=float))
        n_csr = int(liq["csr"].nunique())
        if n_csr < 2:
            out.append(Resistance(str(sample), float(dr), nan, nan, n_csr, nan, nan,
                                  int(len(liq)), confidence=confidence))
            continue
        beta, alpha = np.polyfit(x, y, 1)
        yhat = alpha + beta * x
        ss_tot = float(((y - y.mean()) ** 2).sum())
        ss_res = float(((y - yhat) ** 2).sum())
        r2 = 1 - ss_res / ss_tot if ss_tot > 0 else nan
        if beta >= 0:  # N_L does not fall with CSR: no resistance curve
            out.append(Resistance(str(sample), float(dr), nan, nan, n_csr, r2, nan,
                                  int(len(liq)), confidence=confidence))
            continue
        b = -1.0 / beta
        A = math.exp(-alpha / beta)
        csr15 = A * 15.0 ** (-b)
        b_lo = b_hi = c_lo = c_hi = nan
        dof = len(liq) - 2
        if dof > 0:
            s = math.sqrt(ss_res / dof)
            sxx = float(((x - x.mean()) ** 2).sum())
            t = float(stats.t.ppf(0.5 + confidence / 2, dof))
            se_b = (s / math.sqrt(sxx)) / beta ** 2
            b_lo, b_hi = b - t * se_b, b + t * se_b
            lo, hi = _inverse_band(float(alpha), float(beta), x, s, t, math.log(15.0))
            # beta < 0: the larger log CSR bound belongs to the smaller N side
            c_lo = math.exp(lo) if math.isfinite(lo) else nan
            c_hi = math.exp(hi) if math.isfinite(hi) else nan
        out.append(Resistance(str(sample), float(dr), A, b, n_csr, r2, csr15, int(len(liq)),
                              b_lo, b_hi, c_lo, c_hi, confidence))
    return sorted(out, key=lambda r: r.dr)


# ------------------------------------------------------------------------------------------
# hardening state lines
# ------------------------------------------------------------------------------------------
def _rss(f: HSLFit) -> float:
    return f.n_points * f.rms_residual ** 2 if f.valid else math.nan


@dataclass
class Uniqueness:
    """Separate HSLs per group (CSR) against one pooled line (the module docstring's F-test).

    ``groups`` maps the group value to its fit (groups with fewer than 2 distinct |A_d| are
    left out of both models and listed in ``left_out``); ``F`` and ``p`` are NaN when the test
    has no degrees of freedom (fewer than 2 groups, or n <= 2 g) or both models fit exactly.
    """

    groups: dict[float, HSLFit]
    pooled: HSLFit
    rss_separate: float
    rss_pooled: float
    df1: int
    df2: int
    F: float
    p: float
    left_out: list[float] = field(default_factory=list)

    @property
    def unique(self) -> bool | None:
        """p >= 0.05 (one line serves every group); None when untestable."""
        return None if not math.isfinite(self.p) else bool(self.p >= 0.05)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict."""
        return to_plain({"groups": [{"csr": g, **f.to_dict()} for g, f in self.groups.items()],
                      "pooled": self.pooled.to_dict(), "rss_separate": self.rss_separate,
                      "rss_pooled": self.rss_pooled, "df1": self.df1, "df2": self.df2,
                      "F": self.F, "p": self.p, "unique": self.unique,
                      "left_out": self.left_out})


def hsl_uniqueness(jamming: pd.DataFrame, by: str = "csr") -> Uniqueness:
    """The F-test of one HSL for the groups ``by`` of a jamming table (columns ``abs_A_d``,
    ``E_d`` and ``by``; all seeds of a group pooled into it)."""
    d = jamming[np.isfinite(jamming["abs_A_d"].to_numpy(dtype=float))
                & np.isfinite(jamming["E_d"].to_numpy(dtype=float))]
    groups: dict[float, HSLFit] = {}
    left_out: list[float] = []
    kept = []
    for gv, g in d.groupby(by, sort=True):
        f = fit_hsl(g["abs_A_d"].to_numpy(), g["E_d"].to_numpy())
        if f.valid:
            groups[float(gv)] = f
            kept.append(g)
        else:
            left_out.append(float(gv))
    if kept:
        pool = pd.concat(kept)
        pooled = fit_hsl(pool["abs_A_d"].to_numpy(), pool["E_d"].to_numpy())
    else:
        pooled = fit_hsl(d["abs_A_d"].to_numpy(), d["E_d"].to_numpy())
    g_n = len(groups)
    n = sum(f.n_points for f in groups.values())
    rss_s = float(sum(_rss(f) for f in groups.values())) if groups else math.nan
    rss_p = _rss(pooled) if groups else math.nan
    df1, df2 = 2 * g_n - 2, n - 2 * g_n
    F = p = math.nan
    if g_n >= 2 and df2 > 0 and math.isfinite(rss_p):
        extra = max(rss_p - rss_s, 0.0)
        scale = max(1.0, rss_p)
        if rss_s > 1e-14 * scale:
            F = (extra / df1) / (rss_s / df2)
            p = float(stats.f.sf(F, df1, df2))
        elif extra <= 1e-14 * scale:  # every line exact and identical
            F, p = 0.0, 1.0
        else:  # exact separate lines that differ
            F, p = math.inf, 0.0
    return Uniqueness(groups, pooled, rss_s, rss_p, df1, df2, F, p, left_out)


def density_lines(jamming: pd.DataFrame, confidence: float = 0.95, *,
                  n_permutations: int = 9999, seed: int = 0) -> pd.DataFrame:
    """Per density: the pooled HSL over its CSRs and seeds (E_0, k, their standard errors, R^2,
    points), the run-level spread of the line (``E_0_lo``/``E_0_hi``, ``k_lo``/``k_hi``: the t
    interval over the density's runs of each run's own E_0 and k, ``n_runs``) and two tests of
    one line across its CSRs: the point-wise F-test (F, p, df1, df2), which takes every
    jamming point as independent, and the run-level permutation test
    (:func:`~voidfabric.analysis.resampling.hsl_permutation_test`: ``p_perm``, ``min_p_perm``,
    ``perm_exact``), which takes each run as the unit and so accounts for the scatter between
    samples. Without a ``run`` column every point counts as its own run."""
    from .resampling import hsl_permutation_test

    rows = []
    for (sample, dr), g in jamming.groupby(["sample", "dr"], sort=True):
        u = hsl_uniqueness(g)
        f = u.pooled
        if "run" not in g.columns:
            g = g.assign(run=np.arange(len(g)).astype(str))
        perm = hsl_permutation_test(g, n_permutations=n_permutations, seed=seed)
        per_run = [fit_hsl(r["abs_A_d"].to_numpy(), r["E_d"].to_numpy())
                   for _, r in g.groupby("run", sort=True)]
        e0 = t_interval([p.E_0 for p in per_run if p.valid], confidence)
        kk = t_interval([p.k for p in per_run if p.valid], confidence)
        rows.append({"sample": sample, "dr": dr, "E_0": f.E_0, "E_0_se": f.E_0_se, "k": f.k,
                     "k_se": f.k_se, "r2": f.r2, "n_points": f.n_points,
                     "n_csr": len(u.groups), "F": u.F, "p": u.p, "df1": u.df1, "df2": u.df2,
                     "n_runs": e0.n, "E_0_lo": e0.lo, "E_0_hi": e0.hi, "k_lo": kk.lo,
                     "k_hi": kk.hi, "p_perm": perm.p, "min_p_perm": perm.min_p,
                     "perm_exact": perm.exact})
    cols = ["sample", "dr", "E_0", "E_0_se", "k", "k_se", "r2", "n_points", "n_csr", "F", "p",
            "df1", "df2", "n_runs", "E_0_lo", "E_0_hi", "k_lo", "k_hi", "p_perm", "min_p_perm",
            "perm_exact"]
    return pd.DataFrame(rows, columns=cols).sort_values("dr").reset_index(drop=True)


def e0_against_dr(lines: pd.DataFrame) -> dict[str, float]:
    """E_0 = c0 + c1 Dr over the densities of :func:`density_lines` (Dr as a fraction):
    ``c0``, ``c1``, ``c1_se`` (NaN with fewer than 3 densities), ``n``, ``dr_basis``. Dr is
    the achieved relative density (column ``dr_achieved``, the mean over the density's runs)
    where every density has one, else the nominal ``dr``."""
    d = lines[np.isfinite(lines["E_0"].to_numpy(dtype=float))]
    basis = "dr"
    if "dr_achieved" in d.columns and len(d) and np.isfinite(
            d["dr_achieved"].to_numpy(dtype=float)).all():
        basis = "dr_achieved"
    x, y = d[basis].to_numpy(dtype=float), d["E_0"].to_numpy(dtype=float)
    if len(d) < 2 or np.ptp(x) == 0:
        return {"c0": math.nan, "c1": math.nan, "c1_se": math.nan, "n": int(len(d)),
                "dr_basis": basis}
    r = stats.linregress(x, y)
    return {"c0": float(r.intercept), "c1": float(r.slope),
            "c1_se": float(r.stderr) if len(d) > 2 else math.nan, "n": int(len(d)),
            "dr_basis": basis}


# ------------------------------------------------------------------------------------------
# flow strains
# ------------------------------------------------------------------------------------------
def flow_strain_fits(flow: pd.DataFrame) -> pd.DataFrame:
    """gamma_0 = c0 + c1 |A_d| at unloading per density and sign of A_d (all CSRs and seeds of
    the density together): ``sample``, ``dr``, ``sign``, ``c0``, ``c1``, ``r2``, ``n_points``."""
    rows = []
    for (sample, dr), g in flow.groupby(["sample", "dr"], sort=True):
        for sign, f in fit_flow_strain(g, model="linear").items():
            rows.append({"sample": sample, "dr": dr, "sign": sign, "c0": f.params["c0"],
                         "c1": f.params["c1"], "r2": f.r2, "n_points": f.n_points})
    return pd.DataFrame(rows, columns=["sample", "dr", "sign", "c0", "c1", "r2", "n_points"])


def largest_flow_strains(cases: pd.DataFrame, confidence: float = 0.95
                         ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The largest gamma_0 per case (mean and interval over seeds of each seed's largest) and
    per density (the largest over its cases and seeds, and the case it came from)."""
    per_case = _spread(cases, ["case", "sample", "dr", "csr"], ("gamma_0_max",), confidence)
    rows = []
    for (sample, dr), g in cases.groupby(["sample", "dr"], sort=True):
        v = g["gamma_0_max"].to_numpy(dtype=float)
        if np.isfinite(v).any():
            i = int(np.nanargmax(v))
            rows.append({"sample": sample, "dr": dr, "gamma_0_max": float(v[i]),
                         "case": g["case"].iloc[i], "seed": int(g["seed"].iloc[i])})
        else:
            rows.append({"sample": sample, "dr": dr, "gamma_0_max": math.nan, "case": None,
                         "seed": None})
    per_density = pd.DataFrame(rows, columns=["sample", "dr", "gamma_0_max", "case", "seed"])
    return per_case, per_density


# ------------------------------------------------------------------------------------------
# reference values
# ------------------------------------------------------------------------------------------
def validate_reference(data: dict[str, Any], source: str = "reference") -> dict[str, dict]:
    """Check a parsed reference file: top-level tables named by case (``"Dr62:0.25"``) or by
    density (``"Dr62"``), each mapping a quantity of :data:`CASE_QUANTITIES` (cases) or
    :data:`SAMPLE_QUANTITIES` (densities) to a number. Returns ``{name: {quantity: value}}``.
    Raises ConfigError naming the file, table and key."""
    out: dict[str, dict] = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected tables of published values")
    for name, table in data.items():
        is_case = ":" in str(name)
        if is_case:
            sample, _, csr = str(name).partition(":")
            try:
                name = case_key(sample, float(csr))
            except ValueError:
                raise ConfigError(f"{source}: [{name!r}]: CSR {csr!r} is not a number"
                                  ) from None
        allowed = CASE_QUANTITIES if is_case else SAMPLE_QUANTITIES
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: {name!r} must be a table like [\"Dr62:0.25\"] "
                              f"(a case) or [Dr62] (a density)")
        vals = {}
        for q, v in table.items():
            if q not in allowed:
                raise ConfigError(f"{source}: [{name}] {q}: unknown quantity; choose from "
                                  f"{', '.join(allowed)}")
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"{source}: [{name}] {q} = {v!r}: must be a finite number")
            vals[q] = float(v)
        out[str(name)] = vals
    return out


def measured_values(spread: pd.DataFrame, stages: pd.DataFrame, lines: pd.DataFrame,
                    largest: pd.DataFrame, resistance: Sequence[Resistance],
                    cases: pd.DataFrame | None = None
                    ) -> dict[str, dict[str, dict[str, float]]]:
    """{case or density name: {quantity: {"mean", "lo", "hi"}}}: the measured counterparts of
    every reference quantity (from :func:`case_spread`, :func:`stage_spread`,
    :func:`density_lines`, :func:`largest_flow_strains`'s per-density table and
    :func:`fit_resistance`)."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for _, r in spread.iterrows():
        d = out.setdefault(r["case"], {})
        for q in ("N_L", "E_d_liq", "A_d_liq", "Z_cons", "Z_liq", "E_0", "k", "gamma_0_max"):
            d[q] = {"mean": r[q], "lo": r[f"{q}_lo"], "hi": r[f"{q}_hi"]}
    for _, r in stages.iterrows():
        d = out.setdefault(r["case"], {})
        for p in ("a", "b"):
            d[f"{p}_{r['stage']}"] = {"mean": r[p], "lo": r[f"{p}_lo"], "hi": r[f"{p}_hi"]}
    nan = math.nan
    for _, r in lines.iterrows():
        d = out.setdefault(r["sample"], {})
        d["E_0"] = {"mean": r["E_0"], "lo": r.get("E_0_lo", nan), "hi": r.get("E_0_hi", nan)}
        d["k"] = {"mean": r["k"], "lo": r.get("k_lo", nan), "hi": r.get("k_hi", nan)}
    for _, r in largest.iterrows():
        out.setdefault(r["sample"], {})["gamma_0_max"] = {"mean": r["gamma_0_max"], "lo": nan,
                                                         "hi": nan}
    for res in resistance:
        out.setdefault(res.sample, {})["CSR_15"] = {"mean": res.CSR_15, "lo": res.CSR_15_lo,
                                                    "hi": res.CSR_15_hi}
    if cases is not None and len(cases):
        for sample, g in cases.groupby("sample"):
            for q in ("e_max", "e_min"):
                col = f"{q}_engine"
                if col in g.columns:
                    # one value per sample seed (the CSRs of a seed share the limits)
                    per_seed = g.groupby("seed")[col].first()
                    iv = t_interval(per_seed.to_numpy(dtype=float))
                    out.setdefault(sample, {})[q] = {"mean": iv.mean, "lo": iv.lo,
                                                     "hi": iv.hi}
    return out


def compare_reference(measured: dict[str, dict[str, dict[str, float]]],
                      reference: dict[str, dict[str, float]]) -> pd.DataFrame:
    """One row per reference value: ``name`` (case or density), ``quantity``, ``reference``,
    ``measured`` (mean), ``lo``, ``hi`` (its interval), ``ratio`` = measured / reference (NaN
    where nothing was measured or the reference is 0)."""
    rows = []
    for name, vals in reference.items():
        for q, ref in vals.items():
            m = measured.get(name, {}).get(q, {})
            mv = _num(m.get("mean", math.nan))
            rows.append({"name": name, "quantity": q, "reference": ref, "measured": mv,
                         "lo": _num(m.get("lo", math.nan)), "hi": _num(m.get("hi", math.nan)),
                         "ratio": mv / ref if ref != 0 and math.isfinite(mv) else math.nan})
    return pd.DataFrame(rows, columns=["name", "quantity", "reference", "measured", "lo", "hi",
                                       "ratio"])
