"""Figures of the particle-void fabric of one packing (docs/explanation/figures.md).

Pure functions: data in, :class:`matplotlib.figure.Figure` out. They never touch pyplot's
global state (the figures are built on the Agg canvas), so they are safe in scripts, tests
and servers. Lengths are shown in m, mm or um, whichever reads best; angles in degrees.

* :func:`plot_cells` -- the tessellated packing: disks, their power cells coloured by e_d (or
  e_L), the periodic cell outline, and per particle a bar of the particle's diameter along
  theta_d whose width grows with e_d.
* :func:`plot_rtheta` -- r(theta) = R_c(theta)/R_p of one cell, exact, against its
  second-harmonic approximation r^2 ~ (A_r/pi) [1 + e_d cos 2(theta - theta_d)].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.collections import EllipseCollection, LineCollection, PolyCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon
from matplotlib.ticker import MaxNLocator

from ..errors import ConfigError

__all__ = ["plot_cells", "plot_rtheta", "length_unit"]

_STYLE = {
    "font.size": 9.0,
    "axes.labelsize": 9.0,
    "axes.titlesize": 9.5,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "legend.fontsize": 8.0,
    "axes.linewidth": 0.8,
    "xtick.direction": "out",
    "ytick.direction": "out",
    "savefig.dpi": 300,
    "savefig.bbox": "tight",
    "mathtext.fontset": "dejavusans",
}

_DISK_FACE = "#e8e8e8"
_DISK_EDGE = "#4d4d4d"
_BAR = "#b2182b"


def length_unit(length: float) -> tuple[float, str]:
    """(factor, label) to show a length scale ``length`` (m): x_shown = x / factor."""
    for factor, label in ((1.0, "m"), (1e-3, "mm"), (1e-6, r"$\mu$m")):
        if length >= 0.5 * factor:
            return factor, label
    return 1e-9, "nm"


def _as_description(obj: Any) -> Any:
    """A Description from a Description or a Tessellation (descriptors computed from it)."""
    if hasattr(obj, "tessellation") and hasattr(obj, "e_d"):
        return obj
    if hasattr(obj, "offsets") and hasattr(obj, "vertices"):
        from ..fabric import describe_tessellation

        return describe_tessellation(obj)
    raise TypeError(f"expected a fabric Description or Tessellation, got {type(obj).__name__}")


def _new_figure(figsize: tuple[float, float]) -> Figure:
    return Figure(figsize=figsize, layout="constrained")


def _styled(func: Any) -> Any:
    """Run a plotting function inside the house style (fonts, line widths)."""
    import functools

    import matplotlib as mpl

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Figure:
        with mpl.rc_context(_STYLE):
            return func(*args, **kwargs)

    return wrapper


def _image_shifts(frac: np.ndarray) -> list[tuple[int, int]]:
    """Lattice shifts n for which the fractional box of ``frac`` (k, 2) + n meets [0, 1]^2."""
    lo, hi = frac.min(axis=0), frac.max(axis=0)
    r0 = range(math.ceil(-hi[0] - 1e-12), math.floor(1.0 - lo[0] + 1e-12) + 1)
    r1 = range(math.ceil(-hi[1] - 1e-12), math.floor(1.0 - lo[1] + 1e-12) + 1)
    return [(a, b) for a in r0 for b in r1]


@_styled
def plot_cells(
    description_or_tessellation: Any,
    ax: Axes | None = None,
    *,
    color_by: str | None = "e_d",
    periodic: str = "clip",
    show_particles: bool = True,
    show_orientation: bool = True,
    linewidth_range: tuple[float, float] = (0.4, 3.2),
    e_d_ref: float | None = None,
    cmap: str = "YlGnBu",
    title: str | None = None,
    colorbar: bool = True,
) -> Figure:
    """Draw a tessellated periodic packing.

    Parameters
    ----------
    description_or_tessellation:
        A :class:`voidfabric.fabric.Description` (or a ``Tessellation``, whose descriptors are
        then computed).
    ax:
        Axes to draw into; a new figure is made when None.
    color_by:
        ``"e_d"`` (cell shape factor), ``"e_L"`` (local void ratio) or None (plain cells).
    periodic:
        ``"clip"``: every cell and disk with its periodic images, clipped to the cell, so the
        cell is tiled exactly once; ``"images"``: the cells around their own centres drawn in
        full, with their images outside the cell faded.
    show_particles, show_orientation:
        Draw the disks; draw the theta_d bars (particles with undefined theta_d get none).
    linewidth_range:
        Bar width (points) at e_d = 0 and at e_d = ``e_d_ref`` (default: the largest e_d).
    cmap, title, colorbar:
        Colour map of the cells; a title (default: N, e, E_d, A_d, Theta_d); whether to add a
        colour bar.

    Returns
    -------
    matplotlib.figure.Figure
    """
    color_by = _cells_options(periodic, color_by)
    d = _as_description(description_or_tessellation)
    h = np.asarray(d.tessellation.cell, dtype=float)
    corners = np.array([[0.0, 0.0], h[:, 0], h[:, 0] + h[:, 1], h[:, 1]])
    factor, unit = length_unit(float(np.ptp(corners, axis=0).max()))
    corners_s = corners / factor
    own_figure = ax is None
    if ax is None:
        fig = _cells_figure(corners_s, colorbar and color_by is not None)
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    values = {"e_d": d.e_d, "e_L": d.e_L}.get(color_by) if color_by else None
    bars = _BarScale.of(d.e_d, e_d_ref, linewidth_range)
    art = _cell_artists(d, factor, h / factor, values, periodic, show_orientation, bars)
    clip = _cell_outline(ax, corners_s)
    layer = _Layer(ax, art, values, _norm(values, color_by), colormaps[cmap], show_particles)
    mappable = _draw_cells(layer, corners_s, clip, periodic)
    _label_cells(ax, unit, _cells_title(d) if title is None else title)
    if colorbar and values is not None and mappable is not None:
        _cells_colorbar(fig, ax, mappable, color_by)
    if show_orientation and art.bars:
        _bar_legend(fig, ax, bars, own_figure)
    return fig


def _cells_options(periodic: str, color_by: str | None) -> str | None:
    """Check :func:`plot_cells`' ``periodic`` and ``color_by``; returns ``color_by`` with
    ``"none"`` read as None."""
    if periodic not in ("clip", "images"):
        raise ConfigError(f"periodic={periodic!r}: expected 'clip' or 'images'")
    if color_by not in ("e_d", "e_L", None, "none"):
        raise ConfigError(f"color_by={color_by!r}: expected 'e_d', 'e_L' or None")
    return None if color_by == "none" else color_by


def _cell_outline(ax: Axes, corners_s: np.ndarray) -> Polygon:
    """Draw the periodic cell's outline (corners in display units); returns the invisible
    polygon of the cell that clips what is drawn inside it."""
    ax.add_patch(Polygon(corners_s, closed=True, fill=False, edgecolor="black", linewidth=1.1,
                         zorder=5))
    clip = Polygon(corners_s, closed=True, transform=ax.transData, visible=False)
    ax.add_patch(clip)
    return clip


def _draw_cells(layer: _Layer, corners_s: np.ndarray, clip: Polygon, periodic: str
                ) -> PolyCollection | None:
    """Draw the layer's artists as ``periodic`` asks ("clip": all of them clipped to
    ``clip``; "images": the images outside the cell faded, then the cells themselves), and
    fit the view around them; returns the colour bar's mappable."""
    ax, art = layer.ax, layer.art
    if periodic == "clip":
        mappable = layer.draw(np.ones(len(art.polys), bool), np.ones(len(art.bars), bool),
                              1.0, clip)
        pad = 0.02 * float(np.ptp(corners_s, axis=0).max())
        lo, hi = corners_s.min(axis=0) - pad, corners_s.max(axis=0) + pad
    else:
        prim, bar_prim = np.asarray(art.poly_primary), np.asarray(art.bar_primary, dtype=bool)
        layer.draw(~prim, ~bar_prim, 0.3, None)
        mappable = layer.draw(prim, bar_prim, 1.0, None)
        allpts = np.vstack([art.polys[k] for k in np.flatnonzero(prim)] + [corners_s])
        pad = 0.03 * float(np.ptp(allpts, axis=0).max())
        lo, hi = allpts.min(axis=0) - pad, allpts.max(axis=0) + pad
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    return mappable


