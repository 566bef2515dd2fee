"""The report of one run and the comparison of several: figures, summary.json, Markdown.

:func:`write_report` draws every single-run figure family of docs/explanation/figures.md from a
:class:`voidfabric.analysis.summary.RunAnalysis`, writes ``summary.json`` (SI values and a
``units`` object), CSV tables and ``report.md``, which embeds the figures and states the key
numbers. :func:`write_comparison` does the multi-run figures and a table (CSV and Markdown).
Both work on partial runs: a figure that cannot be drawn is replaced by a placeholder that says
what is missing, and the report lists what is missing.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from ..analysis.events import liquefaction_phrase
from ..analysis.summary import RunAnalysis, compare_table
from ..errors import ConfigError, WriteError
from .descriptors import (
    achieved_dr,
    case_label,
    plot_descriptor_evolution,
    plot_ed_density,
    plot_flow_strain_vs_Ad,
    plot_hsl_comparison,
    plot_rose,
    plot_trajectory,
)
from .fabric import plot_cells, plot_rtheta
from .forcechains import plot_force_chains
from .response import (
    empty_figure,
    plot_coordination,
    plot_cycle_descriptors,
    plot_flow_hardening_split,
    plot_stress_strain,
)
from .style import save_figures

#: ``progress(phase, done, total)``: ``done`` of ``total`` items of ``phase`` are complete
Progress = Callable[[str, int, int], None]

__all__ = ["FIGURES", "compare_folders", "fmt", "write_comparison", "write_report"]

#: single-run figures: file stem -> caption
FIGURES: dict[str, str] = {
    "stress_strain": "Stress–strain curve and stress path; post-liquefaction part coloured by "
                     "the cycles counted from initial liquefaction.",
    "flow_hardening_split": "Flow strain γ0 (unloading point to jamming point) and hardening "
                            "strain γd (jamming point to the next reversal) of one "
                            "post-liquefaction cycle.",
    "descriptor_evolution": "E_d and A_d against the number of cycles, with the "
                            "post-liquefaction part enlarged.",
    "ed_density": "Probability density of e_d / E_d at chosen stages with gamma fits.",
    "cycle_descriptors": "τ, E_d and A_d within one post-liquefaction cycle (flow states "
                         "shaded).",
    "rose": "f(θ_d) rose diagrams at the chosen stages.",
    "coordination": "Coordination number Z against γ and against τ.",
    "force_chains": "Force-chain networks at Z ≈ 1 and Z ≈ 2.",
    "trajectory": "(A_d, E_d) trajectory with post-liquefaction cycle labels, jamming points "
                  "and the hardening state line.",
    "flow_strain_vs_Ad": "|A_d| at unloading against the following flow strain γ0.",
    "tessellation": "The tessellated packing at a post-liquefaction jammed stage (bars along "
                    "θ_d, width growing with e_d).",
    "rtheta": "r(θ) of one cell with its second-harmonic approximation.",
}


def _title(a: RunAnalysis) -> str:
    """The title of a run's figures: its case, the size of the sample, the Dr it reached."""
    text = case_label(a)
    n = (a.config.get("sample") or {}).get("n_particles") if isinstance(a.config, dict) else None
    if isinstance(n, int):
        text += f", {n:,} disks"
    got = achieved_dr(a)
    if got is not None:
        text += f"; the sample reached Dr = {100 * got:.1f} %"
    return text


def fmt(v: Any, spec: str = ".4g") -> str:
    """``v`` for a table: floats with ``spec``, "–" for None and non-finite, others as str."""
    if v is None:
        return "–"
    if isinstance(v, float):
        return "–" if not math.isfinite(v) else format(v, spec)
    return str(v)


def _safe(make: Callable[[], Figure], what: str, missing: list[str]) -> Figure:
    try:
        return make()
    except Exception as exc:  # one figure must not sink the whole report
        missing.append(f"figure {what} failed: {type(exc).__name__}: {exc}")
        return empty_figure(f"{what}: not available\n({type(exc).__name__})")


