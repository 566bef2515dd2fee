"""Physical plausibility of a packing handed to :func:`voidfabric.fabric.describe`.

A tessellation is defined for any set of weighted points, so nonsense input (radii given as
diameters, two copies of one particle, disks larger than the cell) would otherwise give
numbers. These checks refuse such input with one line (a :class:`voidfabric.errors.DataError`):

* **radii larger than the cell**: a disk whose radius reaches half the smallest width of the
  (reduced) cell overlaps its own periodic image; disks whose total area exceeds the cell area
  give a negative void ratio;
* **coincident centres**: two particles at the same place (closer than ``COINCIDENT_RTOL``
  times the smaller radius);
* **overlaps**: two disks overlapping by more than ``MAX_OVERLAP_FRACTION`` (20 %) of the
  smaller radius, delta = R_i + R_j - |x_j - x_i| > 0.2 min(R_i, R_j). The radical
  tessellation is defined for overlapping disks, so isolated large overlaps (an affinely
  sheared packing, a cell whose tilt a file did not keep) give one
  :class:`PlausibilityWarning` naming the largest and their count. Only a systematic pattern
  is refused: at least ``SYSTEMATIC_SHARE`` (half) of the overlapping neighbour pairs overlap
  that much and halving every radius would leave no such overlap; the message then asks
  "radii given as diameters?". DEM contact overlaps are orders of magnitude smaller (a
  Hertzian contact at 100 kPa between glass-stiff grains overlaps by about 1e-4 of the
  radius).

``describe(..., check=False)`` (CLI: ``--skip-checks``) skips every check here.

Overlapping pairs are found among the power-cell neighbours of the tessellation (two disks
that overlap share a cell edge unless a third disk covers their lens), and, where the
tessellation fails, by a direct search over the periodic images.
"""

from __future__ import annotations

import warnings

import numpy as np
from numba import njit

from ..cell import cell_widths, reduce_basis
from ..errors import DataError

__all__ = ["MAX_OVERLAP_FRACTION", "COINCIDENT_RTOL", "SYSTEMATIC_SHARE", "PlausibilityWarning",
           "check_before", "check_overlaps", "overlap_pairs"]

#: largest accepted overlap delta = R_i + R_j - d, as a fraction of min(R_i, R_j)
MAX_OVERLAP_FRACTION = 0.2
#: centres closer than this fraction of the smaller radius are coincident
COINCIDENT_RTOL = 1e-9
#: share of the overlapping pairs that must overlap beyond MAX_OVERLAP_FRACTION (with halved
#: radii leaving none) for the overlaps to be refused as systematic (radii given as diameters)
SYSTEMATIC_SHARE = 0.5


class PlausibilityWarning(UserWarning):
    """A packing with isolated large overlaps: described, but worth a look."""


def _name(ids: np.ndarray | list | None, i: int) -> str:
    return f"particle {i}" + (f" (id {int(ids[i])})" if ids is not None else "")


def check_before(positions: np.ndarray, radii: np.ndarray, cell: np.ndarray, source: str,
                 ids: np.ndarray | list | None = None) -> None:
    """Checks needing no neighbours: radii against the cell, exactly coincident centres."""
    hr, _ = reduce_basis(cell)
    wmin = min(cell_widths(hr))
    i = int(np.argmax(radii))
    if radii[i] >= 0.5 * wmin:
        raise DataError(f"{source}: {_name(ids, i)} has radius {radii[i]:.6g}, at least half the "
                        f"cell's smallest width {wmin:.6g}: it overlaps its own periodic image "
                        "(radii larger than the cell; wrong units or diameters?)")
    area = abs(float(np.linalg.det(cell)))
    solid = float(np.pi * np.sum(radii**2))
    if solid > area:
        hint = " (radii given as diameters?)" if solid / 4.0 < area else ""
        raise DataError(f"{source}: the disks cover {solid:.6g}, more than the cell area "
                        f"{area:.6g} (void ratio {(area - solid) / solid:.4g} < 0){hint}")
    if positions.shape[0] > 1:
        xs = np.sort(positions[:, 0])
        if not np.any(xs[1:] == xs[:-1]):  # no two equal x: no two equal centres
            return
        order = np.lexsort((positions[:, 1], positions[:, 0]))
        xs = positions[order]
        same = np.flatnonzero(np.all(xs[1:] == xs[:-1], axis=1))
        if same.size:
            a, b = sorted((int(order[same[0]]), int(order[same[0] + 1])))
            raise DataError(f"{source}: {_name(ids, a)} and {_name(ids, b)} have the same centre "
                            f"{positions[a].tolist()} (a duplicated particle?)")