def _label_cells(ax: Axes, unit: str, title: str) -> None:
    """Axis labels in the length ``unit`` shown, and the ``title`` unless empty."""
    ax.set_xlabel(f"$x$ ({unit})")
    ax.set_ylabel(f"$y$ ({unit})")
    if title:
        ax.set_title(title)


def _cells_colorbar(fig: Figure, ax: Axes, mappable: PolyCollection, color_by: str | None
                    ) -> None:
    """The colour bar of the cells' ``color_by`` quantity beside ``ax``."""
    label = (r"cell shape factor $e_d$ (–)" if color_by == "e_d"
             else r"local void ratio $e_L$ (–)")
    cb = fig.colorbar(mappable, ax=ax, shrink=0.85, pad=0.02, aspect=30)
    cb.set_label(label)


def _cells_figure(corners_s: np.ndarray, colorbar: bool) -> Figure:
    """A new figure shaped like the cell (aspect clipped to 0.3..3), room for a colour bar."""
    w = np.ptp(corners_s[:, 0])
    hgt = np.ptp(corners_s[:, 1])
    aspect = float(np.clip(hgt / w, 0.3, 3.0))
    width = 5.6
    return _new_figure((width + (0.9 if colorbar else 0.0), width * aspect + 0.9))


def _cells_title(d: Any) -> str:
    th = d.Theta_d
    th_txt = f"{math.degrees(th):.1f}°" if math.isfinite(th) else "undefined"
    return (f"N = {d.tessellation.n},  e = {d.void_ratio:.3f},  $E_d$ = {d.E_d:.3f},  "
            f"$A_d$ = {d.A_d:+.3f},  $\\Theta_d$ = {th_txt}")


