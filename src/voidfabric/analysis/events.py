"""Events of an undrained cyclic simple shear test, from its records (docs/explanation/method.md).

Everything here is a pure function of a run's series (a pandas DataFrame with the run-store
columns, SI units: ``gamma`` (-), ``tau`` and ``sigma_yy`` (Pa), ``Z`` (-), ``E_d`` (-),
``A_d`` (-), ``t`` (s), ...) and, when present, its list of events (dicts with ``kind`` in
``{"reversal", "initial_liquefaction"}`` and ``record``, ``step``, ``t``, ``gamma``, ...).

Definitions
-----------
* **Stress reversal (unloading point).** The record at which the shear direction changes. Taken
  from the run's ``reversal`` events when there are any; otherwise from the turning points of
  gamma (sign changes of the strain increment, zero increments ignored).
* **Initial liquefaction.** The first record with sigma'_v = sigma_yy below 0.5 kPa (the run's
  ``initial_liquefaction`` event when present). Its cycle number counts loading cycles from 1:
  a cycle is 0 -> +tau_cyc -> -tau_cyc -> back to the start sign, so cycle c covers reversals
  2c - 1 and 2c and ends when tau has the sign of the first loading again after reversal 2c.
* **Post-liquefaction half cycles.** Half cycle h = 1, 2, ... starts at the h-th reversal after
  initial liquefaction (its unloading point) and ends at the next reversal; half cycle 0 is the
  part of the half cycle in which liquefaction occurred, from the liquefaction record on. The
  post-liquefaction cycle number of half cycle h is ceil(h / 2).
* **Jamming transition.** The point where Z rises through Z_c = 2 (configurable), linearly
  interpolated between the two records that bracket the crossing (in t, gamma, tau, sigma_yy,
  E_d, A_d). To be robust to the noise of Z in small packings a crossing counts only when
  (a) *hysteresis*: since the start of the half cycle (or the previous accepted jamming point)
  Z has been below Z_c - band, and (b) *persistence*: Z stays at or above Z_c - band for the
  ``min_records`` records from the crossing on and over a shear strain of at least
  ``min_strain`` (either condition is waived when the half cycle's closing reversal comes first;
  a crossing that the end of the data truncates is not yet confirmed). Only the first accepted
  crossing of each post-liquefaction half cycle is the jamming point of that half cycle.
* **Flow strain gamma_0** of half cycle h: |gamma(jamming point) - gamma(unloading point)|;
  **hardening strain gamma_d**: |gamma(next reversal) - gamma(jamming point)|. NaN where the
  jamming point or the closing reversal is missing (the reason is in ``HalfCycle.note``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from .._json import to_plain
from ..errors import DataError

__all__ = [
    "LIQUEFACTION_THRESHOLD",
    "Events",
    "HalfCycle",
    "JammingPoint",
    "Liquefaction",
    "Reversal",
    "continuous_cycles",
    "cycle_numbers",
    "detect_events",
    "find_jamming",
    "find_liquefaction",
    "find_reversals",
    "liquefaction_phrase",
    "shear_mask",
]

LIQUEFACTION_THRESHOLD = 500.0
"""sigma'_v below which the sample is initially liquefied (Pa)."""

_INTERP = ("t", "gamma", "tau", "sigma_yy", "E_d", "A_d")

SHEAR_PHASE = "shear"
"""The ``phase`` of the records written while the sample is sheared (the others: before it)."""


def shear_mask(series: pd.DataFrame) -> np.ndarray:
    """Boolean mask of the shearing records (``phase`` == "shear"); all True when the series has
    no ``phase`` column or no record in that phase (a series of shearing records only)."""
    if "phase" in series.columns:
        mask = (series["phase"].astype(str) == SHEAR_PHASE).to_numpy()
        if mask.any():
            return mask
    return np.ones(len(series), dtype=bool)


@dataclass(frozen=True)
class Reversal:
    """A stress reversal (unloading point). Stresses in Pa, gamma and descriptors dimensionless.

    ``number`` counts reversals from 1 since the start of shearing; ``sign`` is +1 at +tau_cyc
    and -1 at -tau_cyc; ``index`` is the row position in the series.
    """

    number: int
    index: int
    sign: int
    t: float
    gamma: float
    tau: float
    sigma_yy: float
    Z: float
    E_d: float
    A_d: float
    post: bool = False