def overlap_pairs(positions: np.ndarray, radii: np.ndarray, cell: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every overlapping pair (i < j, through any periodic image): (i, j, overlap delta).

    A direct search (scipy cKDTree over the 3x3 images of the reduced cell); used where the
    tessellation cannot be built, and by the tests as the independent route.
    """
    from scipy.spatial import cKDTree

    hr, _ = reduce_basis(cell)
    s = np.linalg.solve(hr, positions.T).T
    s -= np.floor(s)
    base = s @ hr.T
    n = base.shape[0]
    shifts = np.array([(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)], dtype=float)
    pts = (base[None, :, :] + (shifts @ hr.T)[:, None, :]).reshape(-1, 2)
    owner = np.tile(np.arange(n), len(shifts))
    tree = cKDTree(pts)
    centre = cKDTree(base)
    rmax = float(radii.max())
    found = centre.query_ball_tree(tree, 2.0 * rmax)
    ii, jj, dd = [], [], []
    for i, lst in enumerate(found):
        if not lst:
            continue
        lst = np.asarray(lst)
        j = owner[lst]
        d = np.hypot(*(pts[lst] - base[i]).T)
        delta = radii[i] + radii[j] - d
        keep = (delta > 0) & (j > i)
        ii.append(np.full(int(keep.sum()), i))
        jj.append(j[keep])
        dd.append(delta[keep])
    if not ii:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
    return np.concatenate(ii), np.concatenate(jj), np.concatenate(dd)


def _refuse(i: int, j: int, d: float, delta: float, radii: np.ndarray, source: str,
            ids: np.ndarray | list | None, halved_ok: bool) -> DataError:
    rmin = min(radii[i], radii[j])
    what = ("have coincident centres" if d <= COINCIDENT_RTOL * rmin else
            f"overlap by {delta:.4g} = {delta / rmin:.1%} of the smaller radius (more than "
            f"{MAX_OVERLAP_FRACTION:.0%})")
    hint = "; radii given as diameters?" if halved_ok and d > COINCIDENT_RTOL * rmin else ""
    return DataError(f"{source}: {_name(ids, i)} and {_name(ids, j)} {what}: R = "
                     f"{radii[i]:.6g}, {radii[j]:.6g}, centre distance {d:.6g}{hint}")


def _judge(i: np.ndarray, j: np.ndarray, d: np.ndarray, radii: np.ndarray, source: str,
           ids: np.ndarray | list | None, refuse: bool = False, n_over_rest: int = 0) -> None:
    """Refuse coincident centres and systematic overlaps, warn for isolated ones; ``refuse``:
    refuse any large overlap (the tessellation failed, and the overlap is its cause).

    ``i, j, d`` are pairs and their centre distances; ``n_over_rest`` counts overlapping
    pairs left out of them, each of which overlaps by less than ``MAX_OVERLAP_FRACTION``
    (also with halved radii) and has distinct centres, so only the share of large overlaps
    needs it."""
    rmin = np.minimum(radii[i], radii[j])
    delta = radii[i] + radii[j] - d
    coincident = d <= COINCIDENT_RTOL * rmin
    bad = (delta > MAX_OVERLAP_FRACTION * rmin) | coincident
    if not np.any(bad):
        return
    if np.any(coincident):  # one centre on another: refused whatever the rest
        k = int(np.flatnonzero(coincident)[0])
        a, b = sorted((int(i[k]), int(j[k])))
        raise _refuse(a, b, float(d[k]), float(delta[k]), radii, source, ids, False)
    # radii given as diameters: halving them leaves no implausible overlap, and most
    # overlapping neighbours overlap by about a radius
    delta_half = 0.5 * (radii[i] + radii[j]) - d
    halved_ok = bool(np.all(delta_half <= MAX_OVERLAP_FRACTION * 0.5 * rmin))
    n_bad, n_over = int(bad.sum()), int((delta > 0).sum()) + int(n_over_rest)
    k = int(np.argmax(np.where(bad, delta / rmin, -np.inf)))
    a, b = sorted((int(i[k]), int(j[k])))
    if refuse or (halved_ok and n_bad >= 2 and n_bad >= SYSTEMATIC_SHARE * n_over):
        halved_ok = halved_ok and n_bad >= SYSTEMATIC_SHARE * n_over
        raise _refuse(a, b, float(d[k]), float(delta[k]), radii, source, ids, True)
    warnings.warn(f"{source}: {n_bad} pair(s) of disks overlap by more than "
                  f"{MAX_OVERLAP_FRACTION:.0%} of the smaller radius, the largest "
                  f"{_name(ids, a)} and {_name(ids, b)} by {float(delta[k] / rmin[k]):.1%}; "
                  "the radical tessellation is defined for them (described as given)",
                  PlausibilityWarning, stacklevel=4)


@njit(cache=True, error_model="numpy")
def _edge(i, e, neighbors, shifts, pos, radii, cell, frac, ctol):
    """Edge ``e`` of particle i's cell as a pair for the screens: ``(bad, delta, slack)``,
    whether the pair may be implausible (overlap > frac min(R), or centres closer than
    ctol min(R), with a rounding margin ``slack``) and its overlap delta."""
    j = neighbors[e]
    s0 = shifts[e, 0]
    s1 = shifts[e, 1]
    bx = pos[j, 0] + s0 * cell[0, 0] + s1 * cell[0, 1] - pos[i, 0]
    by = pos[j, 1] + s0 * cell[1, 0] + s1 * cell[1, 1] - pos[i, 1]
    d = np.sqrt(bx * bx + by * by)
    rmin = min(radii[i], radii[j])
    delta = radii[i] + radii[j] - d
    slack = 1e-9 * (radii[i] + radii[j] + d)
    bad = delta + slack > frac * rmin or d <= ctol * rmin * (1.0 + 1e-9) + slack
    return bad, delta, slack


@njit(cache=True, error_model="numpy")
def _screen(offsets, neighbors, shifts, pos, radii, cell, frac, ctol):
    """True where some neighbour pair may be implausible (:func:`_edge`); the margins make
    it flag every pair the exact test refuses."""
    n = offsets.shape[0] - 1
    for i in range(n):
        for e in range(offsets[i], offsets[i + 1]):
            if neighbors[e] <= i:
                continue
            if _edge(i, e, neighbors, shifts, pos, radii, cell, frac, ctol)[0]:
                return True
    return False


@njit(cache=True, error_model="numpy")
def _collect(offsets, neighbors, shifts, pos, radii, cell, frac, ctol):
    """The neighbour pairs (i < j, in edge order) the exact test must see, once
    :func:`_screen` has flagged one: ``(edges, n_over_rest)``. They are the pairs
    :func:`_screen` flags and those whose overlap is zero to within its margin (the exact test
    decides whether they overlap), as their edges; ``n_over_rest`` counts the other pairs
    that certainly overlap."""
    n = offsets.shape[0] - 1
    n_over_rest = 0
    edges = np.empty(64, dtype=np.int64)
    m = 0
    for i in range(n):
        for e in range(offsets[i], offsets[i + 1]):
            if neighbors[e] <= i:
                continue
            bad, delta, slack = _edge(i, e, neighbors, shifts, pos, radii, cell, frac, ctol)
            if not bad:
                if delta > slack:
                    n_over_rest += 1
                    continue
                if delta < -slack:
                    continue
            if m == edges.shape[0]:
                grown = np.empty(2 * m, dtype=np.int64)
                grown[:m] = edges
                edges = grown
            edges[m] = e
            m += 1
    return edges[:m], n_over_rest


def check_overlaps(t, source: str, ids: np.ndarray | list | None = None) -> None:
    """Refuse implausible overlaps and coincident centres among the tessellation's neighbours.

    A compiled screen first (with a rounding margin); only where it flags a pair does the
    exact vectorised test decide, on the pairs a second compiled pass picks for it, and name
    the pair."""
    args = (t.offsets, t.neighbors, t.shifts, t.positions, t.radii, t.cell,
            MAX_OVERLAP_FRACTION, COINCIDENT_RTOL)
    if not _screen(*args):
        return
    edges, n_over_rest = _collect(*args)
    i = np.searchsorted(t.offsets, edges, side="right") - 1  # the cell each edge is of
    j = np.asarray(t.neighbors)[edges]
    branch = t.positions[j] + t.shifts[edges] @ t.cell.T - t.positions[i]
    d = np.hypot(branch[:, 0], branch[:, 1])
    _judge(i, j, d, t.radii, source, ids, n_over_rest=n_over_rest)


def diagnose(positions: np.ndarray, radii: np.ndarray, cell: np.ndarray, source: str,
             ids: np.ndarray | list | None = None) -> None:
    """Search every overlapping pair directly; raise the plausibility error if one is found."""
    i, j, delta = overlap_pairs(positions, radii, cell)
    if i.size:
        _judge(i, j, radii[i] + radii[j] - delta, radii, source, ids, refuse=True)