def _norm(values: np.ndarray | None, color_by: str | None) -> Normalize | None:
    """The colour scale: e_d from 0, e_L over its range; None without colours."""
    if values is None:
        return None
    fin = np.asarray(values)[np.isfinite(values)]
    vmin = 0.0 if color_by == "e_d" else float(fin.min()) if fin.size else 0.0
    vmax = float(fin.max()) if fin.size else 1.0
    return Normalize(vmin=vmin, vmax=vmax if vmax > vmin else vmin + 1.0)


@dataclass(frozen=True)
class _BarScale:
    """Width (points) of a theta_d bar: w0 at e_d = 0, w1 at e_d = ref and above."""

    ref: float
    w0: float
    w1: float

    @classmethod
    def of(cls, e_d: np.ndarray, e_d_ref: float | None,
           linewidth_range: tuple[float, float]) -> _BarScale:
        ed = np.asarray(e_d, dtype=float)
        finite = ed[np.isfinite(ed)]
        ref = e_d_ref if e_d_ref is not None else (float(finite.max()) if finite.size else 1.0)
        return cls(ref if ref > 0 else 1.0, *linewidth_range)

    def width(self, e_d: float) -> float:
        return self.w0 + (self.w1 - self.w0) * min(e_d / self.ref, 1.0)


@dataclass
class _CellArtists:
    """What :func:`plot_cells` draws, in display units: every cell polygon, disk and theta_d
    bar with its periodic images, each flagged primary (the image in the cell itself)."""

    polys: list[np.ndarray] = field(default_factory=list)
    poly_vals: list[float] = field(default_factory=list)
    poly_primary: list[bool] = field(default_factory=list)
    centres: list[np.ndarray] = field(default_factory=list)
    disk_r: list[float] = field(default_factory=list)
    bars: list[np.ndarray] = field(default_factory=list)
    bar_w: list[float] = field(default_factory=list)
    bar_primary: list[bool] = field(default_factory=list)