class _Only(dict):
    """A dict of figures that only keeps (and only asks to draw) the selected stems."""

    def __init__(self, only: Sequence[str] | None) -> None:
        super().__init__()
        self.only = None if only is None else set(only)

    def __setitem__(self, key: str, value: Figure) -> None:
        if self.wants(key):
            super().__setitem__(key, value)

    def wants(self, key: str) -> bool:
        return self.only is None or key in self.only


#: the figures drawn from a full description of one snapshot
_FROM_DESCRIPTION = ("tessellation", "rtheta")


def _figures(a: RunAnalysis, missing: list[str], only: Sequence[str] | None = None,
             progress: Progress | None = None) -> dict[str, Figure]:
    s, ev = a.series, a.events
    figs = _Only(only)
    desc = [st for st in a.stages if st.description is not None]
    total = sum(figs.wants(k) for k in FIGURES if desc or k not in _FROM_DESCRIPTION)
    drawn = [0]
    if progress is not None:
        progress("drawing figures", 0, total)

    def _maybe(make: Callable[[], Figure], what: str, missing: list[str]) -> Figure | None:
        if not figs.wants(what):
            return None
        fig = _safe(make, what, missing)
        drawn[0] += 1
        if progress is not None:
            progress("drawing figures", drawn[0], total)
        return fig

    figs["stress_strain"] = _maybe(lambda: plot_stress_strain(s, ev, tau_cyc=a.tau_cyc,
                                                             title=_title(a)),
                                  "stress_strain", missing)
    figs["flow_hardening_split"] = _maybe(lambda: plot_flow_hardening_split(
        s, ev, tau_cyc=a.tau_cyc), "flow_hardening_split", missing)
    figs["descriptor_evolution"] = _maybe(lambda: plot_descriptor_evolution([a]),
                                         "descriptor_evolution", missing)
    figs["ed_density"] = _maybe(lambda: plot_ed_density(
        [(st.label, st.x, st.gamma_fit) for st in a.stages]), "ed_density", missing)
    figs["cycle_descriptors"] = _maybe(lambda: plot_cycle_descriptors(s, ev),
                                      "cycle_descriptors", missing)
    figs["rose"] = _maybe(lambda: plot_rose([(st.label, st.rose) for st in a.stages]), "rose",
                         missing)
    figs["coordination"] = _maybe(lambda: plot_coordination(s, ev), "coordination", missing)

    def chains() -> Figure:
        groups: dict[str, list] = {}  # snapshot label -> [targets, ref, Z]
        for zt, ref, z in a.force_chain_refs():
            groups.setdefault(ref.label, [[], ref, z])[0].append(f"{zt:g}")
        note = ", after liquefaction" if a.events.liquefied else \
            "\n(not liquefied: the nearest Z recorded)"
        panels = [(f"({'abcdefgh'[k]}) nearest to Z = {' and '.join(t)}: Z = {z:.2f}{note}",
                   ref.load()) for k, (t, ref, z) in enumerate(groups.values())]
        return plot_force_chains(panels)

    figs["force_chains"] = _maybe(chains, "force_chains", missing)
    figs["trajectory"] = _maybe(lambda: plot_trajectory(s, ev, a.hsl), "trajectory", missing)
    figs["flow_strain_vs_Ad"] = _maybe(lambda: plot_flow_strain_vs_Ad([a]), "flow_strain_vs_Ad",
                                      missing)
    if desc and (figs.wants("tessellation") or figs.wants("rtheta")):
        st = desc[-1]
        figs["tessellation"] = _maybe(lambda: plot_cells(
            st.description, title=st.label),
            "tessellation", missing)
        # the particle whose e_d is nearest the median: a typical cell
        e_d = np.asarray(st.description.e_d, float)
        i = int(np.nanargmin(np.abs(e_d - np.nanmedian(e_d))))
        figs["rtheta"] = _maybe(lambda: plot_rtheta(st.description, i), "rtheta", missing)
    return dict(figs)