def liquefaction_phrase(cycles: float, cycle: int, *, digits: int = 2, tex: bool = False
                        ) -> str:
    """The one way initial liquefaction is stated in words:
    ``"initial liquefaction at N_L = 5.86 cycles (during cycle 7)"``.

    ``cycles`` is N_L, the continuous count of cycles at liquefaction (a fraction, see
    :func:`continuous_cycles`), ``cycle`` the 1-based loading cycle it happened in (see
    :func:`cycle_numbers`). The two count differently: N is linear in time between
    reversals, while a cycle begins when tau regains the sign of the first loading, which
    near liquefaction happens early in the half cycle; so N_L = 5.86 in cycle 7 is no
    contradiction, and the phrase says which number is which. ``tex`` writes N_L as
    matplotlib mathtext (figure legends). Nothing is rounded but the displayed N_L.
    """
    name = "$N_L$" if tex else "N_L"
    value = f"{cycles:.{digits}f}" if math.isfinite(cycles) else "?"
    return f"initial liquefaction at {name} = {value} cycles (during cycle {cycle})"


@dataclass(frozen=True)
class Liquefaction:
    """Initial liquefaction: the first record with sigma'_v < threshold (Pa).

    ``cycle`` is the 1-based loading cycle in which it occurred (module docstring);
    ``cycles`` the continuous number of cycles N there (:func:`continuous_cycles`: reversal k
    at N = (2k - 1) / 4, linear in time between); ``store_cycle`` the run's own
    ``cycle`` column at that record when present.
    """

    index: int
    t: float
    gamma: float
    tau: float
    sigma_yy: float
    p: float
    Z: float
    E_d: float
    A_d: float
    cycle: int
    cycles: float
    reversals_before: int
    store_cycle: float | None = None
    threshold: float = LIQUEFACTION_THRESHOLD


@dataclass(frozen=True)
class JammingPoint:
    """A jamming transition: Z rising through Z_c, interpolated between two records.

    ``record`` is the fractional row position (``index_before + w``, 0 <= w <= 1);
    ``half_cycle`` the post-liquefaction half-cycle number (0 for the liquefaction half cycle).
    Stresses in Pa, time in s.
    """

    record: float
    index_before: int
    half_cycle: int
    t: float
    gamma: float
    tau: float
    sigma_yy: float
    E_d: float
    A_d: float
    Z: float = 2.0

    @property
    def abs_A_d(self) -> float:
        """|A_d| at the jamming point."""
        return abs(self.A_d)


@dataclass(frozen=True)
class HalfCycle:
    """One post-liquefaction half cycle: unloading point -> jamming point -> next reversal.

    Strains are dimensionless (multiply by 100 for %); NaN marks what the records lack, and
    ``note`` says why. ``sign`` is the sign of tau at the unloading point.
    """

    number: int
    post_cycle: int
    start_index: int
    end_index: int | None
    sign: int
    gamma_unloading: float
    A_d_at_unloading: float
    E_d_at_unloading: float
    jamming: JammingPoint | None
    gamma_0: float
    gamma_d: float
    complete: bool
    note: str = ""

    @property
    def abs_A_d_at_unloading(self) -> float:
        """|A_d| at the unloading point."""
        return abs(self.A_d_at_unloading)