def _cell_artists(d: Any, factor: float, hs: np.ndarray, values: np.ndarray | None,
                  periodic: str, show_orientation: bool, scale: _BarScale) -> _CellArtists:
    """The polygons, disks and bars of every particle and of the images that
    ``periodic`` draws ("clip": those that meet the cell; "images": all eight neighbours)."""
    t = d.tessellation
    ed = np.asarray(d.e_d, dtype=float)
    inv = np.linalg.inv(hs)
    art = _CellArtists()
    for i in range(t.n):
        poly = t.polygon(i) / factor
        x = t.positions[i] / factor
        r = float(t.radii[i]) / factor
        shifts = _image_shifts(poly @ inv.T) if periodic == "clip" else [
            (a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)]
        th = float(d.theta_d[i])
        bar = None
        if show_orientation and math.isfinite(th):
            u = r * np.array([math.cos(th), math.sin(th)])
            bar = np.array([x - u, x + u])
            width = scale.width(float(ed[i]))
        for a, b in shifts:
            off = hs @ np.array([a, b], dtype=float)
            primary = a == 0 and b == 0
            art.polys.append(poly + off)
            art.poly_vals.append(float(values[i]) if values is not None else 0.0)
            art.poly_primary.append(primary)
            art.centres.append(x + off)
            art.disk_r.append(r)
            if bar is not None:
                art.bars.append(bar + off)
                art.bar_w.append(width)
                art.bar_primary.append(primary)
    return art


@dataclass(frozen=True)
class _Layer:
    """Draws a selection of the cell artists as one set of collections."""

    ax: Axes
    art: _CellArtists
    values: np.ndarray | None
    norm: Normalize | None
    cmap: Any
    show_particles: bool

    def draw(self, select: np.ndarray, bar_select: np.ndarray, alpha: float,
             clip: Polygon | None) -> PolyCollection | None:
        """The selected cells (and their disks and bars) at ``alpha``, clipped to ``clip``
        where given; returns the cells' collection (the colour bar's mappable)."""
        ax, art = self.ax, self.art
        sel = np.flatnonzero(select)
        if sel.size == 0:
            return None
        pc = PolyCollection([art.polys[k] for k in sel], closed=True, linewidths=0.5,
                            edgecolors="#202020", zorder=1, alpha=alpha)
        if self.values is not None:
            pc.set_array(np.asarray(art.poly_vals)[sel])
            pc.set_cmap(self.cmap)
            pc.set_norm(self.norm)
        else:
            pc.set_facecolor("#f7f7f7")
        ax.add_collection(pc)
        made = [pc]
        if self.show_particles:
            xy = np.asarray(art.centres)[sel]
            diam = 2.0 * np.asarray(art.disk_r)[sel]
            ec = EllipseCollection(diam, diam, np.zeros(sel.size), units="xy", offsets=xy,
                                   offset_transform=ax.transData, facecolors=_DISK_FACE,
                                   edgecolors=_DISK_EDGE, linewidths=0.4, zorder=2,
                                   alpha=min(1.0, alpha + 0.1))
            ax.add_collection(ec)
            made.append(ec)
        bsel = np.flatnonzero(bar_select)
        if bsel.size:
            lc = LineCollection([art.bars[k] for k in bsel],
                                linewidths=np.asarray(art.bar_w)[bsel], colors=_BAR,
                                capstyle="round", zorder=3, alpha=alpha)
            ax.add_collection(lc)
            made.append(lc)
        if clip is not None:
            for c in made:
                c.set_clip_path(clip)
        return pc


def _bar_legend(fig: Figure, ax: Axes, scale: _BarScale, own_figure: bool) -> None:
    """The key of the theta_d bars' widths (below a figure of its own, else in the axes)."""
    levels = [0.25 * scale.ref, 0.5 * scale.ref, scale.ref]
    handles = [Line2D([], [], color=_BAR, solid_capstyle="round",
                      linewidth=scale.w0 + (scale.w1 - scale.w0) * lv / scale.ref,
                      label=f"$e_d$ = {lv:.2g}")
               for lv in levels]
    handles.insert(0, Line2D([], [], linestyle="none", label=r"bar along $\theta_d$:"))
    if own_figure:
        fig.legend(handles=handles, loc="outside lower center", ncols=4, frameon=False,
                   handlelength=1.8)
    else:
        ax.legend(handles=handles, loc="lower left", ncols=2, fontsize=7.0, framealpha=0.85)