def _md_table(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join(" --- " for _ in cols) + "|"]
    for _, row in df.iterrows():
        lines.append("| " + " | ".join(fmt(row[c]) if not isinstance(row[c], float)
                                       else fmt(row[c], ".4g") for c in cols) + " |")
    return "\n".join(lines)


def write_report(a: RunAnalysis, out: str | Path, formats: Sequence[str] = ("png", "pdf"),
                 dpi: float | None = None, figures: Sequence[str] | None = None,
                 progress: Progress | None = None) -> dict[str, Any]:
    """Write the report of one run into ``out``; return the summary dict (also summary.json).

    ``formats`` of the figures; ``dpi`` of the raster ones (default 300); ``figures`` a subset
    of :data:`FIGURES` stems to draw (default all). ``progress(phase, done, total)`` hears of
    each figure drawn (``"drawing figures"``) and saved (``"saving figures"``, in every
    format); with it the figures are saved one after the other in this process.
    """
    unknown = sorted(set(figures or ()) - set(FIGURES))
    if unknown:
        raise ConfigError(f"--figures: unknown figure(s) {', '.join(unknown)}; choose from "
                          f"{', '.join(FIGURES)}")
    out = Path(out)
    try:
        return _write_report_files(a, out, formats, dpi, figures, progress)
    except OSError as exc:
        raise _write_error(exc, out, "the report") from None


def _write_error(exc: OSError, out: Path, what: str) -> WriteError:
    """One line naming the path that could not be written and why."""
    return WriteError(f"{exc.filename or out}: cannot write {what} ({exc.strerror or exc})")


def _save_counted(figs: dict[str, Figure], figdir: Path, formats: Sequence[str],
                  dpi: float | None, progress: Progress | None) -> dict[str, list[Path]]:
    """:func:`save_figures`, one figure at a time when someone hears of the progress."""
    if progress is None:
        return save_figures(figs, figdir, formats, dpi)
    saved: dict[str, list[Path]] = {}
    progress("saving figures", 0, len(figs))
    for k, (stem, fig) in enumerate(figs.items(), 1):
        saved.update(save_figures({stem: fig}, figdir, formats, dpi, processes=1))
        progress("saving figures", k, len(figs))
    return saved


def _write_report_files(a: RunAnalysis, out: Path, formats: Sequence[str], dpi: float | None,
                        figures: Sequence[str] | None, progress: Progress | None = None
                        ) -> dict[str, Any]:
    figdir = out / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    missing = list(a.missing)
    # a run without records yet gets its note (in ``missing``) and no empty figures
    figs = _figures(a, missing, figures, progress) if len(a.series) else {}
    written = {stem: [str(p.relative_to(out)) for p in paths]
               for stem, paths in _save_counted(figs, figdir, formats, dpi, progress).items()}
    summary = a.summary()
    summary["missing"] = missing
    summary["figures"] = written
    (out / "summary.json").write_text(json.dumps(summary, indent=1, allow_nan=False))
    hc = a.events.half_cycles_frame()
    hc.to_csv(out / "flow_strains.csv", index=False)
    a.events.jamming_frame().to_csv(out / "jamming_points.csv", index=False)
    (out / "report.md").write_text(_report_md(a, summary, written))
    return summary


def _report_md(a: RunAnalysis, s: dict[str, Any], figs: dict[str, list[str]]) -> str:
    """report.md of the run ``a``: its summary ``s`` (:meth:`RunAnalysis.summary` with
    ``missing``) as Markdown sections, and the figures ``figs`` (stem -> paths written)."""
    L = _md_header(a, s)
    L += _md_key_numbers(a, s)
    L += _md_flow_strains(s["flow_strains"])
    L += _md_gamma_fits(s["gamma_fit"])
    if s["missing"]:
        L += ["## What is missing", ""] + [f"- {m}" for m in s["missing"]] + [""]
    L += _md_figures(figs)
    L.append("Units: stresses in kPa and strains in % in this page; summary.json is in SI "
             "(see its `units`).")
    return "\n".join(L) + "\n"