@dataclass
class Events:
    """All events of one run (see the module docstring for the definitions)."""

    reversals: list[Reversal]
    liquefaction: Liquefaction | None
    jamming: list[JammingPoint]
    half_cycles: list[HalfCycle]
    cycle: np.ndarray
    post_half_cycle: np.ndarray
    notes: list[str] = field(default_factory=list)
    parameters: dict[str, float] = field(default_factory=dict)

    @property
    def liquefied(self) -> bool:
        """Whether the run reached initial liquefaction."""
        return self.liquefaction is not None

    @property
    def post_mask(self) -> np.ndarray:
        """Boolean mask of the post-liquefaction records (from the liquefaction record on)."""
        return self.post_half_cycle >= 0

    def reversals_frame(self) -> pd.DataFrame:
        """The reversals as a DataFrame (one row each)."""
        cols = [f.name for f in Reversal.__dataclass_fields__.values()]
        return pd.DataFrame([asdict(r) for r in self.reversals], columns=cols)

    def jamming_frame(self) -> pd.DataFrame:
        """The jamming points as a DataFrame with an ``abs_A_d`` column."""
        cols = [f.name for f in JammingPoint.__dataclass_fields__.values()]
        df = pd.DataFrame([asdict(j) for j in self.jamming], columns=cols)
        df["abs_A_d"] = df["A_d"].abs()
        return df

    def half_cycles_frame(self) -> pd.DataFrame:
        """Per post-liquefaction half cycle: gamma_0, gamma_d, A_d at unloading, jamming state."""
        rows = []
        for h in self.half_cycles:
            j = h.jamming
            rows.append({
                "half_cycle": h.number, "post_cycle": h.post_cycle, "sign": h.sign,
                "start_index": h.start_index, "end_index": h.end_index,
                "gamma_unloading": h.gamma_unloading, "A_d_at_unloading": h.A_d_at_unloading,
                "E_d_at_unloading": h.E_d_at_unloading,
                "gamma_jamming": j.gamma if j else math.nan,
                "E_d_jamming": j.E_d if j else math.nan,
                "A_d_jamming": j.A_d if j else math.nan,
                "gamma_0": h.gamma_0, "gamma_d": h.gamma_d, "complete": h.complete,
                "note": h.note,
            })
        cols = ["half_cycle", "post_cycle", "sign", "start_index", "end_index", "gamma_unloading",
                "A_d_at_unloading", "E_d_at_unloading", "gamma_jamming", "E_d_jamming",
                "A_d_jamming", "gamma_0", "gamma_d", "complete", "note"]
        return pd.DataFrame(rows, columns=cols)

    def event_list(self) -> list[dict[str, Any]]:
        """Every event as a JSON-able dict, in time order (units: SI, see ``kind``)."""
        out: list[dict[str, Any]] = []
        for r in self.reversals:
            d = {"kind": "reversal", **asdict(r)}
            d["cycle"] = int(self.cycle[r.index])
            d["post_half_cycle"] = int(self.post_half_cycle[r.index])
            out.append(d)
        if self.liquefaction is not None:
            out.append({"kind": "initial_liquefaction", **asdict(self.liquefaction)})
        for j in self.jamming:
            out.append({"kind": "jamming", **asdict(j)})
        out.sort(key=lambda d: (d["t"], 0 if d["kind"] != "jamming" else 1))
        return [to_plain(d) for d in out]


def _col(series: pd.DataFrame, name: str, default: float = math.nan) -> np.ndarray:
    if name in series.columns:
        return series[name].to_numpy(dtype=float)
    return np.full(len(series), default, dtype=float)


def _require(series: pd.DataFrame, names: Sequence[str]) -> None:
    missing = [n for n in names if n not in series.columns]
    if missing:
        raise DataError(f"series: missing column(s) {', '.join(missing)}")


def _turning_points(gamma: np.ndarray) -> list[int]:
    """Rows at which the sign of the (non-zero) strain increment changes: the extremum row."""
    idx: list[int] = []
    last_sign = 0
    last_row = -1
    for j in range(1, len(gamma)):
        d = gamma[j] - gamma[j - 1]
        if not np.isfinite(d) or d == 0.0:
            continue
        s = 1 if d > 0 else -1
        if last_sign and s != last_sign:
            idx.append(last_row)
        last_sign = s
        last_row = j
    return idx


def _row_of_event(ev: dict[str, Any], series: pd.DataFrame) -> int | None:
    n = len(series)
    rec = ev.get("record")
    if rec is not None and not (isinstance(rec, float) and math.isnan(rec)):
        r = int(rec)
        if 0 <= r < n:
            return r
    for key in ("step", "t"):
        if key in series.columns and ev.get(key) is not None:
            vals = series[key].to_numpy(dtype=float)
            if len(vals):
                return int(np.argmin(np.abs(vals - float(ev[key]))))
    return None