def _approx(d: Any, i: int, theta: np.ndarray) -> np.ndarray:
    """Second-harmonic approximation of r(theta) of particle i."""
    t = d.tessellation
    a_r = float(d.cell_areas[i]) / float(t.radii[i]) ** 2  # A_r = 1/2 closed-integral r^2 dtheta
    e = float(d.e_d[i])
    th = float(d.theta_d[i])
    harmonic = e * np.cos(2.0 * (theta - th)) if math.isfinite(th) else np.zeros_like(theta)
    return np.sqrt(np.clip(a_r / math.pi * (1.0 + harmonic), 0.0, None))


class _RTheta(NamedTuple):
    """One cell's r(theta) sampled for a figure, with what its panels say about it."""

    theta: np.ndarray  # directions (rad)
    r: np.ndarray  # exact R_c(theta)/R_p
    fit: np.ndarray  # second-harmonic approximation
    theta_d: float  # rad; NaN where undefined
    info: str  # the particle's figures, one per line
    rmax: float  # the radial extent shown


#: line styles of the exact curve and of its approximation
_EXACT_STYLE = dict(color="#1b4f8a", linewidth=1.4, label=r"exact $r(\theta)$")
_FIT_STYLE = dict(color="#d95f02", linewidth=1.3, linestyle="--",
                  label=r"$r^2 \approx (A_r/\pi)\,[1 + e_d \cos 2(\theta - \theta_d)]$,"
                        r" $A_r = A_{cell}/R_p^2$")


def _rtheta_curves(d: Any, i: int, n_theta: int) -> _RTheta:
    """Sample particle ``i``'s r(theta) on ``n_theta`` directions plus its cell's corners."""
    from ..fabric import r_theta

    t = d.tessellation
    local = t.local_polygon(i)
    corners = np.mod(np.arctan2(local[:, 1], local[:, 0]), 2 * math.pi)
    theta = np.unique(np.concatenate([np.linspace(0.0, 2 * math.pi, n_theta), corners]))
    r = r_theta(t, i, theta)
    fit = _approx(d, i, theta)
    e = float(d.e_d[i])
    th = float(d.theta_d[i])
    th_txt = f"{math.degrees(th):.1f}°" if math.isfinite(th) else "undefined"
    factor, unit = length_unit(float(t.radii[i]) * 10)
    info = (f"particle {i}\n$R_p$ = {t.radii[i] / factor:.4g} {unit}\n"
            f"$e_d$ = {e:.4f}\n$\\theta_d$ = {th_txt}\n$e_L$ = {float(d.e_L[i]):.4f}")
    rmax = float(max(r.max(), fit.max())) * 1.08
    return _RTheta(theta, r, fit, th, info, rmax)


def _rtheta_polar(ax: Axes, c: _RTheta, tag: str) -> None:
    """The polar panel: the disk, both curves, the theta_d axis and the radial rings."""
    th, rmax = c.theta_d, c.rmax
    ax.fill(c.theta, np.ones_like(c.theta), color=_DISK_FACE, zorder=0, label="particle")
    ax.plot(c.theta, np.ones_like(c.theta), color=_DISK_EDGE, linewidth=0.8)
    ax.plot(c.theta, c.r, **_EXACT_STYLE)
    ax.plot(c.theta, c.fit, **_FIT_STYLE)
    if math.isfinite(th):
        ax.plot([th, th + math.pi], [rmax, rmax], linestyle="none")
        ax.annotate("", xy=(th, rmax * 0.98), xytext=(th + math.pi, rmax * 0.98),
                    arrowprops=dict(arrowstyle="-", color=_BAR, linewidth=1.0,
                                    linestyle=":"))
    ax.set_rmax(rmax)
    step = 0.5 if rmax <= 2.6 else 1.0 if rmax <= 5.0 else None
    if step is None:
        ax.yaxis.set_major_locator(MaxNLocator(nbins=4))
    else:
        ax.set_rticks(np.arange(step, rmax, step))
    # the radial scale is stated in the title: tick labels would sit on the curves
    rings = ", ".join(f"{v:g}" for v in ax.get_yticks() if 0 < v < rmax)
    ax.set_yticklabels([])
    ax.tick_params(labelsize=7.5)
    ax.set_title(tag + r"$r(\theta) = R_c(\theta)/R_p$ (–)" + f"\ncircles: r = {rings}",
                 pad=12, loc="left" if tag else "center")
    ax.grid(linewidth=0.4, alpha=0.6)