def _md_header(a: RunAnalysis, s: dict[str, Any]) -> list[str]:
    """The report's title, run folder and status, and the table of the case."""
    c = s["case"]
    L = [f"# voidfabric report: {a.label}", "", f"{_title(a)}.", ""]
    st = a.status
    L.append(f"Run folder: `{a.path}` — status **{st.get('state', '?')}**"
             + (f" ({st.get('reason')})" if st.get("reason") else ""))
    got = achieved_dr(a)
    L += ["", "| sample | nominal Dr (%) | Dr reached (%) | CSR | τ_cyc (kPa) | particles "
          "| records | reversals |",
          "| --- | --- | --- | --- | --- | --- | --- | --- |",
          f"| {c.get('sample')} | {fmt((c.get('target_dr') or math.nan) * 100, '.0f')} | "
          f"{fmt(100 * got if got is not None else None, '.1f')} | "
          f"{fmt(c.get('csr'), '.3g')} | {fmt((c.get('tau_cyc') or math.nan) / 1e3, '.3g')} | "
          f"{fmt(c.get('n_particles'))} | {s['n_records']} | {s['n_reversals']} |", ""]
    return L


def _md_key_numbers(a: RunAnalysis, s: dict[str, Any]) -> list[str]:
    """The "Key numbers" section: liquefaction, the hardening state line and the flow-strain
    fits."""
    L = ["## Key numbers"]
    L += _md_liquefaction(a, s["initial_liquefaction"], s["flow_strains"])
    L += _md_hsl(s["hsl"])
    L += _md_flow_strain_fits(s["flow_strain_fit"])
    L.append("")
    return L


def _md_liquefaction(a: RunAnalysis, liq: dict[str, Any] | None,
                     flow_strains: list[dict[str, Any]]) -> list[str]:
    """Initial liquefaction (or its absence) and the cycles recorded after it, with the
    number of post-liquefaction half cycles (``flow_strains``: one row each)."""
    if not liq:
        return ["- **Not liquefied** in the records so far."]
    phrase = liquefaction_phrase(liq["cycles"], liq["cycle"])
    L = [f"- **{phrase[0].upper()}{phrase[1:]}** (σ'_v < {liq['threshold'] / 1e3:g} "
         f"kPa; γ = {fmt(liq['gamma'] * 100, '.3f')} %, Z = {fmt(liq['Z'], '.2f')})."]
    pc = a.series["post_cycle"].to_numpy(float) if "post_cycle" in a.series else None
    if pc is not None and len(pc) and np.nanmax(pc) >= 1:
        done = int(np.nanmax(pc)) - 1
        L.append(f"- Cycles after the cycle of liquefaction: **{done}** complete (the "
                 f"series' `post_cycle`, 0 in the cycle in which liquefaction happened); "
                 f"{len(flow_strains)} post-liquefaction half cycles (half cycle h "
                 f"starts at the h-th reversal after liquefaction).")
    else:
        L.append(f"- Post-liquefaction half cycles: {len(flow_strains)}.")
    return L


def _md_hsl(h: dict[str, Any]) -> list[str]:
    """The hardening state line E_d = E_0 - k |A_d| and its classifier's accuracy."""
    if h.get("E_0") is None:
        return [f"- Hardening state line: not available ({h['n_points']} jamming points)."]
    conf = h["classification"]["confusion"]
    op = "−" if h["k"] >= 0 else "+"
    return [f"- **Hardening state line**: E_d = {h['E_0']:.4f} {op} {abs(h['k']):.4f} |A_d| "
            f"(R² = {fmt(h['r2'], '.3f')}, {h['n_points']} jamming points).",
            f"- HSL classifier vs Z ≥ 2 over {h['classification']['n_records']} "
            f"post-liquefaction records: accuracy **{fmt(h['accuracy'], '.3f')}** "
            f"(hardening→hardening {conf['hardening_as_hardening']}, flow→flow "
            f"{conf['flow_as_flow']}, flow→hardening {conf['flow_as_hardening']}, "
            f"hardening→flow {conf['hardening_as_flow']})."]


