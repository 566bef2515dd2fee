"""Every figure family is produced with labelled axes, also from partial runs."""

from __future__ import annotations

import json

import pytest
from matplotlib.figure import Figure

from voidfabric.analysis.summary import analyze
from voidfabric.errors import ConfigError
from voidfabric.plots import descriptors as D
from voidfabric.plots import response as R
from voidfabric.plots.forcechains import contact_segments, plot_force_chains
from voidfabric.plots.report import FIGURES, write_comparison, write_report
from voidfabric.plots.style import save_figure
from voidfabric.testing.synthetic import synthetic_run, synthetic_snapshot


def labels(fig: Figure) -> set[str]:
    out = set()
    for ax in fig.axes:
        out.add(ax.get_xlabel())
        out.add(ax.get_ylabel())
    return out


def test_stress_strain_and_path(synth_analysis):
    a = synth_analysis
    fig = R.plot_stress_strain(a.series, a.events, tau_cyc=a.tau_cyc)
    lab = labels(fig)
    assert any("(%)" in s and "gamma" in s for s in lab)
    assert any("kPa" in s and "tau" in s for s in lab)
    assert any("sigma'_v" in s for s in lab)
    assert any("N - N_L" in s for s in lab)  # the colour bar


def test_single_run_figures_have_units(synth_analysis):
    a = synth_analysis
    figs = {
        "split": R.plot_flow_hardening_split(a.series, a.events),
        "cycle": R.plot_cycle_descriptors(a.series, a.events),
        "Z": R.plot_coordination(a.series, a.events),
        "traj": D.plot_trajectory(a.series, a.events, a.hsl),
    }
    assert any("(%)" in s for s in labels(figs["split"]))
    assert {"$E_d$ (–)", "$A_d$ (–)"} <= labels(figs["cycle"])
    assert any("Coordination" in s for s in labels(figs["Z"]))
    assert {"$E_d$ (–)", "$A_d$ (–)"} <= labels(figs["traj"])
    texts = [t.get_text() for ax in figs["traj"].axes for t in ax.texts]
    assert "1" in texts and "2" in texts  # post-liquefaction cycle labels


def test_multi_run_figures(synth_analysis, dry_analysis):
    runs = [synth_analysis, dry_analysis]
    evo = D.plot_descriptor_evolution(runs)
    assert len([ax for ax in evo.axes if ax.get_xlabel()]) >= 2
    assert any("N - N_L" in s for s in labels(evo))
    hsl = D.plot_hsl_comparison(runs)
    assert "$|A_d|$ (–)" in labels(hsl)
    fs = D.plot_flow_strain_vs_Ad(runs)
    assert any("gamma_0" in s and "(%)" in s for s in labels(fs))


def test_stage_figures(synth_analysis):
    st = synth_analysis.stages
    assert len(st) >= 3
    dens = D.plot_ed_density([(s.label, s.x, s.gamma_fit) for s in st])
    assert any("e_d / E_d" in s for s in labels(dens))
    rose = D.plot_rose([(s.label, s.rose) for s in st])
    assert sum(1 for ax in rose.axes if ax.name == "polar") == len(st)


def test_force_chain_periodic_images(tmp_path):
    snap = synthetic_snapshot(6, z_target=3.0, seed=1, gamma=0.2)
    segs, f = contact_segments(snap)
    n_cross = int((snap.contact_shifts != 0).any(axis=1).sum())
    assert n_cross > 0 and len(segs) == len(snap.contacts) + n_cross
    assert (f >= 0).all()
    fig = plot_force_chains([("Z = 3", snap), ("Z = 3 again", snap)])
    assert {"$x$ (mm)", "$y$ (mm)"} <= labels(fig)
    paths = save_figure(fig, tmp_path / "fc", ("png", "pdf"), dpi=50)
    assert all(p.stat().st_size > 0 for p in paths)


def test_placeholders_for_missing_data(dry_analysis):
    a = dry_analysis
    for fig in (R.plot_flow_hardening_split(a.series, a.events),
                R.plot_cycle_descriptors(a.series, a.events),
                D.plot_hsl_comparison([a]), D.plot_flow_strain_vs_Ad([a]),
                plot_force_chains([]), D.plot_ed_density([]), D.plot_rose([])):
        assert isinstance(fig, Figure)
        assert fig.axes[0].texts  # says what is missing
    fig = R.plot_stress_strain(a.series, a.events)
    assert any("not liquefied" in t.get_text() for leg in fig.legends for t in leg.get_texts())


def test_write_report_full(synth_analysis, tmp_path):
    # every figure of the report is drawn in tests/test_cli_report.py; here two of them
    s = write_report(synth_analysis, tmp_path, formats=("png",), dpi=30,
                     figures=("stress_strain", "tessellation"))
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == [
        "stress_strain.png", "tessellation.png"]
    assert set(s["figures"]) == {"stress_strain", "tessellation"} <= set(FIGURES)
    d = json.loads((tmp_path / "summary.json").read_text())
    for key in ("initial_liquefaction_cycle", "events", "hsl", "flow_strains", "gamma_fit",
                "units"):
        assert key in d
    assert set(d["hsl"]) >= {"E_0", "k", "r2", "n_points", "accuracy"}
    assert d["initial_liquefaction_cycle"] == 3
    assert all({"gamma_0", "gamma_d", "A_d_at_unloading"} <= set(f) for f in d["flow_strains"])
    assert all({"a", "b"} <= set(g) for g in d["gamma_fit"]) and d["gamma_fit"]
    md = (tmp_path / "report.md").read_text()
    assert "![stress_strain](figures/stress_strain.png)" in md
    with pytest.raises(ConfigError, match="unknown figure"):
        write_report(synth_analysis, tmp_path, figures=("nope",))
    assert "Hardening state line" in md
    assert s["hsl"]["n_points"] == d["hsl"]["n_points"]