def _rtheta_cartesian(ax: Axes, c: _RTheta, tag: str) -> None:
    """The cartesian panel: both curves against theta in degrees, the theta_d lines and the
    particle's figures in a box."""
    th = c.theta_d
    deg = np.degrees(c.theta)
    ax.axhline(1.0, color=_DISK_EDGE, linewidth=0.8, linestyle="-", alpha=0.7,
               label=r"particle surface, $r = 1$")
    ax.plot(deg, c.r, **_EXACT_STYLE)
    ax.plot(deg, c.fit, **_FIT_STYLE)
    if math.isfinite(th):
        for a in (math.degrees(th), math.degrees(th) + 180.0):
            ax.axvline(a % 360.0, color=_BAR, linewidth=0.9, linestyle=":")
    ax.set_xlim(0.0, 360.0)
    ax.set_xticks(np.arange(0, 361, 60))
    ax.set_ylim(0.0, c.rmax)
    ax.set_xlabel(r"direction $\theta$ (°)")
    ax.set_ylabel(r"$r(\theta) = R_c(\theta)/R_p$ (–)")
    if tag:
        ax.set_title(tag + r"$r$ against the direction $\theta$", loc="left")
    ax.grid(linewidth=0.4, alpha=0.4)
    # lower left: clear of the curves (r >= 1) and of the theta_d lines where possible
    side = 0.98 if math.isfinite(th) and math.degrees(th) % 180.0 < 90.0 else 0.02
    ax.text(side, 0.04, c.info, transform=ax.transAxes, ha="right" if side > 0.5
            else "left", va="bottom",
            fontsize=7.5, bbox=dict(boxstyle="round,pad=0.3", facecolor="white",
                                    edgecolor="#999999", linewidth=0.5))


def _rtheta_legend(fig: Figure, theta_d: float) -> None:
    """One legend below the panels: the two curves and, where it is defined, theta_d."""
    handles = [Line2D([], [], **_EXACT_STYLE), Line2D([], [], **_FIT_STYLE)]
    if math.isfinite(theta_d):
        handles.append(Line2D([], [], color=_BAR, linewidth=0.9, linestyle=":",
                              label=r"$\theta_d$"))
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 2),
               frameon=False)


@_styled
def plot_rtheta(description: Any, i: int, *, kind: str = "both", n_theta: int = 2881
                ) -> Figure:
    """r(theta) of the cell of particle ``i`` (0-based, input order) and its approximation.

    Parameters
    ----------
    description:
        A :class:`voidfabric.fabric.Description` (or a ``Tessellation``).
    i:
        The particle.
    kind:
        ``"both"`` (polar and cartesian panels side by side), ``"polar"`` or ``"cartesian"``.
    n_theta:
        Number of directions sampled on [0, 2 pi] (the cell's vertex directions are added, so
        the corners of the exact curve are sharp).

    Returns
    -------
    matplotlib.figure.Figure
    """
    if kind not in ("both", "polar", "cartesian"):
        raise ConfigError(f"kind={kind!r}: expected 'both', 'polar' or 'cartesian'")
    d = _as_description(description)
    t = d.tessellation
    if isinstance(i, bool) or not isinstance(i, int | np.integer) or not 0 <= int(i) < t.n:
        raise ConfigError(f"particle {i!r} is out of range 0..{t.n - 1}")
    curves = _rtheta_curves(d, int(i), n_theta)
    panels = ["polar", "cartesian"] if kind == "both" else [kind]
    size = (7.2, 3.3) if kind == "both" else ((3.8, 3.6) if kind == "polar" else (4.6, 3.2))
    fig = _new_figure(size)
    for k, panel in enumerate(panels):
        tag = f"({'ab'[k]}) " if len(panels) == 2 else ""
        if panel == "polar":
            _rtheta_polar(fig.add_subplot(1, len(panels), k + 1, projection="polar"), curves,
                          tag)
        else:
            _rtheta_cartesian(fig.add_subplot(1, len(panels), k + 1), curves, tag)
    if kind == "polar":
        fig.axes[0].text(1.02, 0.0, curves.info, transform=fig.axes[0].transAxes, fontsize=7.5,
                         va="bottom")
    _rtheta_legend(fig, curves.theta_d)
    return fig