def _md_flow_strain_fits(fits: dict[str, Any]) -> list[str]:
    """The linear and power fits of the flow strain γ0 against |A_d| at unloading, for each
    sign of A_d that has one."""
    ff, fp = fits["linear"], fits["power"]
    L = []
    for key, name in (("positive", "A_d > 0"), ("negative", "A_d < 0")):
        f, p = ff[key], fp[key]
        if f.get("c1") is not None:
            pc_ = p.get("c")
            L.append(f"- γ0 (%) vs |A_d| at unloading ({name}, {f['n_points']} points): "
                     f"linear γ0 = {100 * f['c0']:.4g} + {100 * f['c1']:.4g} |A_d| "
                     f"(R² = {fmt(f['r2'], '.3f')}); power γ0 = "
                     f"{fmt(100 * pc_ if pc_ is not None else None)} "
                     f"|A_d|^{fmt(p.get('m'), '.3g')} (R² = {fmt(p.get('r2'), '.3f')}).")
    return L


def _md_flow_strains(rows: list[dict[str, Any]]) -> list[str]:
    """The table of flow and hardening strains per post-liquefaction half cycle (none
    without rows)."""
    if not rows:
        return []
    L = ["## Flow and hardening strains per post-liquefaction half cycle", "",
         "| half cycle | post cycle | sign | γ0 (%) | γd (%) | A_d at unloading | note |",
         "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        g0 = r["gamma_0"] * 100 if r["gamma_0"] is not None else None
        gd = r["gamma_d"] * 100 if r["gamma_d"] is not None else None
        L.append(f"| {r['half_cycle']} | {r['post_cycle']} | {r['sign']:+d} | "
                 f"{fmt(g0, '.3f')} | {fmt(gd, '.3f')} | "
                 f"{fmt(r['A_d_at_unloading'], '.4f')} | {r['note']} |")
    L.append("")
    return L


def _md_gamma_fits(rows: list[dict[str, Any]]) -> list[str]:
    """The table of the gamma-distribution fits of e_d / E_d per stage (none without
    rows)."""
    if not rows:
        return []
    L = ["## Gamma fits of e_d / E_d", "",
         "| stage | snapshot | γ (%) | Z | E_d | a | b | KS |", "| --- " * 8 + "|"]
    for g in rows:
        L.append(f"| {g['stage']} | {g['snapshot']} | {fmt(g['gamma'] * 100, '.3f')} | "
                 f"{fmt(g['Z'], '.2f')} | {fmt(g['E_d'], '.4f')} | {fmt(g['a'], '.3f')} |"
                 f" {fmt(g['b'], '.4f')} | {fmt(g['ks_statistic'], '.3f')} |")
    L.append("")
    return L


def _md_figures(figs: dict[str, list[str]]) -> list[str]:
    """The "Figures" section: each figure's caption, its PDF link when written, and its
    PNG (else its first file) shown."""
    L = ["## Figures", ""]
    for stem, paths in figs.items():
        png = next((p for p in paths if p.endswith(".png")), paths[0])
        pdf = next((p for p in paths if p.endswith(".pdf")), None)
        L.append(f"### {stem}")
        L.append(f"{FIGURES.get(stem, '')}" + (f" ([PDF]({pdf}))" if pdf else ""))
        L += ["", f"![{stem}]({png})", ""]
    return L


def write_comparison(analyses: Sequence[RunAnalysis], out: str | Path,
                     formats: Sequence[str] = ("png", "pdf"), dpi: float | None = None
                     ) -> pd.DataFrame:
    """Multi-run figures and the table (CSV + Markdown) into ``out``; return the table."""
    out = Path(out)
    try:
        return _write_comparison_files(list(analyses), out, formats, dpi)
    except OSError as exc:
        raise _write_error(exc, out, "the comparison") from None


def _write_comparison_files(analyses: list[RunAnalysis], out: Path, formats: Sequence[str],
                            dpi: float | None) -> pd.DataFrame:
    figdir = out / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    missing: list[str] = []
    figs: dict[str, Figure] = {}
    figs["descriptor_evolution_all"] = _safe(lambda: plot_descriptor_evolution(analyses),
                                             "descriptor_evolution_all", missing)
    samples = sorted({a.sample for a in analyses})
    if len(samples) > 1:
        for smp in samples:
            group = [a for a in analyses if a.sample == smp]
            figs[f"descriptor_evolution_{smp}"] = _safe(
                lambda g=group: plot_descriptor_evolution(g), f"descriptor_evolution_{smp}",
                missing)
    figs["hsl_comparison"] = _safe(lambda: plot_hsl_comparison(analyses), "hsl_comparison",
                                   missing)
    figs["flow_strain_vs_Ad"] = _safe(lambda: plot_flow_strain_vs_Ad(analyses),
                                      "flow_strain_vs_Ad", missing)
    for which, title in (("start of shearing", "at the start of shearing"),
                         ("post-liq. flow", "post-liquefaction flow state")):
        st = [(a.label, s.x, s.gamma_fit) for a in analyses for s in a.stages
              if s.label.startswith(which)]
        stem = "ed_density_" + ("start" if which.startswith("start") else "flow")
        figs[stem] = _safe(lambda st=st, t=title: plot_ed_density(st, title=t), stem, missing)
    written = {stem: [str(p.relative_to(out)) for p in paths]
               for stem, paths in save_figures(figs, figdir, formats, dpi).items()}
    table = compare_table(analyses)
    table.to_csv(out / "comparison.csv", index=False)
    md = ["# voidfabric comparison", "", f"{len(analyses)} runs.", "", _md_table(table), ""]
    notes = [(a.label, m) for a in analyses for m in a.missing] + [("figures", m)
                                                                    for m in missing]
    if notes:
        md += ["## What is missing", ""] + [f"- **{lab}**: {m}" for lab, m in notes] + [""]
    md += ["## Figures", ""]
    for stem, paths in written.items():
        png = next((p for p in paths if p.endswith(".png")), paths[0])
        md += [f"### {stem}", "", f"![{stem}]({png})", ""]
    (out / "comparison.md").write_text("\n".join(md) + "\n")
    return table


def compare_folders(paths: Sequence[str | Path], out: str | Path, *,
                    formats: Sequence[str] = ("png", "pdf"), dpi: float | None = None,
                    describe: bool = True,
                    warn: Callable[[str], None] | None = None) -> pd.DataFrame:
    """Load and analyse run folders and write their comparison into ``out``; the table.

    A folder that cannot be read, or has no records yet, is reported through ``warn`` (one
    line) and left out; it is an error (RunStoreError) only when none is left.
    """
    from ..analysis.summary import analyze, load_run_retrying
    from ..errors import RunStoreError

    analyses = []
    for p in paths:
        try:
            a = analyze(load_run_retrying(p), describe=describe)
        except RunStoreError as exc:
            if warn is not None:
                warn(f"skipping {p}: {exc}")
            continue
        if len(a.series):
            analyses.append(a)
        elif warn is not None:
            warn(f"skipping {p}: no records yet (status {a.status.get('state', '?')})")
    if not analyses:
        raise RunStoreError(f"none of the {len(paths)} run folder(s) has records to compare")
    return write_comparison(analyses, out, formats=formats, dpi=dpi)