@pytest.mark.parametrize("kind", ["never", "running", "no_snapshots"])
def test_write_report_partial(kind, tmp_path):
    if kind == "never":
        run = synthetic_run(liquefy=False, n_post_half=2)
    elif kind == "running":
        run = synthetic_run(seed=2, truncate_at=420, snapshots_every=150, snapshot_side=6)
    else:
        run = synthetic_run(seed=2)
    a = analyze(run)
    s = write_report(a, tmp_path, formats=("png",), dpi=30,
                     figures=("flow_hardening_split", "force_chains"))
    assert s["missing"]
    md = (tmp_path / "report.md").read_text()
    assert "What is missing" in md
    if kind == "never":
        assert s["initial_liquefaction_cycle"] is None and s["hsl"]["E_0"] is None
        assert "Not liquefied" in md
    if kind == "running":
        assert any("still running" in m for m in s["missing"])


def test_write_comparison(synth_analysis, dry_analysis, tmp_path):
    t = write_comparison([synth_analysis, dry_analysis], tmp_path, formats=("png",), dpi=30)
    assert len(t) == 2 and {"E_0", "k", "HSL_accuracy", "N_liq"} <= set(t.columns)
    assert (tmp_path / "comparison.csv").is_file()
    md = (tmp_path / "comparison.md").read_text()
    assert "| run |" in md and "What is missing" in md
    for stem in ("hsl_comparison", "flow_strain_vs_Ad", "descriptor_evolution_all"):
        assert (tmp_path / "figures" / f"{stem}.png").is_file()


def test_trajectory_legend_sits_right_under_the_axis_label(synth_analysis):
    """No empty band between the x-axis label and the legend."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    a = synth_analysis
    fig = D.plot_trajectory(a.series, a.events, a.hsl)
    FigureCanvasAgg(fig).draw()
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    legend = (fig.legends or [ax.get_legend()])[0]
    gap = (ax.xaxis.get_tightbbox(renderer).y0 - legend.get_window_extent(renderer).y1) / fig.dpi
    assert 0.0 <= gap < 0.12  # inches; it was 0.22 with the legend anchored at -0.2 axes
    assert legend.get_window_extent(renderer).y0 >= 0.0  # and the legend is inside the figure


def test_no_report_figure_has_text_over_text_data_or_spines(synth_analysis):
    """Legends, notes and labels of every single-run figure: apart from each other, wholly
    inside or wholly outside their axes, and over no data."""
    from voidfabric.plots.report import _figures
    from voidfabric.plots.style import layout_problems

    missing: list[str] = []
    figs = _figures(synth_analysis, missing)
    assert set(figs) == set(FIGURES), missing
    for name, fig in figs.items():
        assert layout_problems(fig) == [], name


def test_layout_check_finds_each_kind_of_overlap():
    """The check is not vacuous: a planted overlap of each kind is reported."""
    import numpy as np

    from voidfabric.plots.style import layout_problems, new_figure

    x = np.linspace(0, 1, 200)

    fig, ax = new_figure()
    ax.plot(x, x, label="data")
    assert layout_problems(fig) == []
    ax.text(0.5, 0.5, "over the data", ha="center", va="center")
    assert any("covers" in p for p in layout_problems(fig))

    fig, ax = new_figure()
    ax.plot(x, x ** 2)
    ax.text(0.02, 0.9, "note one", transform=ax.transAxes)
    ax.text(0.04, 0.9, "note two", transform=ax.transAxes)
    assert any("overlaps" in p for p in layout_problems(fig))

    fig, ax = new_figure()
    ax.plot(x, x ** 2)
    ax.text(0.99, 0.5, "across the spine", transform=ax.transAxes)
    assert any("crosses the frame" in p for p in layout_problems(fig))

    fig, ax = new_figure()
    ax.plot(x, 0.5 + 0 * x, label="a flat line through the legend")
    ax.legend(loc="center")
    assert any("legend covers" in p for p in layout_problems(fig))

    # side-by-side panels whose long x labels run into each other
    fig, axes = new_figure(4.0, 2.0, 1, 3)
    for ax in axes:
        ax.plot(x, x)
        ax.set_xlabel("a label far longer than the width of one small panel")
    assert any("x label" in p and "overlaps" in p for p in layout_problems(fig))
    for ax in axes:
        ax.set_xlabel("short")
    assert layout_problems(fig) == []


def test_place_labels_keeps_labels_apart_and_off_the_data():
    """Ten labels at points close together: no two overlap, none covers the curve."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from voidfabric.plots.style import new_figure, place_labels

    fig, ax = new_figure()
    t = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(t), np.sin(t))
    pts = [(np.cos(a), np.sin(a)) for a in np.linspace(0.1, 0.6, 10)]
    texts = place_labels(ax, pts, [str(k) for k in range(10)], fontsize=7)
    FigureCanvasAgg(fig).draw()
    renderer = fig.canvas.get_renderer()
    boxes = [tx.get_window_extent(renderer) for tx in texts]
    assert len(boxes) == 10
    clashes = sum(boxes[i].overlaps(boxes[j]) for i in range(10) for j in range(i + 1, 10))
    assert clashes == 0