def find_reversals(series: pd.DataFrame, events: Sequence[dict] | None = None) -> list[Reversal]:
    """The stress reversals of a run, in order (see the module docstring)."""
    _require(series, ["gamma", "tau"])
    gamma = _col(series, "gamma")
    tau = _col(series, "tau")
    rows: list[tuple[int, dict[str, Any]]] = []
    evs = [e for e in (events or []) if e.get("kind") == "reversal"]
    if evs:
        for e in evs:
            r = _row_of_event(e, series)
            if r is not None:
                rows.append((r, e))
        rows.sort(key=lambda x: x[0])
    else:
        rows = [(r, {}) for r in _turning_points(gamma)]
    cols = {c: _col(series, c) for c in ("t", "sigma_yy", "Z", "E_d", "A_d")}
    out = []
    for k, (r, e) in enumerate(rows, start=1):
        tau_r = float(e.get("tau", tau[r]) if e.get("tau") is not None else tau[r])
        g = float(e.get("gamma", gamma[r]) if e.get("gamma") is not None else gamma[r])
        sgn = 1 if tau_r > 0 else -1
        if tau_r == 0.0:  # no stress to go by: the strain direction before the reversal
            sgn = 1 if r > 0 and gamma[r] >= gamma[r - 1] else -1
        out.append(Reversal(
            number=k, index=int(r), sign=sgn,
            t=float(e["t"]) if e.get("t") is not None else float(cols["t"][r]),
            gamma=g, tau=tau_r,
            sigma_yy=float(e["sigma_yy"]) if e.get("sigma_yy") is not None
            else float(cols["sigma_yy"][r]),
            Z=float(cols["Z"][r]), E_d=float(cols["E_d"][r]), A_d=float(cols["A_d"][r]),
        ))
    return out


def cycle_numbers(series: pd.DataFrame, reversals: Sequence[Reversal]) -> np.ndarray:
    """1-based loading-cycle number of every record (module docstring), an int array."""
    n = len(series)
    tau = _col(series, "tau")
    cyc = np.ones(n, dtype=np.int64)
    if n == 0:
        return cyc
    start_sign = reversals[0].sign if reversals else 1
    rev_rows = [r.index for r in reversals]
    starts: list[int] = []  # rows at which cycle 2, 3, ... begins
    c = 1
    while 2 * c - 1 < len(rev_rows):
        after = np.flatnonzero(tau[rev_rows[2 * c - 1] + 1:] * start_sign > 0)
        if after.size == 0:
            break
        starts.append(rev_rows[2 * c - 1] + 1 + int(after[0]))
        c += 1
    cyc += np.searchsorted(np.asarray(starts, dtype=np.int64), np.arange(n), side="right")
    return cyc


def continuous_cycles(series: pd.DataFrame, reversals: Sequence[Reversal]) -> np.ndarray:
    """A continuous number of loading cycles N at every record (-).

    N = 0 at the start of shearing, and reversal k (1-based) lies at N = (2k - 1) / 4 (the first
    loading 0 -> +tau_cyc is a quarter cycle, each half cycle half a cycle); in between, N is
    linear in time. After the last reversal it grows at the rate of the last half cycle (or of
    the first quarter when there is only one reversal) but by at most half a cycle (the next
    reversal has not come yet: a long post-liquefaction flow must not look like many cycles);
    before shearing starts (rows with gamma = 0 before the first strain increment) N = 0.
    """
    n = len(series)
    if n == 0:
        return np.zeros(0)
    t = _col(series, "t")
    if not np.isfinite(t).all():
        t = np.arange(n, dtype=float)
    gamma = _col(series, "gamma")
    moved = np.flatnonzero(np.diff(gamma) != 0) if n > 1 else np.empty(0, int)
    j0 = int(moved[0]) if moved.size else 0  # last record before shearing starts
    knots_t = [t[j0]] + [t[r.index] for r in reversals]
    knots_n = [0.0] + [(2 * k - 1) / 4 for k in range(1, len(reversals) + 1)]
    kt, kn = np.asarray(knots_t), np.asarray(knots_n)
    if kt.size >= 2 and kt[-1] > kt[-2]:
        rate = (kn[-1] - kn[-2]) / (kt[-1] - kt[-2])
    else:
        span = t[-1] - t[j0] if n else 0.0
        rate = 0.25 / span if span > 0 else 0.0
    out = np.interp(t, kt, kn)
    after = t > kt[-1]
    cap = 0.5 if reversals else 0.25
    out[after] = kn[-1] + np.minimum(rate * (t[after] - kt[-1]), cap)
    out[t < kt[0]] = 0.0
    return out


