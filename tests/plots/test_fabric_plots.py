"""Figures of one packing's fabric: they build, save, and show what they claim."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.collections import LineCollection, PolyCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from voidfabric import ConfigError, Snapshot  # noqa: E402
from voidfabric.fabric import describe, r_theta  # noqa: E402
from voidfabric.plots.fabric import length_unit, plot_cells, plot_rtheta  # noqa: E402


def jittered_packing(nx: int = 6, ny: int = 5, spacing: float = 1e-3, tilt: float = 0.2,
                     seed: int = 7) -> Snapshot:
    """Non-overlapping polydisperse disks on a jittered grid in a sheared cell (m)."""
    rng = np.random.default_rng(seed)
    h = np.array([[nx * spacing, tilt * ny * spacing], [0.0, ny * spacing]])
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    s = np.column_stack([(i.ravel() + 0.5) / nx, (j.ravel() + 0.5) / ny])
    s += rng.uniform(-0.06, 0.06, s.shape) / np.array([nx, ny])
    radii = rng.uniform(0.18, 0.32, len(s)) * spacing
    return Snapshot(h, s @ h.T, radii)


@pytest.fixture(scope="module")
def desc():
    return describe(jittered_packing())


@pytest.fixture(scope="module")
def square_lattice():
    n = 4
    pos = np.array([[(a + 0.5) / n, (b + 0.5) / n] for a in range(n) for b in range(n)])
    return describe(pos, np.full(n * n, 0.1 / n), np.eye(2))


def _png_ok(path) -> None:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_length_unit():
    assert length_unit(2.0) == (1.0, "m")
    assert length_unit(5e-3) == (1e-3, "mm")
    assert length_unit(4e-5)[0] == 1e-6


def test_plot_cells_builds_a_labelled_figure(desc, tmp_path):
    fig = plot_cells(desc)
    assert isinstance(fig, Figure)
    ax, cbar = fig.axes  # the packing and its colour bar
    assert ax.get_xlabel() == "$x$ (mm)" and ax.get_ylabel() == "$y$ (mm)"
    assert "e_d" in cbar.get_ylabel()
    assert ax.get_title().startswith(f"N = {desc.n}")
    assert ax.get_aspect() == 1.0
    out = tmp_path / "cells.png"
    fig.savefig(out, dpi=80)
    _png_ok(out)


def test_plot_cells_tiles_the_cell_and_draws_one_bar_per_image(desc):
    fig = plot_cells(desc)
    ax = fig.axes[0]
    polys = [c for c in ax.collections if isinstance(c, PolyCollection)
             and not isinstance(c, LineCollection)]
    (pc,) = polys
    # every particle appears at least once, images included where cells cross the boundary
    assert len(pc.get_paths()) >= desc.n
    assert pc.get_clip_path() is not None
    (lc,) = [c for c in ax.collections if isinstance(c, LineCollection)]
    segs = lc.get_segments()
    widths = np.asarray(lc.get_linewidths())
    assert len(segs) == len(widths) >= int(np.isfinite(desc.theta_d).sum())
    # a bar is a diameter: length 2 R (shown in mm), along theta_d
    lengths = np.array([np.hypot(*(s[1] - s[0])) for s in segs])
    assert set(np.round(lengths, 9)) <= set(np.round(2 * desc.tessellation.radii / 1e-3, 9))
    # the widest bar belongs to the largest e_d
    k = int(np.nanargmax(desc.e_d))
    widest = segs[int(np.argmax(widths))]
    angle = math.atan2(*(widest[1] - widest[0])[::-1]) % math.pi
    assert angle == pytest.approx(desc.theta_d[k] % math.pi, abs=1e-9)
    assert widths.max() > widths.min()


def test_plot_cells_options(desc, tmp_path):
    fig = plot_cells(desc, color_by="e_L", periodic="images")
    assert "e_L" in fig.axes[1].get_ylabel()
    fig = plot_cells(desc, color_by=None, show_orientation=False, title="")
    assert len(fig.axes) == 1
    assert not any(isinstance(c, LineCollection) for c in fig.axes[0].collections)
    # into an existing axes; a Tessellation is accepted too
    other = Figure()
    ax = other.add_subplot()
    assert plot_cells(desc.tessellation, ax=ax) is other
    with pytest.raises(ConfigError, match="periodic"):
        plot_cells(desc, periodic="wrap")
    with pytest.raises(ConfigError, match="color_by"):
        plot_cells(desc, color_by="pressure")
    with pytest.raises(TypeError):
        plot_cells(np.zeros(3))


def test_plot_cells_skips_undefined_theta_d(square_lattice):
    assert np.all(np.isnan(square_lattice.theta_d))
    fig = plot_cells(square_lattice)
    assert not any(isinstance(c, LineCollection) for c in fig.axes[0].collections)
    assert "undefined" in fig.axes[0].get_title()


def test_plot_rtheta_panels_and_curves(desc, tmp_path):
    i = int(np.nanargmax(desc.e_d))
    fig = plot_rtheta(desc, i)
    polar, cart = fig.axes
    assert polar.name == "polar" and cart.name == "rectilinear"
    assert "theta" in cart.get_xlabel() and "(°)" in cart.get_xlabel()
    assert "R_c" in cart.get_ylabel()
    texts = " ".join(t.get_text() for t in cart.texts)
    assert f"{desc.e_d[i]:.4f}" in texts and f"{math.degrees(desc.theta_d[i]):.1f}°" in texts
    exact, fit = [ln for ln in cart.get_lines() if len(ln.get_xdata()) > 100]
    th = np.radians(np.asarray(exact.get_xdata()))
    r = np.asarray(exact.get_ydata())
    np.testing.assert_allclose(r, r_theta(desc.tessellation, i, th), rtol=1e-12)
    # both curves hold the cell area: mean of r^2 over theta = A_cell / (pi R^2) = 1 + e_L
    for curve in (r, np.asarray(fit.get_ydata())):
        y = curve**2
        mean_r2 = float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(th))) / (2 * math.pi)
        assert mean_r2 == pytest.approx(1 + desc.e_L[i], rel=1e-4)
    # the fit peaks along theta_d
    peak = th[int(np.argmax(fit.get_ydata()))] % math.pi
    assert peak == pytest.approx(desc.theta_d[i], abs=3e-3)
    out = tmp_path / "rtheta.png"
    fig.savefig(out, dpi=80)
    _png_ok(out)


def test_plot_rtheta_kinds_and_errors(desc, square_lattice):
    assert [a.name for a in plot_rtheta(desc, 0, kind="polar").axes] == ["polar"]
    assert [a.name for a in plot_rtheta(desc, 0, kind="cartesian").axes] == ["rectilinear"]
    fig = plot_rtheta(square_lattice, 3)  # theta_d undefined: a flat fit, no theta_d marker
    assert "undefined" in " ".join(t.get_text() for t in fig.axes[1].texts)
    for bad in (-1, desc.n, 1.5):
        with pytest.raises(ConfigError, match="out of range"):
            plot_rtheta(desc, bad)
    with pytest.raises(ConfigError, match="kind"):
        plot_rtheta(desc, 0, kind="3d")
