"""Force-chain networks from snapshots with contacts and contact forces.

Every contact is a segment between the two particle centres, its width proportional to the
contact force magnitude (the widest line is the largest force of the panel set). A contact
across the periodic boundary (image shift n != 0) is drawn twice, from x_i to x_j + H n and
from x_i - H n to x_j, and everything is clipped to the cell, so chains continue through the
boundary as they do in the packing.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from ..snapshot import Snapshot
from .response import empty_figure
from .style import DOUBLE, SINGLE, new_figure, styled

__all__ = ["contact_segments", "plot_force_chains"]


def contact_segments(snap: Snapshot) -> tuple[np.ndarray, np.ndarray]:
    """(segments (K, 2, 2) in m, force magnitudes (K,) in N) of a snapshot's contacts, with a
    second, shifted copy of each contact that crosses the periodic boundary."""
    if snap.contacts is None or len(snap.contacts) == 0:
        return np.empty((0, 2, 2)), np.empty(0)
    c = np.asarray(snap.contacts)
    x = snap.positions
    H = snap.cell
    shift = (np.zeros((len(c), 2)) if snap.contact_shifts is None
             else np.asarray(snap.contact_shifts, float))
    img = shift @ H.T  # H n per contact
    f = (np.ones(len(c)) if snap.contact_forces is None
         else np.linalg.norm(np.asarray(snap.contact_forces, float), axis=1))
    xi = x[c[:, 0]]
    xj = x[c[:, 1]] + img
    segs = [np.stack([xi, xj], axis=1)]
    forces = [f]
    cross = np.any(shift != 0, axis=1)
    if cross.any():
        segs.append(np.stack([xi[cross] - img[cross], x[c[cross, 1]]], axis=1))
        forces.append(f[cross])
    return np.concatenate(segs), np.concatenate(forces)


def _disk_images(snap: Snapshot) -> tuple[np.ndarray, np.ndarray]:
    """(centres (K, 2), diameters (K,)) in m of the disks and of those periodic images that
    reach into the cell, so that clipping to the cell tiles it exactly once."""
    H = snap.cell
    Hinv = np.linalg.inv(H)
    s = snap.positions @ Hinv.T
    # a disk of radius r reaches r * |row k of H^-1| in fractional coordinate k
    reach = snap.radii[:, None] * np.linalg.norm(Hinv, axis=1)[None, :]
    offs, diam = [snap.positions], [2.0 * snap.radii]
    for a in (-1, 0, 1):
        for b in (-1, 0, 1):
            if a == 0 and b == 0:
                continue
            si = s + np.array([a, b], float)
            inside = np.all((si + reach > 0.0) & (si - reach < 1.0), axis=1)
            if inside.any():
                offs.append(si[inside] @ H.T)
                diam.append(2.0 * snap.radii[inside])
    return np.concatenate(offs), np.concatenate(diam)


def plot_force_chains(panels: Sequence[tuple[str, Snapshot]], *, max_width: float = 2.2,
                      show_particles: bool = True) -> Figure:
    """One panel per (title, snapshot): contact force network, width proportional to |f|.

    Widths share one scale across the panels (``max_width`` points at the largest force), so
    the panels compare; the figure says the force of the widest line.
    """
    panels = [(t, s) for t, s in panels if s is not None and s.contacts is not None]
    if not panels:
        return empty_figure("no snapshot with contacts and forces: no force chains")
    n = len(panels)
    fig, axes = new_figure(DOUBLE if n > 1 else SINGLE, 3.5 if n > 1 else 3.3, 1, n,
                           squeeze=False)
    data = [contact_segments(s) for _, s in panels]
    fmax = max((float(f.max()) for _, f in data if f.size), default=1.0) or 1.0
    with styled():
        for ax, (title, snap), (segs, f) in zip(axes[0], panels, data, strict=True):
            H = snap.cell
            corners = np.array([[0, 0], H[:, 0], H[:, 0] + H[:, 1], H[:, 1]]) * 1e3
            cell = Polygon(corners, closed=True, fill=False, ec="k", lw=0.6, zorder=3)
            ax.add_patch(cell)
            if show_particles:
                offs, d = _disk_images(snap)
                disks = EllipseCollection(d * 1e3, d * 1e3, np.zeros_like(d), units="xy",
                                          offsets=offs * 1e3, offset_transform=ax.transData,
                                          facecolor="0.92", edgecolor="0.72", lw=0.2,
                                          zorder=1, rasterized=True)
                disks.set_clip_path(cell)
                ax.add_collection(disks)
            if f.size:
                lc = LineCollection(segs * 1e3, linewidths=0.15 + max_width * f / fmax,
                                    colors="k", capstyle="round", zorder=2)
                lc.set_clip_path(cell)
                ax.add_collection(lc)
            pad = 0.02 * float(np.ptp(corners[:, 0]))
            ax.set_xlim(corners[:, 0].min() - pad, corners[:, 0].max() + pad)
            ax.set_ylim(corners[:, 1].min() - pad, corners[:, 1].max() + pad)
            ax.set_aspect("equal")
            ax.set_xlabel(r"$x$ (mm)")
            ax.set_ylabel(r"$y$ (mm)")
            ax.set_title(title, loc="left")
        fig.suptitle(f"line width ∝ contact force (widest = {fmax:.3g} N)", fontsize=7)
    return fig