def find_liquefaction(
    series: pd.DataFrame,
    reversals: Sequence[Reversal],
    events: Sequence[dict] | None = None,
    threshold: float = LIQUEFACTION_THRESHOLD,
    cycles: np.ndarray | None = None,
) -> Liquefaction | None:
    """Initial liquefaction (first sigma_yy < ``threshold`` Pa), or None if never reached."""
    _require(series, ["sigma_yy"])
    syy = _col(series, "sigma_yy")
    row: int | None = None
    for e in events or []:
        if e.get("kind") == "initial_liquefaction":
            row = _row_of_event(e, series)
            break
    if row is None:
        # only shear records count: consolidation starts from a loose cloud at zero stress
        hits = np.flatnonzero((syy < threshold) & shear_mask(series))
        if hits.size == 0:
            return None
        row = int(hits[0])
    if cycles is None:
        cycles = cycle_numbers(series, reversals)
    gamma = _col(series, "gamma")
    nb = sum(1 for r in reversals if r.index < row)
    n_cont = float(continuous_cycles(series, reversals)[row])
    cols = {c: _col(series, c) for c in ("t", "tau", "p", "Z", "E_d", "A_d")}
    store_cycle = float(series["cycle"].iloc[row]) if "cycle" in series.columns else None
    return Liquefaction(
        index=row, t=float(cols["t"][row]), gamma=float(gamma[row]), tau=float(cols["tau"][row]),
        sigma_yy=float(syy[row]), p=float(cols["p"][row]), Z=float(cols["Z"][row]),
        E_d=float(cols["E_d"][row]), A_d=float(cols["A_d"][row]), cycle=int(cycles[row]),
        cycles=n_cont, reversals_before=nb, store_cycle=store_cycle,
        threshold=threshold,
    )


def find_jamming(
    series: pd.DataFrame,
    start: int,
    stop: int,
    *,
    half_cycle: int = 0,
    z_c: float = 2.0,
    band: float = 0.2,
    min_records: int = 3,
    min_strain: float = 0.0,
    closed: bool = True,
    armed: bool = False,
    first_only: bool = True,
) -> list[JammingPoint]:
    """Jamming transitions (Z rising through ``z_c``) in the rows ``start..stop`` inclusive.

    ``closed`` says that row ``stop`` is a reversal (a crossing confirmed by reaching it counts);
    ``armed`` that Z is known to have been below ``z_c - band`` already. See the module
    docstring for the hysteresis ``band`` (-), persistence ``min_records`` and ``min_strain`` (-).
    """
    _require(series, ["Z", "gamma"])
    z = _col(series, "Z")
    gamma = _col(series, "gamma")
    vals = {c: _col(series, c) for c in _INTERP}
    lo = z_c - band
    out: list[JammingPoint] = []
    j = start
    is_armed = armed or (start <= stop and z[start] < lo)
    j = start + 1
    while j <= stop:
        if not is_armed:
            if z[j] < lo:
                is_armed = True
            j += 1
            continue
        if z[j - 1] < z_c <= z[j]:
            # persistence window from the crossing on
            k = j
            ok = True
            reached_end = False
            while True:
                if z[k] < lo:
                    ok = False
                    break
                enough_rec = (k - j + 1) >= min_records
                enough_strain = abs(gamma[k] - gamma[j - 1]) >= min_strain
                if enough_rec and enough_strain:
                    break
                if k == stop:
                    reached_end = True
                    break
                k += 1
            if ok and reached_end and not closed:
                ok = False  # truncated by the end of the data: not confirmed yet
            if ok:
                dz = z[j] - z[j - 1]
                w = (z_c - z[j - 1]) / dz if dz > 0 else 1.0
                w = min(max(w, 0.0), 1.0)
                p = {c: float(v[j - 1] + w * (v[j] - v[j - 1])) for c, v in vals.items()}
                out.append(JammingPoint(record=float(j - 1 + w), index_before=int(j - 1),
                                        half_cycle=half_cycle, Z=z_c, **p))
                if first_only:
                    return out
                is_armed = False
                j = k + 1
                continue
        j += 1
    return out


def _never_liquefied_note(series: pd.DataFrame, reversals: list[Reversal], cyc: np.ndarray,
                          liquefaction_threshold: float) -> str:
    """Why a run has no post-liquefaction analysis: its least sigma'_v against the threshold."""
    return (f"never liquefied: min sigma'_v = {np.nanmin(_col(series, 'sigma_yy')) / 1e3:.3g} kPa"
            f" > {liquefaction_threshold / 1e3:g} kPa over {len(reversals)} reversals"
            f" ({cyc[-1]} cycle(s) begun); no post-liquefaction analysis")


