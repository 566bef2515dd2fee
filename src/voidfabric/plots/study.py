"""Figures of a whole study (many cases): pure functions, tables in, a matplotlib Figure out.

The tables are those of :mod:`voidfabric.analysis.study` (SI inside; strains drawn in %,
relative density in %). Where a case has several seeds, a marker is the mean and its bar the
95 % t interval (:func:`voidfabric.analysis.study.t_interval`); a curve over cycles is the mean
of the seeds with a shaded 95 % band. A case that did not liquefy within its cycle limit is an
open marker at the cycles it reached with an arrow to the right (N_L > that number).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from ..analysis.study import STAGES, Resistance, Uniqueness, t_interval
from .style import DOUBLE, LABELS, legend_below, new_figure, run_color, sample_marker, styled

__all__ = [
    "descriptor_evolution_figure",
    "flow_strain_figure",
    "gamma_stage_figure",
    "hsl_figure",
    "liquefaction_state_figure",
    "pooled_hsl_figure",
    "resistance_figure",
]

_CSR_MARKERS = "os^Dv<>ph"


def _samples(df: pd.DataFrame) -> list[tuple[str, float]]:
    """(sample, dr) pairs sorted by Dr."""
    if not len(df):
        return []
    pairs = df[["sample", "dr"]].drop_duplicates().sort_values("dr")
    return [(str(s), float(d)) for s, d in pairs.itertuples(index=False)]


def _density_panels(samples: list[tuple[str, float]], height: float) -> tuple[Figure, Any]:
    """A row of panels sharing y, one per density (at least one); height in inches."""
    fig, axes = new_figure(DOUBLE, height, 1, max(len(samples), 1), sharey=True, squeeze=False)
    return fig, axes[0]


def _dr_label(sample: str, dr: float) -> str:
    return f"{sample} ($D_r$ = {100 * dr:.0f} %)" if math.isfinite(dr) else sample


def _sample_color(samples: list[tuple[str, float]], sample: str) -> str:
    names = [s for s, _ in samples]
    return run_color(names.index(sample) if sample in names else 0)


def _err(mean: float, lo: float, hi: float) -> list[list[float]] | None:
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return None
    return [[max(mean - lo, 0.0)], [max(hi - mean, 0.0)]]


def _empty(ax: Any, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=7,
            color="0.4")


# ------------------------------------------------------------------------------------------
def resistance_figure(curve: pd.DataFrame, fits: Sequence[Resistance] = ()) -> Figure:
    """CSR against cycles to initial liquefaction N_L (log axis), one curve per density
    (:func:`~voidfabric.analysis.study.resistance_curve` table and its power-law fits); a fit
    from fewer than four runs or three CSRs (``Resistance.few_points``) is dashed and its
    legend says "few points"."""
    fig, ax = new_figure(DOUBLE * 0.55, 3.0)
    samples = _samples(curve)
    fits_by = {f.sample: f for f in fits}
    xs: list[float] = []
    with styled():
        for i, (sample, _dr) in enumerate(samples):
            g = curve[curve["sample"] == sample].sort_values("csr")
            col, mk = run_color(i), sample_marker(sample, i)
            liq = g[np.isfinite(g["N_L"].to_numpy(dtype=float))]
            for r in liq.itertuples():
                xerr = _err(r.N_L, r.N_L_lo, r.N_L_hi)
                ax.errorbar([r.N_L], [r.csr], xerr=xerr, fmt=mk, color=col, mfc=col, ms=5,
                            capsize=2, lw=0.8)
                xs.append(r.N_L)
            f = fits_by.get(sample)
            if f is not None and math.isfinite(f.A) and len(liq) >= 2:
                n = np.geomspace(liq["N_L"].min() / 1.3, liq["N_L"].max() * 1.3, 50)
                # a fit from few runs or CSRs says little: dashed, and said in the legend
                ax.plot(n, f.csr_at(n), "--" if f.few_points else "-", color=col, lw=0.9)
            elif len(liq) >= 2:
                ax.plot(liq["N_L"], liq["csr"], "-", color=col, lw=0.9)
            cens = g[g["censored"].astype(bool)]
            for r in cens.itertuples():
                x = r.N_bound if math.isfinite(r.N_bound) else r.cycle_limit
                ax.plot([x], [r.csr], mk, color=col, mfc="white", mew=1.0, ms=5.5)
                ax.annotate("", xy=(x * 1.9, r.csr), xytext=(x * 1.08, r.csr),
                            arrowprops={"arrowstyle": "-|>", "color": col, "lw": 0.9,
                                        "shrinkA": 0, "shrinkB": 0})
                ax.annotate(f"$N_L$ > {x:.0f}", xy=(x, r.csr), xytext=(0, 5),
                            textcoords="offset points", ha="center", va="bottom", fontsize=6,
                            color=col)
                xs += [x, x * 1.9]
        ax.set_xscale("log")
        ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
        if xs:
            lo, hi = min(xs), max(xs)
            ax.set_xlim(max(lo / 2, 0.2), hi * 2)
        ax.set_xlabel(r"Cycles to initial liquefaction, $N_L$ (–)")
        ax.set_ylabel(r"Cyclic stress ratio, CSR = $\tau_{cyc} / \sigma'_{v0}$ (–)")
        handles = []
        for i, (sample, dr) in enumerate(samples):
            f = fits_by.get(sample)
            lab = _dr_label(sample, dr)
            few = f is not None and math.isfinite(f.A) and f.few_points
            if f is not None and math.isfinite(f.A):
                lab += f": CSR = {f.A:.3f} $N_L^{{-{f.b:.3f}}}$"
                if few:
                    lab += f" (few points: {f.n_runs} runs, {f.n} CSRs)"
            handles.append(Line2D([], [], color=run_color(i), marker=sample_marker(sample, i),
                                  ls="--" if few else "-", label=lab))
        if curve["censored"].astype(bool).any():
            handles.append(Line2D([], [], ls="none", marker="o", mfc="white", color="0.3",
                                  label="not liquefied within the cycle limit"))
        if (curve["n_seeds"] > 1).any():
            handles.append(Line2D([], [], ls="none", marker="|", color="0.3", ms=8,
                                  label="bar: 95 % interval over seeds"))
        if not samples:
            _empty(ax, "no cases")
        legend_below(ax, ncols=2, handles=handles)
    return fig


# ------------------------------------------------------------------------------------------
def hsl_figure(jamming: pd.DataFrame, tests: dict[str, Uniqueness],
               lines: pd.DataFrame | None = None) -> Figure:
    """Per density (one panel each): the jamming points of its CSRs, each CSR's HSL (dashed),
    the pooled HSL (solid black) and the uniqueness test: with ``lines`` (from
    :func:`~voidfabric.analysis.study.density_lines`) the verdict of the permutation test that
    reassigns whole runs, beside the point-wise F; else the point-wise F-test alone."""
    samples = _samples(jamming) or [(s, math.nan) for s in tests]
    fig, axes = _density_panels(samples, 2.9)
    with styled():
        for ax, (sample, dr) in zip(axes, samples, strict=False):
            g = jamming[jamming["sample"] == sample]
            u = tests.get(sample)
            csrs = sorted(g["csr"].unique())
            x_all = g["abs_A_d"].to_numpy(dtype=float)
            xl = np.linspace(0.0, max(float(np.nanmax(x_all)) * 1.05, 0.05)
                             if x_all.size else 0.5, 20)
            handles = []
            for j, c in enumerate(csrs):
                gc = g[g["csr"] == c]
                col = run_color(j)
                ax.plot(gc["abs_A_d"], gc["E_d"], _CSR_MARKERS[j % 9], color=col, ms=3.5,
                        mfc=col, alpha=0.85, ls="none")
                lab = f"CSR {c:g}"
                f = u.groups.get(float(c)) if u is not None else None
                if f is not None and f.valid:
                    ax.plot(xl, f.line(xl), "--", color=col, lw=0.8)
                    lab += f" ({f.n_points} points)"
                handles.append(Line2D([], [], color=col, marker=_CSR_MARKERS[j % 9], ms=3.5,
                                      ls="--", lw=0.8, label=lab))
            title = _dr_label(sample, dr)
            if u is not None and u.pooled.valid:
                ax.plot(xl, u.pooled.line(xl), "-", color="black", lw=1.1)
                p = u.pooled
                handles.append(Line2D([], [], color="black", lw=1.1, label=(
                    f"pooled: $E_0$ = {p.E_0:.3f}, $k$ = {p.k:.3f}")))
                row = None
                if lines is not None and "p_perm" in lines.columns:
                    rr = lines[lines["sample"] == sample]
                    row = rr.iloc[0] if len(rr) else None
                if row is not None and math.isfinite(float(row["p_perm"])):
                    pp, mp = float(row["p_perm"]), float(row["min_p_perm"])
                    if mp > 0.05:
                        title += f"\nruns permuted: untestable (p ≥ {mp:.2g} with these runs)"
                    else:
                        verdict = "one line" if pp >= 0.05 else "lines differ"
                        title += f"\n{verdict}: runs permuted, p = {pp:.2g}"
                elif math.isfinite(u.p):
                    verdict = "one line" if u.unique else "lines differ"
                    title += f"\n{verdict}: F({u.df1}, {u.df2}) = {u.F:.2f}, p = {u.p:.2g}"
                elif u.df1 <= 0:
                    title += "\none CSR: no uniqueness to test"
                else:
                    title += "\ntoo few points to test uniqueness"
            if not len(g):
                _empty(ax, "no jamming points")
            ax.set_title(title)
            ax.set_xlabel(LABELS["abs_A_d"])
            ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.2),
                      ncols=1, fontsize=6, borderaxespad=0.0)
        axes[0].set_ylabel(r"$E_d$ at the jamming transition (–)")
    return fig


def pooled_hsl_figure(jamming: pd.DataFrame, lines: pd.DataFrame,
                      e0_fit: dict[str, float] | None = None) -> Figure:
    """(a) the pooled HSL of every density with its jamming points; (b) E_0 against Dr (the
    achieved Dr where the lines carry ``dr_achieved``) with 95 % bars (the t interval over the
    density's runs where there are several, else 1.96 standard errors of the pooled fit) and
    the straight line through them, its slope interval from Student's t with n - 2 degrees of
    freedom (flagged when that is one)."""
    fig, (ax, bx) = new_figure(DOUBLE * 0.8, 2.8, 1, 2)
    samples = _samples(lines) or _samples(jamming)
    with styled():
        x_all = jamming["abs_A_d"].to_numpy(dtype=float) if len(jamming) else np.empty(0)
        xl = np.linspace(0.0, max(float(np.nanmax(x_all)) * 1.05, 0.05) if x_all.size else 0.5,
                         20)
        for i, (sample, _dr) in enumerate(samples):
            col, mk = run_color(i), sample_marker(sample, i)
            g = jamming[jamming["sample"] == sample]
            ax.plot(g["abs_A_d"], g["E_d"], mk, color=col, ms=3, alpha=0.5, mfc="none", lw=0)
            r = lines[lines["sample"] == sample]
            if len(r) and math.isfinite(float(r["E_0"].iloc[0])):
                e0, k = float(r["E_0"].iloc[0]), float(r["k"].iloc[0])
                ax.plot(xl, e0 - k * xl, "-", color=col,
                        label=f"{sample}: $E_0$ = {e0:.3f}, $k$ = {k:.3f}")
        ax.set_xlabel(LABELS["abs_A_d"])
        ax.set_ylabel(r"$E_d$ at the jamming transition (–)")
        ax.set_title("(a) pooled HSL per density")
        if len(samples):
            legend_below(ax, ncols=1)
        d = lines[np.isfinite(lines["E_0"].to_numpy(dtype=float))] if len(lines) else lines
        basis = (e0_fit or {}).get("dr_basis", "dr")
        if basis not in d.columns:
            basis = "dr"
        for i, (sample, _dr) in enumerate(samples):
            r = d[d["sample"] == sample]
            if not len(r):
                continue
            row = r.iloc[0]
            e0, dr = float(row["E_0"]), float(row[basis])
            lo, hi = float(row.get("E_0_lo", math.nan)), float(row.get("E_0_hi", math.nan))
            if math.isfinite(lo) and math.isfinite(hi):
                yerr = [[e0 - lo], [hi - e0]]
            else:
                se = float(row["E_0_se"])
                yerr = [[1.96 * se], [1.96 * se]] if math.isfinite(se) else None
            bx.errorbar([100 * dr], [e0], yerr=yerr, fmt=sample_marker(sample, i),
                        color=run_color(i), capsize=2, ms=5)
        if e0_fit and math.isfinite(e0_fit.get("c1", math.nan)) and len(d):
            xx = np.linspace(d[basis].min(), d[basis].max(), 10)
            se = e0_fit.get("c1_se", math.nan)
            c1 = e0_fit["c1"]
            n = int(e0_fit.get("n", len(d)))
            if math.isfinite(se) and n > 2:
                from scipy import stats as _stats

                h = float(_stats.t.ppf(0.975, n - 2)) * se
                band = f"slope ± {h:.2g} (95 %, t, {n - 2} d.o.f."
                band += "; 3 points only)" if n - 2 == 1 else ")"
            else:
                band = f"{n} points: no interval"
            lab = (f"$E_0$ = {e0_fit['c0']:.3f} {'+' if c1 >= 0 else '−'} {abs(c1):.3f} $D_r$"
                   + " ($D_r$ a fraction)\n" + band)
            bx.plot(100 * xx, e0_fit["c0"] + e0_fit["c1"] * xx, "-", color="0.4", lw=0.8,
                    label=lab)
            legend_below(bx, ncols=1)
        bx.set_xlabel(r"Achieved relative density, $D_r$ (%)" if basis == "dr_achieved"
                      else r"Nominal relative density, $D_r$ (%)")
        bx.set_ylabel(r"HSL intercept, $E_0$ (–)")
        bx.set_title(r"(b) $E_0$ against $D_r$ (bars: 95 %)")
        if not len(d):
            _empty(bx, "no HSL")
    return fig


# ------------------------------------------------------------------------------------------
def flow_strain_figure(flow: pd.DataFrame, fits: pd.DataFrame) -> Figure:
    """Per density: gamma_0 (%) against |A_d| at unloading, all CSRs (colour) and seeds
    together; filled markers A_d > 0, open A_d < 0; the linear fit per sign (solid +, dashed -).
    """
    samples = _samples(flow) or _samples(fits)
    fig, axes = _density_panels(samples, 3.5)
    with styled():
        for ax, (sample, dr) in zip(axes, samples, strict=False):
            g = flow[flow["sample"] == sample]
            a = g["A_d_at_unloading"].to_numpy(dtype=float)
            xmax = max(float(np.nanmax(np.abs(a))) * 1.05, 0.05) if a.size else 0.5
            handles = []
            for j, c in enumerate(sorted(g["csr"].unique())):
                gc = g[g["csr"] == c]
                col = run_color(j)
                pos = gc[gc["A_d_at_unloading"] > 0]
                neg = gc[gc["A_d_at_unloading"] < 0]
                ax.plot(pos["A_d_at_unloading"].abs(), 100 * pos["gamma_0"], "o", color=col,
                        mfc=col, ms=3.5, ls="none")
                ax.plot(neg["A_d_at_unloading"].abs(), 100 * neg["gamma_0"], "o", color=col,
                        mfc="white", ms=3.5, ls="none")
                handles.append(Line2D([], [], color=col, marker="o", ls="none",
                                      label=f"CSR {c:g}"))
            fs = fits[fits["sample"] == sample] if len(fits) else fits
            xl = np.linspace(0, xmax, 20)
            for r in fs.itertuples():
                if not math.isfinite(r.c1):
                    continue
                ls = "-" if r.sign > 0 else "--"
                ax.plot(xl, 100 * (r.c0 + r.c1 * xl), ls, color="black", lw=0.9)
                handles.append(Line2D([], [], color="black", ls=ls, lw=0.9, label=(
                    f"fit $A_d$ {'>' if r.sign > 0 else '<'} 0: {100 * r.c0:.2f} "
                    f"{'+' if r.c1 >= 0 else '−'} {abs(100 * r.c1):.1f}$|A_d|$ "
                    f"($R^2$ {r.r2:.2f}, n {r.n_points})")))
            handles += [Line2D([], [], color="0.3", marker="o", ls="none",
                               label="filled: $A_d$ > 0"),
                        Line2D([], [], color="0.3", marker="o", mfc="white", ls="none",
                               label="open: $A_d$ < 0")]
            if not len(g):
                _empty(ax, "no flow strains")
            ax.set_xlim(0, xmax)
            ax.set_ylim(bottom=0)
            ax.set_title(_dr_label(sample, dr))
            ax.set_xlabel(LABELS["abs_A_d_unl"])
            ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.2),
                      ncols=1, fontsize=6, borderaxespad=0.0)
        axes[0].set_ylabel(LABELS["gamma_0"])
    return fig


# ------------------------------------------------------------------------------------------
def liquefaction_state_figure(spread: pd.DataFrame) -> Figure:
    """Per case (against CSR, one series per density): (a) E_d and (b) A_d at initial
    liquefaction, (c) Z at consolidation (filled) and at initial liquefaction (open); bars are
    95 % intervals over seeds (:func:`~voidfabric.analysis.study.case_spread` table)."""
    fig, axes = new_figure(DOUBLE, 2.6, 1, 3)
    samples = _samples(spread)
    panels = (("E_d_liq", r"$E_d$ at initial liquefaction (–)", "(a)"),
              ("A_d_liq", r"$A_d$ at initial liquefaction (–)", "(b)"))
    with styled():
        for ax, (col_name, ylab, tag) in zip(axes[:2], panels, strict=True):
            for i, (sample, dr) in enumerate(samples):
                g = spread[spread["sample"] == sample].sort_values("csr")
                for r in g.itertuples():
                    m = getattr(r, col_name)
                    if not math.isfinite(m):
                        continue
                    ax.errorbar([r.csr], [m], yerr=_err(m, getattr(r, col_name + "_lo"),
                                                         getattr(r, col_name + "_hi")),
                                fmt=sample_marker(sample, i), color=run_color(i), capsize=2)
                ok = g[np.isfinite(g[col_name].to_numpy(dtype=float))]
                ax.plot(ok["csr"], ok[col_name], "-", color=run_color(i), lw=0.6,
                        label=_dr_label(sample, dr))
            ax.set_xlabel("CSR (–)")
            ax.set_ylabel(ylab)
            ax.set_title(tag)
        if axes[1].get_ylim()[0] < 0 < axes[1].get_ylim()[1]:
            axes[1].axhline(0.0, color="0.7", lw=0.5, zorder=0)
        cx = axes[2]
        for i, (sample, _dr) in enumerate(samples):
            g = spread[spread["sample"] == sample].sort_values("csr")
            for key, mfc in (("Z_cons", run_color(i)), ("Z_liq", "white")):
                for r in g.itertuples():
                    m = getattr(r, key)
                    if math.isfinite(m):
                        cx.errorbar([r.csr], [m], yerr=_err(m, getattr(r, key + "_lo"),
                                                             getattr(r, key + "_hi")),
                                    fmt=sample_marker(sample, i), color=run_color(i),
                                    mfc=mfc, capsize=2)
        cx.set_xlabel("CSR (–)")
        cx.set_ylabel(LABELS["Z"])
        cx.set_title("(c)")
        for ax in axes:  # room around the outermost markers: none sits on a spine
            ax.margins(x=0.1, y=0.12)
        handles = [Line2D([], [], color=run_color(i), marker=sample_marker(s, i),
                          label=_dr_label(s, d)) for i, (s, d) in enumerate(samples)]
        handles += [Line2D([], [], color="0.3", marker="o", ls="none",
                           label="(c) filled: $Z$ at consolidation"),
                    Line2D([], [], color="0.3", marker="o", mfc="white", ls="none",
                           label="(c) open: $Z$ at initial liquefaction")]
        if (spread.get("n_seeds", pd.Series([1])) > 1).any():
            handles.append(Line2D([], [], ls="none", marker="|", color="0.3", ms=8,
                                  label="bar: 95 % interval over seeds"))
        fig.legend(handles=handles, loc="outside lower center", ncols=3)
    return fig


# ------------------------------------------------------------------------------------------
def _mean_band(curves: list[tuple[np.ndarray, np.ndarray]], n: int = 200
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean and 95 % t band of several (x, y) curves on their common x range."""
    lo = max(float(np.nanmin(x)) for x, _ in curves)
    hi = min(float(np.nanmax(x)) for x, _ in curves)
    if not hi > lo:
        x, y = curves[0]
        return x, y, np.full_like(y, np.nan), np.full_like(y, np.nan)
    grid = np.linspace(lo, hi, n)
    ys = np.array([np.interp(grid, x, y) for x, y in curves])
    m = ys.mean(axis=0)
    bands = [t_interval(ys[:, k]) for k in range(n)]
    return grid, m, np.array([b.lo for b in bands]), np.array([b.hi for b in bands])


def descriptor_evolution_figure(trajectory: pd.DataFrame,
                                not_liquefied: dict[str, list[float]] | None = None) -> Figure:
    """E_d (top row) and A_d (bottom row) against N - N_L, one column per density, one curve
    per CSR (several seeds: their mean with a 95 % band over the common range).
    ``not_liquefied``: {sample: CSRs} of cases with no liquefied seed (named in the legend)."""
    not_liquefied = not_liquefied or {}
    samples = _samples(trajectory)
    n = max(len(samples), 1)
    fig, axes = new_figure(DOUBLE, 4.2, 2, n, sharex="col", squeeze=False)
    with styled():
        for j, (sample, dr) in enumerate(samples):
            g = trajectory[trajectory["sample"] == sample]
            for row, q in enumerate(("E_d", "A_d")):
                ax = axes[row, j]
                for c_i, c in enumerate(sorted(g["csr"].unique())):
                    gc = g[g["csr"] == c]
                    curves = []
                    for _run, gs in gc.groupby("run" if "run" in gc else "seed"):
                        gs = gs.sort_values("N_post")
                        curves.append((gs["N_post"].to_numpy(dtype=float),
                                       gs[q].to_numpy(dtype=float)))
                    col = run_color(c_i)
                    nseeds = len(curves)
                    if nseeds == 1:
                        ax.plot(*curves[0], "-", color=col, lw=0.7, label=f"CSR {c:g}")
                    else:
                        x, m, lo, hi = _mean_band(curves)
                        ax.plot(x, m, "-", color=col, lw=0.8,
                                label=f"CSR {c:g} (mean of {nseeds} runs, 95 % band)")
                        ax.fill_between(x, lo, hi, color=col, alpha=0.25, lw=0)
                ax.axvline(0.0, color="0.5", lw=0.6, ls=":")
                if q == "A_d":
                    ax.axhline(0.0, color="0.8", lw=0.5, zorder=0)
                    ax.set_xlabel(r"$N - N_L$ (cycles after liquefaction)")
                if j == 0:
                    ax.set_ylabel(LABELS[q])
                if row == 0:
                    ax.set_title(_dr_label(sample, dr))
            handles, _labels = axes[1, j].get_legend_handles_labels()
            for c in sorted(not_liquefied.get(sample, [])):
                handles.append(Line2D([], [], color="none", label=f"CSR {c:g}: not liquefied"))
            if handles:
                legend_below(axes[1, j], ncols=1, fontsize=6, handles=handles)
        if not samples:
            _empty(axes[0, 0], "no liquefied case")
    return fig


# ------------------------------------------------------------------------------------------
def gamma_stage_figure(stages: pd.DataFrame) -> Figure:
    """The gamma shape a of e_d / E_d at each stage of
    :data:`~voidfabric.analysis.study.STAGES`, one line per case (colour: density, marker:
    CSR), bars 95 % intervals over seeds (:func:`~voidfabric.analysis.study.stage_spread`).

    The scale is not drawn: the mean of e_d / E_d is 1 by construction and the
    maximum-likelihood gamma keeps the sample mean, so a b = 1 and b = 1 / a at every stage
    (the table of the study report lists both)."""
    fig, ax = new_figure(DOUBLE * 0.62, 3.0)
    keys = list(STAGES)
    labels = ["start", "before\nliq.", "initial\nliq.", "post-liq.\njammed", "post-liq.\nflowing"]
    samples = _samples(stages)
    handles = []
    with styled():
        cases = (stages[["case", "sample", "dr", "csr"]].drop_duplicates()
                 .sort_values(["dr", "csr"]) if len(stages) else [])
        offsets: dict[str, float] = {}
        n_cases = len(cases)
        for k, r in enumerate(cases.itertuples() if n_cases else []):
            offsets[r.case] = (k - (n_cases - 1) / 2) * min(0.06, 0.5 / max(n_cases, 1))
        for r in cases.itertuples() if n_cases else []:
            g = stages[stages["case"] == r.case].copy()
            g["x"] = g["stage"].map({s: i for i, s in enumerate(keys)})
            g = g.sort_values("x")
            col = _sample_color(samples, r.sample)
            csrs = sorted(stages[stages["sample"] == r.sample]["csr"].unique())
            mk = _CSR_MARKERS[csrs.index(r.csr) % 9]
            x = g["x"].to_numpy(dtype=float) + offsets[r.case]
            y = g["a"].to_numpy(dtype=float)
            lo, hi = g["a_lo"].to_numpy(dtype=float), g["a_hi"].to_numpy(dtype=float)
            yerr = np.vstack([np.where(np.isfinite(lo), y - lo, 0.0),
                              np.where(np.isfinite(hi), hi - y, 0.0)])
            ax.errorbar(x, y, yerr=yerr, fmt=mk + "-", color=col, lw=0.6, ms=3.5,
                        capsize=1.5, elinewidth=0.6)
            handles.append(Line2D([], [], color=col, marker=mk, lw=0.6, ms=3.5,
                                  label=f"{r.sample} CSR {r.csr:g}"))
        ax.set_xticks(range(len(keys)), labels)
        ax.set_xlim(-0.5, len(keys) - 0.5)
        ax.set_ylabel(r"Gamma shape $a$ of $e_d / E_d$ (–)")
        ax.set_title("Gamma fit of $e_d / E_d$ per stage (its scale is $b = 1/a$:\n"
                     "the mean of $e_d / E_d$ is 1)", fontsize=7)
        if handles:
            fig.legend(handles=handles, loc="outside lower center",
                       ncols=min(len(handles), 3), fontsize=6)
        else:
            _empty(ax, "no snapshots described")
    return fig


# ------------------------------------------------------------------------------------------
def reachable_states_figure(points: pd.DataFrame,
                            targets: Sequence[tuple[str, float, float]] = ()) -> Figure:
    """The (e, Z) region the two-target preparation reaches: Z after consolidation against e,
    one line per preconsolidation ratio OCR (points along it: compaction frictions, labelled),
    and ``targets`` as (label, e, Z) stars. ``points`` has columns ``e``, ``Z``, ``ocr``,
    ``friction`` (:func:`voidfabric.protocols.prepare.targets.reachable_states`)."""
    fig, ax = new_figure(DOUBLE * 0.62, 3.2)
    with styled():
        for i, (ocr, g) in enumerate(points.groupby("ocr", sort=True)):
            g = g.sort_values("friction")
            col = run_color(i)
            ax.plot(g["e"], g["Z"], "-o", color=col, ms=3.5, lw=1.0,
                    label="normally consolidated (OCR 1)" if ocr == 1 else f"OCR {ocr:g}")
            if ocr == 1:
                high = g[g["friction"] >= 0.5]
                for _, r in g[g["friction"] < 0.5].iterrows():
                    left = r["friction"] == 0
                    ax.annotate(f"μ = {r['friction']:g}", (r["e"], r["Z"]),
                                xytext=(-5, 4) if left else (5, 4), ha="right" if left
                                else "left", textcoords="offset points", fontsize=6.5,
                                color="0.35")
                if len(high):  # the loosest compactions collapse to one state: one label
                    ax.annotate("μ = " + ", ".join(f"{m:g}" for m in high["friction"]),
                                (high["e"].max(), high["Z"].min()), xytext=(3, -3),
                                textcoords="offset points", fontsize=6.5, color="0.35",
                                ha="left", va="top")
        for j, (label, e, z) in enumerate(targets):
            ax.plot([e], [z], ["*", "P", "X", "D"][j % 4], color="k" if j == 0 else "0.35",
                    ms=9 if j == 0 else 6, lw=0, label=label)
        if len(points):  # room for the labels above the densest and below the loosest points
            zs = [*points["Z"], *(t[2] for t in targets)]
            es = [*points["e"], *(t[1] for t in targets)]
            ax.set_ylim(min(zs) - 0.12, max(zs) + 0.07)
            ax.set_xlim(min(es) - 0.006, max(es) + 0.012)
        ax.set_xlabel("Void ratio after consolidation, $e$ (–)")
        ax.set_ylabel("Coordination number, $Z$ (–)")
        ax.set_title("Reachable states at 100 kPa: compaction friction μ and\n"
                     "preconsolidation ratio OCR (Z falls with OCR at a fixed e)")
        legend_below(ax, ncols=2)
    return fig
