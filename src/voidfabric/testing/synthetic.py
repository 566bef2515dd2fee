"""Synthetic run records with known answers, for tests, demonstrations and figure checks.

:func:`synthetic_run` builds a series with the run-store columns (SI units) that looks like an
undrained cyclic simple shear test: a few pre-liquefaction half cycles of shrinking vertical
effective stress, then flow / hardening half cycles whose flow strain gamma_0, hardening strain
gamma_d, jamming state (A_d, E_d on a known hardening state line) and |A_d| at unloading are
chosen in advance and returned as the truth. Within a flow / hardening half cycle Z, A_d and E_d
are linear in gamma around the jamming point, so that linear interpolation between records
recovers the truth exactly when Z is noiseless.

E_d is built as E_0 - k |A_d| + c (Z - 2): records with Z >= 2 lie on or above the line and
records with Z < 2 below it, so the HSL classifier is exact on noiseless data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..cell import wrap
from ..snapshot import Snapshot
from ..store import SnapshotInfo

__all__ = [
    "SyntheticRun",
    "SyntheticSnapshotRef",
    "synthetic_run",
    "synthetic_snapshot",
    "write_synthetic_run",
]


@dataclass
class SyntheticRun:
    """A synthetic run: ``series``, ``events`` (store-style dicts), ``config`` and the truth."""

    series: pd.DataFrame
    events: list[dict[str, Any]]
    config: dict[str, Any]
    truth: dict[str, Any]
    snapshots: list = field(default_factory=list)
    status: dict[str, Any] = field(default_factory=lambda: {"state": "finished", "reason": "test"})


#: time between two synthetic records (s); each record advances the step count by 100
_DT = 0.01


@dataclass(frozen=True)
class _Shape:
    """The chosen answers that shape a synthetic run (see :func:`synthetic_run`)."""

    records_per_half: int
    tau_cyc: float
    E_0: float
    k: float
    c_z: float
    flow_fit: tuple[tuple[float, float], tuple[float, float]]
    z_noise: float


@dataclass
class _Records:
    """A synthetic run's series rows, events and truth as they are built, record by record."""

    rows: list[dict[str, float]] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    truth_half: list[dict[str, float]] = field(default_factory=list)
    jams: list[dict[str, float]] = field(default_factory=list)
    t: float = 0.0
    step: int = 0
    rev: int = 0
    liq: bool = False
    liq_row: int | None = None

    def add(self, g: float, tau: float, syy: float, z: float, ed: float, ad: float,
            d: int) -> None:
        """One record: strain ``g``, stresses ``tau``, ``syy`` (Pa), Z, E_d, A_d and the
        loading direction ``d``."""
        self.t += _DT
        self.step += 100
        r = self.rev
        self.rows.append({
            "t": self.t, "step": self.step, "phase": "shear", "gamma": g, "tau": tau,
            "sigma_xx": syy * 1.05, "sigma_yy": syy, "p": syy * 1.025, "Z": z,
            "Z_no_rattlers": max(z, 0.0) * 1.1, "E_d": ed, "A_d": ad,
            "Theta_d": (math.pi / 4 if ad >= 0 else 3 * math.pi / 4), "void_ratio": 0.2,
            "inertial_number": 1e-4, "unbalanced_force": 0.01, "cycle": 1 + r // 2,
            "post_cycle": 0, "half_cycle": r, "direction": d, "liquefied": self.liq,
        })

    def reversal(self, g: float, tau: float, syy: float) -> None:
        """A reversal event at the last record."""
        self.rev += 1
        self.events.append({"kind": "reversal", "record": len(self.rows) - 1,
                            "step": self.step, "t": self.t, "gamma": g, "tau": tau,
                            "sigma_yy": syy, "cycle": 1 + (self.rev - 1) // 2, "post_cycle": 0})

    def liquefaction_event(self) -> None:
        """The initial-liquefaction event at the record where sigma'_v first fell below
        500 Pa."""
        row = self.rows[self.liq_row]
        self.events.append({"kind": "initial_liquefaction", "record": self.liq_row,
                            "step": row["step"], "t": row["t"], "gamma": row["gamma"],
                            "tau": row["tau"], "sigma_yy": row["sigma_yy"],
                            "cycle": row["cycle"], "post_cycle": 0})


def _pre_liquefaction(rec: _Records, shape: _Shape, n_pre: int) -> tuple[float, int]:
    """The first loading 0 -> +tau_cyc and ``n_pre`` half cycles of growing strain amplitude
    while sigma'_v falls from 100 kPa to 5 kPa; (gamma at the last reversal, the sign of the
    next loading)."""
    n, tau_cyc = shape.records_per_half, shape.tau_cyc
    amp = 0.002
    syy_end = 5e3
    total_pre = (n_pre + 1) * n
    i_rec = 0
    sign = 1
    g = 0.0
    for h in range(n_pre + 1):
        g_from = g
        g_to = sign * amp * (1 + 0.3 * h)
        for i in range(1, n + 1):
            u = i / n
            gg = g_from + (g_to - g_from) * u
            i_rec += 1
            syy = 100e3 + (syy_end - 100e3) * i_rec / total_pre
            tau = tau_cyc * sign * (2 * u - 1) if h > 0 else tau_cyc * u
            ad = 0.05 * sign * u
            rec.add(gg, tau, syy, 4.0 - 0.5 * i_rec / total_pre, 0.30 + 0.01 * u, ad, sign)
        g = g_to
        rec.reversal(g, sign * tau_cyc, rec.rows[-1]["sigma_yy"])
        sign = -sign
    return g, sign


def _flow_z(u: float, g0: float) -> float:
    """Z at strain ``u`` since unloading: falling from 3 to 0.5 over the first half of the
    flow strain ``g0``, then rising, at most to 3.5."""
    if u <= g0 / 2:
        return 3.0 - 2.5 * u / (g0 / 2)
    return min(0.5 + 1.5 * (u - g0 / 2) / (g0 / 2), 3.5)


def _flow_stress(u: float, g0: float, gd: float, s_unl: int, sign: int, syy0: float,
                 tau_cyc: float) -> tuple[float, float]:
    """(tau, sigma'_v) in Pa at strain ``u`` since unloading: unloading over a tenth of the
    flow strain ``g0``, flow at zero stress, then hardening over ``gd``."""
    if u < 0.1 * g0:
        return s_unl * tau_cyc * (1 - u / (0.1 * g0)), max(syy0 * (1 - u / (0.1 * g0)), 100.0)
    if u < g0:
        return 0.0, 100.0
    x = (u - g0) / gd
    return sign * tau_cyc * x * x, 100.0 + 1.5 * tau_cyc * x * x


def _flow_half_cycle(rec: _Records, shape: _Shape, h: int, g: float, sign: int,
                     a_unl: list[float], rng: np.random.Generator) -> float:
    """Flow / hardening half cycle ``h`` (0: the one in which liquefaction happens) from the
    unloading at strain ``g``, loading towards ``sign``; returns gamma at its reversal."""
    n, tau_cyc, E_0, k = shape.records_per_half, shape.tau_cyc, shape.E_0, shape.k
    s_unl = -sign  # sign of tau at this half cycle's unloading point
    a0 = 0.05 if h == 0 else a_unl[h]
    c0, c1 = shape.flow_fit[0] if s_unl > 0 else shape.flow_fit[1]
    g0 = c0 + c1 * a0 if h > 0 else 0.03
    gd = 0.3 * g0 + 0.002
    U = g0 + gd
    A_start = s_unl * a0
    A_end = sign * a_unl[h + 1]  # the next unloading is at tau of sign ``sign``
    g_unl = g
    syy0 = rec.rows[-1]["sigma_yy"]
    for i in range(1, n + 1):
        u = U * i / n
        z = _flow_z(u, g0)
        ad = A_start + (A_end - A_start) * u / U
        ed = E_0 - k * abs(ad) + shape.c_z * (z - 2.0)
        tau, syy = _flow_stress(u, g0, gd, s_unl, sign, syy0, tau_cyc)
        if not rec.liq and syy < 500.0:
            rec.liq = True
            rec.liq_row = len(rec.rows)
        zz = z + (rng.normal(0.0, shape.z_noise) if shape.z_noise > 0 else 0.0)
        rec.add(g_unl + sign * u, tau, syy, zz, ed, ad, sign)
    if h == 0:
        rec.liquefaction_event()
    aj = A_start + (A_end - A_start) * g0 / U
    rec.jams.append({"half_cycle": h, "gamma": g_unl + sign * g0, "A_d": aj,
                     "E_d": E_0 - k * abs(aj)})
    if h > 0:
        rec.truth_half.append({"half_cycle": h, "sign": s_unl, "gamma_0": g0, "gamma_d": gd,
                               "A_d_at_unloading": rows_at_unloading(rec.rows, rec.events)})
    g = g_unl + sign * U
    rec.reversal(g, sign * tau_cyc, rec.rows[-1]["sigma_yy"])
    return g


def synthetic_run(
    *,
    n_pre_half: int = 5,
    n_post_half: int = 8,
    records_per_half: int = 60,
    tau_cyc: float = 25e3,
    E_0: float = 0.32,
    k: float = 0.12,
    c_z: float = 0.01,
    flow_fit: tuple[tuple[float, float], tuple[float, float]] = ((0.01, 0.30), (0.005, 0.20)),
    z_noise: float = 0.0,
    seed: int = 0,
    liquefy: bool = True,
    truncate_at: int | None = None,
    snapshots_every: int | None = None,
    snapshot_side: int = 12,
) -> SyntheticRun:
    """Build a synthetic run (see the module docstring).

    ``flow_fit`` gives (intercept, slope) of gamma_0 = c0 + c1 |A_d at unloading| for unloading
    at +tau_cyc (first pair) and at -tau_cyc (second). ``tau_cyc`` in Pa. ``z_noise`` is the
    standard deviation of Gaussian noise added to Z (the truth is then only approximate).
    ``liquefy=False`` gives only pre-liquefaction half cycles (sigma'_v stays above 5 kPa);
    ``truncate_at`` cuts the series after that many rows (a run still going).
    ``snapshots_every`` adds a synthetic snapshot (:func:`synthetic_snapshot` with as many
    contacts as the record's Z asks) every that many records, like a run store's snapshots.
    """
    rng = np.random.default_rng(seed)
    shape = _Shape(records_per_half, tau_cyc, E_0, k, c_z, flow_fit, z_noise)
    rec = _Records()
    n_pre = n_pre_half if liquefy else n_pre_half + n_post_half
    g, sign = _pre_liquefaction(rec, shape, n_pre)
    if not liquefy:
        out = _finish(rec.rows, rec.events, rec.truth_half, rec.jams, tau_cyc, truncate_at,
                      liquefied=False, E_0=E_0, k=k)
        return _add_snapshots(out, snapshots_every, snapshot_side, seed)
    a_unl = [float(rng.uniform(0.15, 0.45)) for _ in range(n_post_half + 2)]
    for h in range(n_post_half + 1):
        g = _flow_half_cycle(rec, shape, h, g, sign, a_unl, rng)
        sign = -sign
    out = _finish(rec.rows, rec.events, rec.truth_half, rec.jams, tau_cyc, truncate_at,
                  liquefied=True, E_0=E_0, k=k, liq_row=rec.liq_row, flow_fit=flow_fit)
    return _add_snapshots(out, snapshots_every, snapshot_side, seed)


@dataclass
class SyntheticSnapshotRef(SnapshotInfo):
    """A snapshot reference like the run store's SnapshotRef; ``load()`` builds it."""

    z: float
    seed: int
    side: int = 12

    def load(self) -> Snapshot:
        """The synthetic snapshot (deterministic in ``seed``)."""
        return synthetic_snapshot(self.side, z_target=self.z, seed=self.seed,
                                  gamma=self.gamma)


def synthetic_snapshot(side: int = 12, *, z_target: float = 4.0, seed: int = 0,
                       gamma: float = 0.0) -> Snapshot:
    """A jittered hexagonal packing of ``side`` x ``side`` polydisperse disks (radii 0.22 to
    0.30 mm) in a periodic cell sheared by ``gamma``, with contacts between overlapping
    neighbours kept at random until Z = 2 N_c / N reaches ``z_target``, and Hertz-like forces
    (N). Positions in m."""
    rng = np.random.default_rng(seed)
    a = 0.62e-3  # lattice spacing (m)
    nx, ny = side, side if side % 2 == 0 else side + 1
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    x0 = (i + 0.5 * (j % 2)) * a
    y0 = j * a * math.sqrt(3) / 2
    # radii and jitter keep overlaps below 12 % of the smaller radius: describe refuses
    # implausible packings (voidfabric.fabric.plausibility)
    pos = np.column_stack([x0.ravel(), y0.ravel()]) + rng.normal(0, 0.02 * a, (nx * ny, 2))
    radii = rng.uniform(0.22e-3, 0.30e-3, nx * ny)
    L, Hh = nx * a, ny * a * math.sqrt(3) / 2
    cell = np.array([[L, gamma * Hh], [0.0, Hh]])
    pos[:, 0] += gamma * pos[:, 1]
    pos = wrap(pos, cell)[0]
    s_frac = np.linalg.solve(cell, pos.T).T
    n = len(radii)
    pairs, shifts, forces = [], [], []
    for p in range(n):
        d = s_frac[p + 1:] - s_frac[p]
        sh = -np.round(d)
        dx = (d + sh) @ cell.T
        dist = np.linalg.norm(dx, axis=1)
        gap = dist - (radii[p] + radii[p + 1:])
        for q in np.flatnonzero(gap < 0.35 * a):
            qq = p + 1 + q
            pairs.append((p, qq))
            shifts.append(sh[q].astype(int))
            f = 50.0 * max(0.2 * a - gap[q], 0.0) / a
            forces.append(-f * dx[q] / dist[q])
    m_keep = int(min(len(pairs), round(z_target * n / 2)))
    keep = np.sort(rng.permutation(len(pairs))[:m_keep])
    scale = rng.lognormal(0.0, 0.6, len(keep))
    return Snapshot(cell=cell, positions=pos, radii=radii,
                    contacts=np.array(pairs, dtype=np.int64).reshape(-1, 2)[keep],
                    contact_shifts=np.array(shifts, dtype=np.int64).reshape(-1, 2)[keep],
                    contact_forces=np.array(forces, dtype=float).reshape(-1, 2)[keep]
                    * scale[:, None],
                    source="synthetic snapshot")


def _add_snapshots(run: SyntheticRun, every: int | None, side: int, seed: int) -> SyntheticRun:
    if not every:
        return run
    s = run.series
    recs = list(range(0, len(s), every))
    refs = []
    for k, r in enumerate(recs):
        refs.append(SyntheticSnapshotRef(
            label=f"s{k:04d}", step=int(s["step"].iloc[r]), t=float(s["t"].iloc[r]),
            gamma=float(s["gamma"].iloc[r]), reason="spacing", record=r,
            z=float(max(s["Z"].iloc[r], 0.0)), seed=seed * 1000 + k, side=side))
    run.snapshots = refs
    return run


def rows_at_unloading(rows: list[dict], events: list[dict]) -> float:
    """A_d of the record of the latest reversal event (the current unloading point)."""
    last = [e for e in events if e["kind"] == "reversal"][-1]
    return float(rows[last["record"]]["A_d"])


def _finish(rows, events, truth_half, jams, tau_cyc, truncate_at, *, liquefied, E_0, k,
            liq_row=None, flow_fit=None) -> SyntheticRun:
    series = pd.DataFrame(rows)
    if liq_row is not None:
        lq = series["liquefied"].to_numpy()
        pc = np.zeros(len(series), dtype=int)
        revs = [e["record"] for e in events if e["kind"] == "reversal" and e["record"] >= liq_row]
        for h, r in enumerate(revs, start=1):
            pc[r:] = (h + 1) // 2
        series["post_cycle"] = np.where(lq, pc, -1)
    else:
        series["post_cycle"] = -1
    if truncate_at is not None:
        series = series.iloc[:truncate_at].reset_index(drop=True)
        events = [e for e in events if e["record"] is not None and e["record"] < truncate_at]
    config = {"name": "synthetic",
              "sample": {"name": "synthetic", "target_dr": 0.5, "n_particles": 0},
              "test": {"tau_cyc": tau_cyc, "csr": tau_cyc / 100e3, "sigma_v0": 100e3,
                       "liquefaction_threshold": 500.0}}
    truth = {"E_0": E_0, "k": k, "half_cycles": truth_half, "jamming": jams,
             "liquefied": liquefied, "liquefaction_row": liq_row, "flow_fit": flow_fit}
    status = {"state": "finished" if truncate_at is None else "running",
              "reason": "synthetic"}
    return SyntheticRun(series=series, events=events, config=config, truth=truth, status=status)


def write_synthetic_run(path: str | Path, run: SyntheticRun | None = None, **kwargs: Any
                        ) -> Path:
    """Write a synthetic run (``run``, else ``synthetic_run(**kwargs)``) as a run-store folder
    (``voidfabric.store`` layout: config, series, events, snapshots, status). The path."""
    from ..protocols.writers import SERIES_SCHEMA
    from ..store import RunWriter

    run = run if run is not None else synthetic_run(**kwargs)
    w = RunWriter.create(path, run.config, SERIES_SCHEMA)
    w.append_records(run.series.to_dict("records"))
    for e in run.events:
        w.add_event(e)
    for ref in run.snapshots:
        w.add_snapshot(ref.load(), step=ref.step, t=ref.t, gamma=ref.gamma, reason=ref.reason,
                       record=ref.record)
    w.set_status(run.status.get("state", "finished"), run.status.get("reason", "synthetic"))
    w.close()
    return Path(path)