def _half_cycle(series: pd.DataFrame, h: int, post_revs: list[Reversal], z_c: float,
                band: float, kw: dict[str, Any]) -> tuple[list[JammingPoint], HalfCycle]:
    """Post-liquefaction half cycle ``h`` (1-based), from reversal ``post_revs[h - 1]`` to the
    next one (or to the last record while it is in progress): its jamming points and its
    flow and hardening strains."""
    r = post_revs[h - 1]
    n = len(series)
    closed = h < len(post_revs)
    stop = post_revs[h].index if closed else n - 1
    found = find_jamming(series, r.index, stop, half_cycle=h, closed=closed, **kw)
    jp = found[0] if found else None
    end_g = post_revs[h].gamma if closed else math.nan
    note = ""
    if jp is None:
        g0 = gd = math.nan
        zseg = _col(series, "Z")[r.index:stop + 1]
        if not closed:
            note = "half cycle in progress: no confirmed jamming point yet"
        elif zseg.size and np.nanmin(zseg) >= z_c - band:
            note = f"no flow state: Z stayed >= {z_c - band:g}"
        else:
            note = f"Z never rose through {z_c:g} persistently before the next reversal"
    else:
        g0 = abs(jp.gamma - r.gamma)
        gd = abs(end_g - jp.gamma) if closed else math.nan
        if not closed:
            note = "half cycle in progress: no closing reversal yet (gamma_d unknown)"
    half = HalfCycle(
        number=h, post_cycle=(h + 1) // 2, start_index=r.index,
        end_index=post_revs[h].index if closed else None, sign=r.sign,
        gamma_unloading=r.gamma, A_d_at_unloading=r.A_d, E_d_at_unloading=r.E_d,
        jamming=jp, gamma_0=g0, gamma_d=gd, complete=closed and jp is not None, note=note,
    )
    return found, half


def detect_events(
    series: pd.DataFrame,
    events: Sequence[dict] | None = None,
    *,
    liquefaction_threshold: float = LIQUEFACTION_THRESHOLD,
    z_c: float = 2.0,
    band: float = 0.2,
    min_records: int = 3,
    min_strain: float = 0.0,
) -> Events:
    """All events of a run: reversals, initial liquefaction, jamming points, half cycles.

    Parameters are those of :func:`find_liquefaction` (``liquefaction_threshold`` in Pa) and
    :func:`find_jamming`. Works on partial runs: what the records lack is listed in
    ``Events.notes`` and marked NaN / None, never raised.
    """
    _require(series, ["gamma", "tau", "sigma_yy", "Z"])
    series = series.reset_index(drop=True)
    n = len(series)
    notes: list[str] = []
    params = {"liquefaction_threshold_Pa": liquefaction_threshold, "z_c": z_c, "band": band,
              "min_records": min_records, "min_strain": min_strain}
    reversals = find_reversals(series, events)
    cyc = cycle_numbers(series, reversals)
    liq = find_liquefaction(series, reversals, events, liquefaction_threshold, cyc)
    post_half = np.full(n, -1, dtype=np.int64)
    if n == 0:
        notes.append("the run has no records yet")
        return Events(reversals, None, [], [], cyc, post_half, notes, params)
    if liq is None:
        notes.append(_never_liquefied_note(series, reversals, cyc, liquefaction_threshold))
        return Events(reversals, None, [], [], cyc, post_half, notes, params)
    post_revs = [r for r in reversals if r.index >= liq.index]
    reversals = [Reversal(**{**asdict(r), "post": r.index >= liq.index}) for r in reversals]
    post_half[liq.index:] = 0
    for h, r in enumerate(post_revs, start=1):
        post_half[r.index:] = h
    kw = {"z_c": z_c, "band": band, "min_records": min_records, "min_strain": min_strain}
    # half cycle 0: from initial liquefaction to the first reversal after it
    stop0 = post_revs[0].index if post_revs else n - 1
    jams: list[JammingPoint] = []
    jams += find_jamming(series, liq.index, stop0, half_cycle=0, closed=bool(post_revs), **kw)
    halves: list[HalfCycle] = []
    for h in range(1, len(post_revs) + 1):
        found, half = _half_cycle(series, h, post_revs, z_c, band, kw)
        jams += found
        halves.append(half)
    if not post_revs:
        notes.append("liquefied, but no stress reversal after initial liquefaction yet:"
                     " no flow or hardening strains")
    missing = [h.number for h in halves if h.jamming is None and h.end_index is not None]
    if missing:
        notes.append(f"no jamming point in post-liquefaction half cycle(s) {missing}")
    return Events(reversals, liq, jams, halves, cyc, post_half, notes, params)
