"""The whole study: the cases of the study's Table 1 on a sweep, then the findings across cases.

```python
from voidfabric.study import run_study, write_study_report
res = run_study(parse_cases(None, seeds=1), "runs/study", workers=2)   # runs, then reports
write_study_report("runs/study")                                      # report only
```

* :func:`run_study` runs the cases with :func:`voidfabric.sweep.run_sweep` (Dask: a local
  cluster or a scheduler address; a live table; resumable: finished cases are skipped,
  unfinished ones resume from their last checkpoint), then writes the report.
* :func:`write_study_report` analyses every case folder under ``OUT`` (each
  :func:`voidfabric.analysis.summary.analyze`; folders that cannot be read are listed, not
  fatal), computes the cross-case statistics of :mod:`voidfabric.analysis.study`, and writes
  ``OUT/report/study.md``, ``OUT/report/study.json``, the tables as CSV and the figures of
  :mod:`voidfabric.plots.study` as PNG and PDF. The report covers every case folder found in
  ``OUT``, so a later ``--cases Dr62:0.25 --seeds 3`` into the same folder adds its seeds.
* ``reference``: a TOML file of published values (:func:`read_reference`), shown next to the
  measured ones with their ratio.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from .errors import ConfigError, VoidfabricError

if TYPE_CHECKING:
    from .sweep import CaseResult, CaseRunner

__all__ = ["StudyReport", "StudyResult", "collect_cases", "read_reference", "run_study",
           "write_study_report"]


def read_reference(path: str | Path) -> dict[str, dict[str, float]]:
    """Published values from a TOML file, checked (one line ConfigError naming the file):

    ```toml
    ["Dr62:0.25"]          # a case, as --cases names it
    N_L = 24               # any of voidfabric.analysis.study.CASE_QUANTITIES
    E_0 = 0.33
    [Dr62]                 # a density: SAMPLE_QUANTITIES (pooled E_0, k, gamma_0_max, CSR_15)
    CSR_15 = 0.24
    ```
    """
    import sys

    from .analysis.study import validate_reference

    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"--reference {p}: no such file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: not valid TOML ({str(exc).splitlines()[0]})") from None
    return validate_reference(data, str(p))


def _case_folders(out: Path) -> list[Path]:
    """Case folders in ``out``: subfolders with a config.json (not the ones set aside)."""
    if not out.is_dir():
        return []
    return sorted(p for p in out.iterdir()
                  if p.is_dir() and ".broken-" not in p.name and (p / "config.json").is_file())


def collect_cases(out: str | Path, *, describe: bool = True,
                  only: Sequence[str] | None = None) -> tuple[dict[str, pd.DataFrame],
                                                              list[str]]:
    """The study tables (:func:`voidfabric.analysis.study.concat_tables`) of every case folder
    in ``out`` (``only``: just these folder names), and a list of problems (one line each)."""
    from .analysis.study import case_tables, concat_tables
    from .analysis.summary import analyze, load_run_retrying

    parts, problems = [], []
    for folder in _case_folders(Path(out)):
        if only is not None and folder.name not in only:
            continue
        try:
            run = load_run_retrying(folder, tries=2, wait=0.5)
            a = analyze(run, describe=describe)
            # Z at consolidation: the record just before shearing
            t = case_tables(a, preparation=run.preparation)
        except Exception as exc:  # one unreadable case must not sink the study's report
            problems.append(f"{folder.name}: not analysed: {type(exc).__name__}: {exc}"[:300])
            continue
        parts.append(t)
        for m in a.missing:
            problems.append(f"{folder.name}: {m}")
    return concat_tables(parts), problems


@dataclass
class StudyReport:
    """The report: its folder, the tables, the statistics, figures and problems."""

    folder: Path
    tables: dict[str, pd.DataFrame]
    results: dict[str, Any]
    figures: dict[str, list[str]] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    @property
    def markdown(self) -> Path:
        """``study.md``."""
        return self.folder / "study.md"


def _records(df: pd.DataFrame) -> list[dict[str, Any]]:
    from ._json import to_plain

    return [to_plain(r) for r in df.to_dict("records")] if len(df) else []


def study_results(tables: dict[str, pd.DataFrame],
                  reference: dict[str, dict[str, float]] | None = None,
                  confidence: float = 0.95) -> dict[str, Any]:
    """Every cross-case statistic of the tables, as DataFrames and result objects."""
    from .analysis import study as st

    cases = tables["cases"]
    res: dict[str, Any] = {}
    res["spread"] = st.case_spread(cases, confidence) if len(cases) else pd.DataFrame()
    res["curve"] = st.resistance_curve(cases, confidence) if len(cases) else pd.DataFrame(
        columns=["case", "sample", "dr", "csr", "censored", "N_L", "n_seeds"])
    res["resistance"] = st.fit_resistance(cases, confidence) if len(cases) else []
    jam = tables["jamming"]
    res["uniqueness"] = ({s: st.hsl_uniqueness(g) for s, g in jam.groupby("sample")}
                         if len(jam) else {})
    res["lines"] = st.density_lines(jam) if len(jam) else pd.DataFrame(
        columns=["sample", "dr", "E_0", "E_0_se", "k", "k_se"])
    if len(res["lines"]) and "dr_achieved" in cases.columns:
        achieved = cases.groupby("sample")["dr_achieved"].mean()
        res["lines"]["dr_achieved"] = res["lines"]["sample"].map(achieved)
    res["e0_fit"] = st.e0_against_dr(res["lines"]) if len(res["lines"]) else {}
    flow = tables["flow"]
    res["flow_fits"] = st.flow_strain_fits(flow) if len(flow) else pd.DataFrame(
        columns=["sample", "dr", "sign", "c0", "c1", "r2", "n_points"])
    if len(cases):
        res["largest_case"], res["largest_density"] = st.largest_flow_strains(cases, confidence)
    else:
        res["largest_case"] = res["largest_density"] = pd.DataFrame()
    res["stages"] = st.stage_spread(tables["stages"], confidence)
    res["reference"] = None
    if reference:
        measured = st.measured_values(res["spread"], res["stages"], res["lines"],
                                      res["largest_density"], res["resistance"], cases)
        res["reference"] = st.compare_reference(measured, reference)
    return res


def _fmt(v: Any, spec: str = ".3g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return format(float(v), spec)
    return str(v)


def _interval(m: Any, lo: Any, hi: Any, spec: str = ".3g", scale: float = 1.0, *,
              open_bound: bool = False) -> str:
    """'mean [lo, hi]' times ``scale``; just the mean without an interval; '–' without a
    mean. ``open_bound``: an interval with one bound shows '–' for the other (a band that
    does not close on that side)."""
    m, lo, hi = (math.nan if v is None else float(v) for v in (m, lo, hi))
    if not math.isfinite(m):
        return "–"
    s = format(m * scale, spec)
    shown = (math.isfinite(lo) or math.isfinite(hi)) if open_bound else (
        math.isfinite(lo) and math.isfinite(hi))
    if shown:
        s += f" [{_fmt(lo * scale, spec)}, {_fmt(hi * scale, spec)}]"
    return s


def _ci(r: Any, key: str, spec: str = ".3g", scale: float = 1.0, *,
        open_bound: bool = False) -> str:
    """'mean [lo, hi]' of ``r[key]`` and its ``_lo``/``_hi`` (or just the mean with one seed);
    ``open_bound`` as for :func:`_interval`."""
    return _interval(r.get(key), r.get(f"{key}_lo"), r.get(f"{key}_hi"), spec, scale,
                     open_bound=open_bound)


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def _markdown(tables: dict[str, pd.DataFrame], res: dict[str, Any],
              figs: dict[str, list[str]], problems: list[str], meta: dict[str, Any]) -> str:
    """study.md: a header, then one section per part of the study (the ``_md_*`` functions,
    each given the run table, the per-case spread and the cross-case results)."""
    cases = tables["cases"]
    sp = res["spread"]
    L: list[str] = ["# voidfabric study", ""]
    n_runs = len(cases)
    L.append(f"{n_runs} run(s) of {len(sp)} case(s) in `{meta.get('out', '')}`"
             f" (report written {meta.get('written', '')}). Numbers with several seeds are "
             "the mean and, in brackets, the 95 % t interval over the seeds; for N_L, which "
             "scatters by factors, the geometric mean and the interval of log N_L.")
    made_by = meta.get("software") or []
    if made_by:
        L.append("")
        L.append("Runs made by " + "; ".join(made_by) + ".")
    L.append("")
    L += _md_cases(cases, sp, res)
    L += _md_resistance(cases, sp, res)
    L += _md_hsl(cases, sp, res)
    L += _md_flow_strain(cases, sp, res)
    L += _md_descriptors(cases, sp, res)
    L += _md_gamma(cases, sp, res)
    L += _md_reference(cases, sp, res)
    L += _md_notes(problems)
    return "\n".join(L) + "\n"


def _md_cases(cases: pd.DataFrame, sp: pd.DataFrame, res: dict[str, Any]) -> list[str]:
    """The case table and the samples at the start of shearing."""
    L: list[str] = []
    L += ["## Cases", ""]
    rows = []
    for r in (sp.to_dict("records") if len(sp) else []):
        nl = _ci(r, "N_L", ".3g")
        if r["n_liquefied"] < r["n_seeds"]:
            nl = (f"> {r['N_reached_max']:.0f} ({r['n_seeds'] - r['n_liquefied']} of "
                  f"{r['n_seeds']} not liquefied)" + ("" if nl == "–" else f"; liquefied: {nl}"))
        npart = sorted({int(v) for v in cases.loc[cases["case"] == r["case"], "n_particles"]
                        if v is not None and v == v})
        rows.append([r["case"], f"{100 * r['dr']:.0f}", f"{r['csr']:g}",
                     "/".join(str(v) for v in npart) or "–", str(r["n_seeds"]), nl,
                     _fmt(r["cycle_limit"], ".0f"), _ci(r, "E_d_liq", ".4f"),
                     _ci(r, "A_d_liq", ".3f"), _ci(r, "Z_cons", ".2f"), _ci(r, "Z_liq", ".2f"),
                     _fmt(r["wall_s"], ".0f")])
    L.append(_table(["case", "Dr (%)", "CSR", "particles", "seeds", "N_L (cycles)",
                     "cycle limit",
                     "E_d at liq.", "A_d at liq.", "Z consolidated", "Z at liq.",
                     "wall per run, mean (s)"], rows))
    L.append("")
    rows = [[r["case"], f"{100 * r['dr']:.0f}", _ci(r, "dr_achieved", ".1f", 100.0),
             _ci(r, "e_cons", ".4f"), _ci(r, "Z_cons", ".2f"), _ci(r, "Z_nr_cons", ".2f"),
             _ci(r, "a_c_cons", ".3f"), _ci(r, "E_d_cons", ".4f"), _ci(r, "A_d_cons", ".3f")]
            for r in (sp.to_dict("records") if len(sp) else [])]
    L += ["The samples at the start of shearing (after consolidation to sigma'_v0): nominal and "
          "achieved Dr (from the achieved void ratio e and the limits the target was stated "
          "with), Z with and without rattlers, the contact-normal anisotropy a_c and the "
          "particle-void descriptors.", "",
          _table(["case", "nominal Dr (%)", "achieved Dr (%)", "e", "Z", "Z without rattlers",
                  "a_c", "E_d", "A_d"], rows), ""]
    return L


def _md_resistance(cases: pd.DataFrame, sp: pd.DataFrame, res: dict[str, Any]) -> list[str]:
    """The resistance fits per density."""
    L: list[str] = []
    L += ["## Liquefaction resistance", "", "![resistance](resistance.png)", ""]
    rows = [[r.sample, f"{100 * r.dr:.0f}", _fmt(r.A, ".4f"),
             _interval(r.b, r.b_lo, r.b_hi, ".3f", open_bound=True),
             str(r.n), str(r.n_runs), _fmt(r.r2, ".3f"),
             _interval(r.CSR_15, r.CSR_15_lo, r.CSR_15_hi, ".3f", open_bound=True),
             "few points: read with care" if r.few_points else ""]
            for r in res["resistance"]]
    L.append("Fit log N_L = alpha + beta log CSR over every liquefied run of each density (the "
             "seeds are replicate points), written as CSR = A N_L^(-b) with b = -1/beta; "
             "CSR_15 liquefies in 15 cycles. Brackets: 95 % t intervals with n_runs - 2 "
             "degrees of freedom (– where there are none; an open bound where the band does "
             "not close). A fit from fewer than four runs or three CSRs is flagged. Cases "
             "that did not liquefy within their cycle limit are drawn as open markers with an "
             "arrow (N_L > cycles reached) and are not fitted.")
    L += ["", _table(["sample", "Dr (%)", "A", "b", "CSRs", "runs", "R^2", "CSR_15", ""],
                     rows), ""]
    return L


def _md_hsl(cases: pd.DataFrame, sp: pd.DataFrame, res: dict[str, Any]) -> list[str]:
    """The hardening state lines: per case, pooled per density, E_0 against Dr."""
    L: list[str] = []
    L += ["## Hardening state lines", "", "![HSL per density](hsl.png)", "",
          "![pooled HSLs and E_0 against Dr](hsl_pooled.png)", ""]
    rows = []
    for r in (sp.to_dict("records") if len(sp) else []):
        c = cases[cases["case"] == r["case"]]
        one = c.iloc[0] if len(c) == 1 else None
        se = {k: (f" ± {one[k]:.4f}" if one is not None and math.isfinite(one[k]) else "")
              for k in ("E_0_se", "k_se")}
        rows.append([r["case"], str(r["n_seeds"]), _ci(r, "E_0", ".4f") + se["E_0_se"],
                     _ci(r, "k", ".4f") + se["k_se"], _ci(r, "hsl_n", ".3g")])
    L.append("Per run E_d = E_0 - k |A_d| through its jamming points (with one seed: ± one "
             "standard error).")
    L += ["", _table(["case", "seeds", "E_0", "k", "jamming points"], rows), ""]
    rows = []
    for r in res["lines"].to_dict("records") if len(res["lines"]) else []:
        pp, mp = r.get("p_perm", math.nan), r.get("min_p_perm", math.nan)
        if not math.isfinite(pp):
            verdict = "–"
        elif mp > 0.05:
            verdict = f"untestable (the runs allow p >= {mp:.2g})"
        else:
            verdict = "one line (p >= 0.05)" if pp >= 0.05 else "lines differ (p < 0.05)"
        rows.append([r["sample"], f"{100 * r['dr']:.0f}",
                     _ci(r, "E_0", ".4f", open_bound=True), _ci(r, "k", ".4f", open_bound=True),
                     _fmt(r["r2"], ".3f"), str(r["n_points"]), _fmt(r.get("n_runs")),
                     str(r["n_csr"]),
                     f"F({r['df1']}, {r['df2']}) = {_fmt(r['F'], '.3g')}, p = "
                     f"{_fmt(r['p'], '.3g')}",
                     _fmt(pp, ".3g") + (" (exact)" if r.get("perm_exact") else ""), verdict])
    L.append("Pooled per density (all its CSRs and seeds); brackets: the 95 % t interval over "
             "the density's runs of each run's own E_0 and k. Two tests of one line for every "
             "CSR: the point-wise extra-sum-of-squares F-test, F = [(RSS_pooled - "
             "RSS_separate) / (2g - 2)] / [RSS_separate / (n - 2g)], which counts every "
             "jamming point as independent and so mistakes the scatter between samples for a "
             "difference between CSRs; and the permutation test of the same F that reassigns "
             "whole runs to the CSRs (each run is one sample), which the verdict follows.")
    L += ["", _table(["sample", "Dr (%)", "E_0", "k", "R^2", "points", "runs", "CSRs",
                      "point-wise F-test", "p, runs permuted", "one line?"], rows), ""]
    e0 = res.get("e0_fit") or {}
    if math.isfinite(e0.get("c1", math.nan)):
        sign = "-" if e0["c1"] < 0 else "+"
        what = "achieved" if e0.get("dr_basis") == "dr_achieved" else "nominal"
        L += [f"E_0 against the {what} Dr (fraction): E_0 = {e0['c0']:.4f} {sign} "
              f"{abs(e0['c1']):.4f} Dr "
              f"(slope standard error {_fmt(e0.get('c1_se'), '.3g')}, {e0['n']} densities).", ""]
    return L


def _md_flow_strain(cases: pd.DataFrame, sp: pd.DataFrame, res: dict[str, Any]) -> list[str]:
    """Flow strain against the fabric anisotropy, and the largest flow strains."""
    L: list[str] = []
    L += ["## Flow strain and fabric", "", "![flow strain](flow_strain.png)", ""]
    rows = [[r["sample"], f"{100 * r['dr']:.0f}", "A_d > 0" if r["sign"] > 0 else "A_d < 0",
             _fmt(100 * r["c0"], ".3g"), _fmt(100 * r["c1"], ".3g"), _fmt(r["r2"], ".3f"),
             str(r["n_points"])] for r in (res["flow_fits"].to_dict("records")
                                            if len(res["flow_fits"]) else [])]
    L.append("gamma_0 (%) = c0 + c1 |A_d| at unloading, all CSRs and seeds of a density.")
    L += ["", _table(["sample", "Dr (%)", "sign", "c0 (%)", "c1 (%)", "R^2", "half cycles"],
                     rows), ""]
    rows = [[r["case"], str(r["n_seeds"]), _ci(r, "gamma_0_max", ".3g", 100.0)]
            for r in (res["largest_case"].to_dict("records") if len(res["largest_case"])
                      else [])]
    L += ["Largest flow strain gamma_0 (%) per case (mean over seeds of each seed's largest):",
          "", _table(["case", "seeds", "largest gamma_0 (%)"], rows), ""]
    rows = [[r["sample"], f"{100 * r['dr']:.0f}", _fmt(100 * r["gamma_0_max"]
                                                          if r["gamma_0_max"] is not None
                                                          else math.nan, ".3g"),
             _fmt(r["case"]), _fmt(r["seed"])]
            for r in (res["largest_density"].to_dict("records")
                      if len(res["largest_density"]) else [])]
    L += ["Largest flow strain per density:", "",
          _table(["sample", "Dr (%)", "largest gamma_0 (%)", "case", "seed"], rows), ""]
    return L


def _md_descriptors(cases: pd.DataFrame, sp: pd.DataFrame, res: dict[str, Any]) -> list[str]:
    """The figures of the fabric at liquefaction and through the test."""
    L: list[str] = []
    L += ["## Fabric at initial liquefaction and through the test", "",
          "![E_d, A_d and Z at liquefaction](liquefaction_state.png)", "",
          "![E_d and A_d against N - N_L](descriptors.png)", ""]
    return L


def _md_gamma(cases: pd.DataFrame, sp: pd.DataFrame, res: dict[str, Any]) -> list[str]:
    """The gamma shape and scale of e_d / E_d per stage."""
    L: list[str] = []
    from .analysis.study import STAGES

    L += ["## Distribution of e_d / E_d", "", "![gamma shape per stage](gamma_stages.png)", ""]
    stg = res["stages"]
    rows = []
    for case in (stg["case"].drop_duplicates() if len(stg) else []):
        g = stg[stg["case"] == case].set_index("stage")
        row = [case]
        for s in STAGES:
            if s in g.index:
                r = g.loc[s].to_dict()
                row.append(f"{_ci(r, 'a', '.3g')} / {_ci(r, 'b', '.3g')}")
            else:
                row.append("–")
        rows.append(row)
    L.append("Gamma shape a / scale b (maximum likelihood, location 0) of e_d / E_d per stage.")
    L += ["", _table(["case", *STAGES.values()], rows), ""]
    return L


def _md_reference(cases: pd.DataFrame, sp: pd.DataFrame, res: dict[str, Any]) -> list[str]:
    """Published values beside the measured ones (when a reference was given)."""
    L: list[str] = []
    ref = res.get("reference")
    if ref is not None:
        L += ["## Published values", ""]
        rows = []
        for r in ref.to_dict("records"):
            m = _fmt(r["measured"], ".4g")
            if math.isfinite(r["lo"]) and math.isfinite(r["hi"]):
                m += f" [{r['lo']:.4g}, {r['hi']:.4g}]"
            rows.append([r["name"], r["quantity"], _fmt(r["reference"], ".4g"), m,
                         _fmt(r["ratio"], ".3f")])
        L += [_table(["case / density", "quantity", "published", "measured", "ratio"], rows),
              ""]
    return L


def _md_notes(problems: list[str]) -> list[str]:
    """The notes on problems, and the pointer to the files."""
    L: list[str] = []
    if problems:
        L += ["## Notes", ""] + [f"- {p}" for p in problems] + [""]
    L += ["Figures as PNG and PDF next to this file; all numbers in `study.json`, the tables "
          "as CSV in `tables/`."]
    return L


def _figures(tables: dict[str, pd.DataFrame], res: dict[str, Any], out: Path,
             formats: Sequence[str], problems: list[str], dpi: float | None = None
             ) -> dict[str, list[str]]:
    import matplotlib

    matplotlib.use("Agg")
    from .plots import study as ps
    from .plots.style import save_figures

    makers: dict[str, Callable[[], Any]] = {
        "resistance": lambda: ps.resistance_figure(res["curve"], res["resistance"]),
        "hsl": lambda: ps.hsl_figure(tables["jamming"], res["uniqueness"], res["lines"]),
        "hsl_pooled": lambda: ps.pooled_hsl_figure(tables["jamming"], res["lines"],
                                                   res["e0_fit"]),
        "flow_strain": lambda: ps.flow_strain_figure(tables["flow"], res["flow_fits"]),
        "liquefaction_state": lambda: ps.liquefaction_state_figure(res["spread"]),
        "descriptors": lambda: ps.descriptor_evolution_figure(tables["trajectory"], {
            str(sm): sorted(g["csr"].tolist()) for sm, g in
            res["curve"][res["curve"]["n_liquefied"] == 0].groupby("sample")}),
        "gamma_stages": lambda: ps.gamma_stage_figure(res["stages"]),
    }
    made = {}
    for name, make in makers.items():
        try:
            made[name] = make()
        except Exception as exc:  # one figure failing must not sink the report
            problems.append(f"figure {name}: {type(exc).__name__}: {exc}"[:300])
    failed: dict[str, str] = {}
    saved = save_figures(made, out, formats, dpi=dpi, errors=failed)
    problems.extend(f"figure {name}: {msg}"[:300] for name, msg in failed.items())
    return {name: [p.name for p in paths] for name, paths in saved.items()}


def write_study_report(out: str | Path, *, reference: str | Path | dict | None = None,
                       report_dir: str | Path | None = None,
                       formats: Sequence[str] = ("png", "pdf"), describe: bool = True,
                       tables: dict[str, pd.DataFrame] | None = None,
                       confidence: float = 0.95, dpi: float | None = None) -> StudyReport:
    """Analyse the case folders of ``out`` (or take ``tables``) and write the report to
    ``report_dir`` (default ``out/report``); see the module docstring. ``dpi`` overrides the
    300 dpi of the PNG figures."""
    from ._json import to_plain
    from ._safefs import staged

    out = Path(out)
    ref = read_reference(reference) if isinstance(reference, (str, Path)) else reference
    problems: list[str] = []
    if tables is None:
        tables, problems = collect_cases(out, describe=describe)
    if not len(tables["cases"]):
        raise ConfigError(f"{out}: no case folder to report (a folder with config.json)")
    from .analysis.study import duplicate_runs

    problems = duplicate_runs(tables["cases"]) + problems
    folder = Path(report_dir) if report_dir is not None else out / "report"
    # written into a private folder, then moved in without following a link planted there
    with staged(folder, "the study report") as stage:
        res = study_results(tables, ref, confidence)
        figs = _figures(tables, res, stage, formats, problems, dpi)
        tdir = stage / "tables"
        tdir.mkdir(exist_ok=True)
        for name, df in tables.items():
            df.to_csv(tdir / f"{name}.csv", index=False)
        made_by = sorted({str(v) for v in tables["cases"].get("software", pd.Series([]))
                          if isinstance(v, str)})
        meta = {"out": str(out), "written": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
                "software": made_by}
        (stage / "study.md").write_text(_markdown(tables, res, figs, problems, meta))
        doc = {
            "meta": {**meta, "confidence": confidence,
                     "units": "SI; strains as fractions; Dr as a fraction; N in cycles"},
            "cases": _records(tables["cases"]),
            "per_case": _records(res["spread"]),
            "resistance_curve": _records(res["curve"]),
            "resistance_fits": [r.to_dict() for r in res["resistance"]],
            "hsl_uniqueness": {s: u.to_dict() for s, u in res["uniqueness"].items()},
            "hsl_per_density": _records(res["lines"]),
            "E_0_against_Dr": to_plain(res["e0_fit"]),
            "flow_strain_fits": _records(res["flow_fits"]),
            "largest_flow_strain_per_case": _records(res["largest_case"]),
            "largest_flow_strain_per_density": _records(res["largest_density"]),
            "gamma_stages": _records(res["stages"]),
            "reference": None if res["reference"] is None else _records(res["reference"]),
            "figures": figs,
            "problems": problems,
        }
        (stage / "study.json").write_text(json.dumps(doc, indent=1, default=str, allow_nan=False))
    return StudyReport(folder, tables, res, figs, problems)


@dataclass
class StudyResult:
    """The sweep's result (:class:`voidfabric.sweep.SweepResult`) and the report (None when
    interrupted or nothing could be reported; ``report_error`` says why)."""

    sweep: Any
    report: StudyReport | None
    report_error: str | None = None


def run_study(cases: Sequence[Any], out: str | Path, *, workers: int | None = None,
              scheduler: str | None = None, overrides: dict[str, Any] | None = None,
              reference: str | Path | dict | None = None, progress: bool = True,
              formats: Sequence[str] = ("png", "pdf"),
              runner: CaseRunner | None = None,
              on_result: Callable[[CaseResult], None] | None = None,
              describe: bool = True) -> StudyResult:
    """Run (or resume) ``cases`` into ``out`` on Dask, then write the study report.

    ``reference`` (a TOML path, or its :func:`read_reference` result) is read first, so that
    a bad file fails before hours of runs.
    KeyboardInterrupt is raised again after the sweep has stopped its cases (they resume on
    the next call). Other arguments as :func:`voidfabric.sweep.run_sweep`.
    """
    from .sweep import run_sweep

    ref = read_reference(reference) if isinstance(reference, (str, Path)) else reference
    res = run_sweep(cases, out, workers=workers, scheduler=scheduler, overrides=overrides,
                    progress=progress, compare=False, runner=runner, on_result=on_result,
                    title="voidfabric study")
    try:
        rep = write_study_report(out, reference=ref, formats=formats, describe=describe)
        return StudyResult(res, rep)
    except VoidfabricError as exc:
        return StudyResult(res, None, str(exc))
