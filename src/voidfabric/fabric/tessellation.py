"""Periodic radical (power, Laguerre) tessellation of disks in a parallelogram cell.

The cell of particle i is {x : |x - P_i|^2 - R_i^2 <= |x - P_j|^2 - R_j^2 for every j, periodic
images included} (docs/explanation/method.md). Two independent routes:

* ``method="fast"`` (default): a numba kernel clipping a starting polygon by the power
  half-planes of the neighbours found with a cell list over the periodic images, nearest first,
  with a certified stopping radius (see :mod:`voidfabric.fabric._kernels`). Cost O(N).
* ``method="qhull"``: the reference. scipy's qhull convex hull of the lifted points
  (x, y, x^2 + y^2 - R^2), particles and enough periodic ghost images, lower hull = regular
  triangulation; each cell is the fan of power centres around its particle. Cost O(N log N).

Both reduce the lattice basis first (:func:`voidfabric.cell.reduce_basis`), so any
equivalent cell H U gives the same cells, and merge consecutive vertices closer than RTOL (1e-10)
times the polygon's largest vertex distance (co-circular points of perfect lattices give no
duplicate vertices or zero-length edges). The fast route processes the particles in cell-list
order (memory locality) and permutes the result back to input order.
Lengths are in the units of the input (m in the package).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numba
import numpy as np

from .._jit import call_with_threads, max_threads, prefer_omp_layer
from ..cell import cell_widths, reduce_basis, wrap_fractional
from ..errors import ConfigError, DataError
from ..snapshot import Snapshot
from . import _kernels as K

__all__ = ["Tessellation", "tessellate", "as_snapshot"]

RTOL = 1e-10  # relative tolerance: vertices on a clip line, merged vertices


@dataclass(frozen=True, eq=False)
class Tessellation:
    """The power cells of a periodic packing (all lengths in m, areas in m^2).

    Attributes
    ----------
    positions : (N, 2) centres wrapped into ``cell`` (input order).
    radii : (N,) radii.
    cell : (2, 2) the cell matrix H as given (columns = lattice vectors).
    areas : (N,) cell areas.
    offsets : (N+1,) polygon of i = ``vertices[offsets[i]:offsets[i+1]]``.
    vertices : (V, 2) absolute vertex coordinates, CCW around each particle's own centre
        (computed from ``local`` on first use: the descriptors need only ``local``).
    neighbors : (V,) the particle across edge k (vertex k -> k+1 of its polygon).
    shifts : (V, 2) integer image of that neighbour: it sits at ``positions[j] + cell @ shift``.
    method : "fast" or "qhull".
    """

    positions: np.ndarray
    radii: np.ndarray
    cell: np.ndarray
    areas: np.ndarray
    offsets: np.ndarray
    neighbors: np.ndarray
    shifts: np.ndarray
    method: str
    local: np.ndarray = field(repr=False)  # (V, 2) vertices relative to their particle centre

    @cached_property
    def vertices(self) -> np.ndarray:
        """(V, 2) absolute vertex coordinates (m): each particle's centre plus its ``local``
        vertices."""
        owner = np.repeat(self.positions, np.diff(self.offsets), axis=0)
        return owner + self.local

    @property
    def n(self) -> int:
        """Number of particles."""
        return int(self.positions.shape[0])

    def polygon(self, i: int) -> np.ndarray:
        """Vertices (k, 2) of the cell of particle ``i``, absolute (m), CCW."""
        return self.vertices[self.offsets[i]:self.offsets[i + 1]]

    def local_polygon(self, i: int) -> np.ndarray:
        """Vertices (k, 2) of the cell of particle ``i`` relative to its centre (m), CCW."""
        return self.local[self.offsets[i]:self.offsets[i + 1]]

    def edges(self, i: int) -> list[tuple[int, tuple[int, int]]]:
        """(neighbour, image shift) across each edge of cell ``i``, in polygon order."""
        sl = slice(self.offsets[i], self.offsets[i + 1])
        return [(int(j), (int(s[0]), int(s[1])))
                for j, s in zip(self.neighbors[sl], self.shifts[sl], strict=True)]


def as_snapshot(positions, radii=None, cell=None, source: str = "describe", *,
                plane: str | None = None) -> Snapshot:
    """Validated :class:`Snapshot` from a Snapshot or from arrays.

    ``positions`` (N, 2) m, or (N, 3) with a constant third coordinate (or any, with
    ``plane``); ``radii`` (N,) m; ``cell`` any layout :func:`voidfabric.boxes.as_cell`
    accepts (2x2, 3x3, 4 numbers, LAMMPS bounds, a freud Box).
    """
    from ..boxes import as_cell, as_positions

    if isinstance(positions, Snapshot):
        if radii is not None or cell is not None:
            raise DataError(f"{source}: give either a Snapshot or positions, radii and cell")
        return positions
    if radii is None or cell is None:
        raise DataError(f"{source}: positions, radii and cell are all required")
    if isinstance(radii, bool) or (np.ndim(radii) and any(isinstance(v, bool | np.bool_)
                                                         for v in np.ravel(radii)[:1])):
        raise DataError(f"{source}: radii are booleans, not numbers")
    h = as_cell(cell, plane=plane, source=source)
    x = as_positions(positions, plane=plane, source=source)
    return Snapshot(h, x, radii, source=source)


def tessellate(positions, radii=None, cell=None, method: str = "fast", *,
               threads: int | None = None) -> Tessellation:
    """Periodic radical tessellation of a packing.

    Parameters
    ----------
    positions : (N, 2) array of centres (m), or a :class:`~voidfabric.snapshot.Snapshot`
        (then ``radii`` and ``cell`` are omitted).
    radii : (N,) radii (m).
    cell : (2, 2) cell matrix H, columns = lattice vectors (m), det H > 0.
    method : "fast" (numba kernel, default) or "qhull" (scipy reference).
    threads : threads of the fast route. None (default): automatic, one thread up to
        AUTO_PARTICLES_PER_THREAD particles per thread, else the CPUs this process may use
        (shared with a sweep's other workers), so large packings are split over the cores
        and small ones avoid the threads' start-up cost. An integer: at most that many, with
        at least MIN_PARTICLES_PER_THREAD particles each. The cells are the same, bit for
        bit, for every count.

    Raises
    ------
    DataError
        Invalid arrays, or a particle whose centre lies outside its own power cell (it sits
        inside a larger disk j: |P_i - P_j|^2 < R_j^2 - R_i^2); the message names the particle.
    """
    snap = as_snapshot(positions, radii, cell, source="tessellate")
    return _tessellate_snapshot(snap, method, threads=threads)


def _tessellate_snapshot(snap: Snapshot, method: str, reuse: dict | None = None,
                         threads: int | None = 1) -> Tessellation:
    """``reuse`` (fast route): a dict whose arrays the result is written into and kept in
    for the next call (frame after frame, no fresh pages); the result is then valid only
    until that next call."""
    x = np.ascontiguousarray(snap.positions, dtype=float)
    r = np.ascontiguousarray(snap.radii, dtype=float)
    h = np.array(snap.cell, dtype=float)
    if method == "fast":
        local, nb, sh, off, areas = _fast(x, r, h, snap.source, reuse, threads)
    elif method == "qhull":
        local, nb, sh, off = _qhull(x, r, h, snap.source)
        areas = _shoelace(local, off)
    else:
        raise DataError(f"{snap.source}: unknown tessellation method {method!r}"
                        " (expected 'fast' or 'qhull')")
    return Tessellation(positions=x, radii=r, cell=h, areas=areas, offsets=off,
                        neighbors=nb, shifts=sh, method=method, local=local)


def _shoelace(local: np.ndarray, off: np.ndarray) -> np.ndarray:
    nxt = np.arange(local.shape[0]) + 1
    nxt[off[1:] - 1] = off[:-1]
    cr = local[:, 0] * local[nxt, 1] - local[:, 1] * local[nxt, 0]
    return 0.5 * np.add.reduceat(cr, off[:-1]) if local.shape[0] else np.zeros(0)


def _outside_error(source: str, i: int, j: int, x, r) -> DataError:
    return DataError(
        f"{source}: particle {i} has its centre outside its own power cell: it lies inside the"
        f" larger disk of particle {j} (|P_i - P_j|^2 < R_j^2 - R_i^2 with R_i = {r[i]:.6g},"
        f" R_j = {r[j]:.6g}), so r(theta) is undefined")


def _reduced_frame(x: np.ndarray, h: np.ndarray):
    """Reduced cell, U, positions wrapped into it and their integer offsets k (x' = x - Hr k)."""
    hr, u = reduce_basis(h)
    s, k = wrap_fractional(x, hr)
    return hr, u, s, s @ hr.T, k


# ----------------------------------------------------------------------------- fast route

_LOCAL = threading.local()


def _workspace(cap: int):
    """Scratch output buffers of the fast kernel (per thread, reused between calls: fresh
    large arrays would cost page faults on every call)."""
    ws = getattr(_LOCAL, "ws", None)
    if ws is None or ws[0].shape[0] < cap:
        ws = (np.empty((cap, 2)), np.empty(cap, dtype=np.int64), np.empty((cap, 2), dtype=np.int64))
        _LOCAL.ws = ws
    return ws


def _buffers(reuse: dict | None, total: int, n: int):
    """Result arrays for ``total`` vertices and ``n`` particles: fresh, or views of the
    arrays kept in ``reuse`` (grown when too small)."""
    shapes = {"xy": ((total, 2), float),
              "nb": ((total,), np.int64), "sh": ((total, 2), np.int64),
              "off": ((n + 1,), np.int64), "areas": ((n,), float)}
    out = []
    for key, (shape, dt) in shapes.items():
        if reuse is None:
            out.append(np.empty(shape, dtype=dt))
            continue
        buf = reuse.get(key)
        if buf is None or buf.shape[0] < shape[0]:
            buf = np.empty((int(shape[0] * 1.25) + 16,) + shape[1:], dtype=dt)
            reuse[key] = buf
        out.append(buf[:shape[0]])
    return out


#: fewest particles per thread for the fast route to split a packing between threads
MIN_PARTICLES_PER_THREAD = 1000
#: with ``threads=None``: fewest particles per thread of the automatic choice (a packing of
#: tens of thousands of disks takes milliseconds, where starting threads is not free)
AUTO_PARTICLES_PER_THREAD = 25_000
#: vertex slots of the fast route per particle. The vertices of a periodic tessellation of
#: n cells number at most 6 n in all (Euler's formula on the torus, every vertex shared by
#: three cells or more), so one chunk never needs more; with several, each chunk gets a
#: slack of CHUNK_SLACK slots per particle, as a part of the cell can hold more than 6 per
#: particle, and FIRST_SLACK more (a larger buffer is taken when a chunk needs more)
SLOTS_PER_PARTICLE = 6
CHUNK_SLACK = 0.25
FIRST_SLACK = 64


def _thread_count(threads: int | None, n: int) -> int:
    """Threads of the fast route for ``n`` particles: ``threads`` (None: the engine's policy,
    :func:`voidfabric._jit.max_threads`, with one thread per AUTO_PARTICLES_PER_THREAD
    particles at most), at most numba's thread count and one per MIN_PARTICLES_PER_THREAD
    particles."""
    if threads is None:
        threads = max(1, min(max_threads(), n // AUTO_PARTICLES_PER_THREAD))
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise ConfigError(f"threads = {threads!r} must be an integer >= 1 (or None)")
    return int(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS,
                          n // MIN_PARTICLES_PER_THREAD)))


@dataclass(frozen=True)
class _Bins:
    """The fast route's cell list: ``nbx`` x ``nby`` bins over the reduced cell, each
    particle's bin ``pbin`` (N, 2), the particles bin by bin (``items``, from
    ``bin_start``), the ring steps ``stx``, ``sty`` (bins) and the smallest ring width
    ``wmin`` (m)."""

    nbx: int
    nby: int
    pbin: np.ndarray
    bin_start: np.ndarray
    items: np.ndarray
    stx: int
    sty: int
    wmin: float

    @classmethod
    def of(cls, s: np.ndarray, hr: np.ndarray) -> _Bins:
        """Bins of about one particle each for fractional positions ``s`` in the reduced cell
        ``hr``: the first batch (rings 0..2, ~25 candidates) then reaches 2 w, beyond the
        stopping radius of most cells of a dense polydisperse packing (fewest candidates and
        extra rings among the sizes tried on 4,000 disks). Where bins are much thinner along
        one direction than across (a cell narrower than about one disk spacing), a ring steps
        several bins along it."""
        n = s.shape[0]
        wa, wb = cell_widths(hr)
        det = abs(float(np.linalg.det(hr)))
        target = np.sqrt(det / n)
        nbx = max(1, int(wa / target))
        nby = max(1, int(wb / target))
        pbin = np.empty((n, 2), dtype=np.int64)
        bin_start = np.empty(nbx * nby + 1, dtype=np.int64)
        items = np.empty(n, dtype=np.int64)
        K.bin_kernel(np.ascontiguousarray(s), nbx, nby, pbin, bin_start, items)
        bwx, bwy = wa / nbx, wb / nby
        stx = max(1, int(bwy / bwx))
        sty = max(1, int(bwx / bwy))
        return cls(nbx, nby, pbin, bin_start, items, stx, sty, min(stx * bwx, sty * bwy))

    def grid(self, hr: np.ndarray, u: np.ndarray, bin_items: np.ndarray) -> K.BinGrid:
        """The kernel's bin grid of the reduced cell ``hr`` (``u``: its basis change) with
        ``bin_items`` the particle indices bin by bin, as the kernel's particles are
        ordered."""
        return K.BinGrid(hr, u, self.nbx, self.nby, self.stx, self.sty, self.bin_start,
                         bin_items)


def _search_bounds(hr: np.ndarray, r: np.ndarray, wmin: float) -> tuple[float, float, int]:
    """(rmax, box, max_rings): the largest radius (m), the starting box's half size (m) and
    the rings after which every cell has stopped (its rho never exceeds box sqrt(2))."""
    box = float(np.hypot(*hr[:, 0]) + np.hypot(*hr[:, 1]))
    rmax = float(r.max())
    rho0 = box * np.sqrt(2.0)
    max_rings = int(np.ceil((rho0 + np.sqrt(rho0**2 + rmax**2)) / wmin)) + 2
    return rmax, box, max_rings


def _in_bin_order(items: np.ndarray, pos: np.ndarray, r: np.ndarray, kshift: np.ndarray,
                  pbin: np.ndarray) -> K.TessParticles:
    """The particles permuted into bin order ``items`` (neighbours then sit close in
    memory)."""
    pos_s = np.empty_like(pos)
    r_s = np.empty_like(r)
    k_s = np.empty_like(kshift)
    b_s = np.empty_like(pbin)
    K.gather_kernel(items, pos, r, kshift, pbin, pos_s, r_s, k_s, b_s)
    return K.TessParticles(pos_s, r_s, k_s, b_s)


def _first_chunks(n: int, nthreads: int) -> tuple[np.ndarray, np.ndarray]:
    """(starts, caps): chunks of consecutive particles (bin order), one per thread, and each
    one's first buffer size (see SLOTS_PER_PARTICLE)."""
    starts = np.linspace(0, n, nthreads + 1).astype(np.int64)
    size = np.diff(starts)
    caps = SLOTS_PER_PARTICLE * size + FIRST_SLACK
    if nthreads > 1:
        caps += (CHUNK_SLACK * size).astype(np.int64)
    return starts, caps


def _clip_chunks(nthreads: int, starts: np.ndarray, caps: np.ndarray,
                 parts: K.TessParticles, grid: K.BinGrid, limits: K.TessLimits,
                 vstart: np.ndarray, vcount: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, K.CellBuffers]:
    """One pass of the clipping kernel over the chunks, on ``nthreads`` threads, into
    buffers of ``caps`` slots per chunk; returns each chunk's (error code, particles) ``err``
    (C, 3), its vertex count ``totals`` (C,) and the buffers written."""
    n = parts.pos.shape[0]
    bases = np.concatenate(([0], np.cumsum(caps)[:-1])).astype(np.int64)
    out_xy, out_nb, out_sh = _workspace(int(caps.sum()))
    areas = np.empty(n)
    err = np.zeros((nthreads, 3), dtype=np.int64)
    totals = np.zeros(nthreads, dtype=np.int64)
    out = K.CellBuffers(out_xy, out_nb, out_sh, vstart, vcount, areas)
    _on_threads(nthreads, K.tessellate_chunks_serial, K.tessellate_chunks,
                K.ChunkPlan(starts, bases, caps, err, totals), parts, grid, limits, out)
    return err, totals, out


def _on_threads(nthreads: int, serial: Any, parallel: Any, *args: Any) -> None:
    """Call the kernel ``serial(*args)`` on one thread, or its ``parallel=True`` variant on
    ``nthreads`` (same results)."""
    if nthreads == 1:
        serial(*args)
    else:
        prefer_omp_layer()  # the engine's order of layers, if nothing parallel ran yet
        call_with_threads(nthreads, parallel, *args)


def _first_outside(source: str, x: np.ndarray, r: np.ndarray, parts: K.TessParticles,
                   grid: K.BinGrid, limits: K.TessLimits, out: K.CellBuffers) -> DataError:
    """The error naming the lowest particle (input order) whose centre lies outside its
    cell, with its nearest offending disk: the kernel rerun on the particles in input order
    (``parts``, ``grid``), one chunk, which stops at the first one."""
    e1 = np.zeros((1, 3), dtype=np.int64)
    one = np.array([0, len(r)], dtype=np.int64)
    plan = K.ChunkPlan(one, np.zeros(1, dtype=np.int64),
                       np.array([out.out_xy.shape[0]], dtype=np.int64), e1,
                       np.zeros(1, dtype=np.int64))
    K.tessellate_chunks_serial(plan, parts, grid, limits, out)
    return _outside_error(source, int(e1[0, 1]), int(e1[0, 2]), x, r)


def _raise_on_bug(err: np.ndarray) -> None:
    """Stop on a kernel error code that no larger buffer cures (a bug, not a user error)."""
    codes = err[:, 0]
    bad = np.flatnonzero(codes != K.OK)
    if bad.size:  # pragma: no cover - a bug, not a user error
        c = int(bad[0])
        raise RuntimeError(f"fast tessellation failed (code {codes[c]}, particle "
                           f"{err[c, 1]})")


def _fast(x, r, h, source, reuse: dict | None = None, threads: int | None = 1):
    """The fast route: (local vertices, neighbours, shifts, offsets, areas) in input order.
    The kernel works on the particles in bin order, in chunks of its own buffer slots; a
    pass whose candidate, polygon or output buffers were too small is repeated with larger
    ones, and the result is permuted back to input order at the end."""
    n = x.shape[0]
    hr, u, s, pos, kshift = _reduced_frame(x, h)
    bins = _Bins.of(s, hr)
    rmax, box, max_rings = _search_bounds(hr, r, bins.wmin)
    cand_cap, poly_cap = 512, 128
    srt = bins.items
    parts = _in_bin_order(srt, pos, r, kshift, bins.pbin)
    grid = bins.grid(hr, u, np.arange(n, dtype=np.int64))
    nthreads = _thread_count(threads, n)
    starts, caps = _first_chunks(n, nthreads)
    vstart = np.empty(n, dtype=np.int64)
    vcount = np.empty(n, dtype=np.int64)
    for _ in range(20):
        limits = K.TessLimits(rmax, bins.wmin, box, RTOL, 2, max_rings, cand_cap, poly_cap)
        err, totals, out = _clip_chunks(nthreads, starts, caps, parts, grid, limits,
                                        vstart, vcount)
        codes = err[:, 0]
        if (codes == K.ERR_CENTRE_OUTSIDE).any():
            raise _first_outside(source, x, r, K.TessParticles(pos, r, kshift, bins.pbin),
                                 bins.grid(hr, u, bins.items), limits, out)
        if (codes == K.ERR_CAND_BUFFER).any():
            cand_cap *= 4
            continue
        if (codes == K.ERR_POLY_BUFFER).any():
            poly_cap *= 4
            continue
        _raise_on_bug(err)
        if (totals > caps).any():
            caps = np.maximum(caps, totals)
            continue
        res_xy, res_nb, res_sh, res_off, res_areas = _buffers(reuse, int(totals.sum()), n)
        _on_threads(nthreads, K.unsort_kernel, K.unsort_kernel_parallel, srt, vstart, vcount,
                    out.out_xy, out.out_nb, out.out_sh, out.areas, res_off, res_xy, res_nb,
                    res_sh, res_areas)
        return res_xy, res_nb, res_sh, res_off, res_areas
    raise RuntimeError("fast tessellation: buffers did not converge")  # pragma: no cover


# ---------------------------------------------------------------------------- qhull route

def _qhull(x, r, h, source):
    from scipy.spatial import ConvexHull, QhullError

    n = x.shape[0]
    hr, u, s, _, kshift = _reduced_frame(x, h)
    wa, wb = cell_widths(hr)
    det = abs(float(np.linalg.det(hr)))
    rmax = float(r.max())
    margin = 3.0 * np.sqrt(det / n) + 2.0 * rmax
    centre = hr @ np.array([0.5, 0.5])
    for _ in range(30):
        gs, gi, gn = lifted_ghosts(s, hr, margin / wa, margin / wb)
        xy = gs @ hr.T - centre
        _check_centres(xy, r[gi], gi, n, rmax, source, x, r)
        scale = np.sqrt(det / n)
        xy_s = xy / scale
        w = (r[gi] / scale) ** 2
        pts = np.column_stack([xy_s, (xy_s**2).sum(axis=1) - w])
        try:
            hull = ConvexHull(pts, qhull_options="Qt Qbb Qc")
        except QhullError:  # too few ghosts: flat (e.g. one disk in a very thin cell)
            margin *= 2.0
            continue
        lower = hull.equations[:, 2] < -1e-12
        tri = hull.simplices[lower]
        out = _fans(tri, xy, r[gi], n)
        if out[0] is None and out[1] < 0:
            margin *= 2.0
            continue
        if out[0] is None:
            i = out[1]
            d2 = ((xy - xy[i]) ** 2).sum(axis=1) + r[i] ** 2 - r[gi] ** 2
            d2[i] = np.inf
            raise _outside_error(source, i, int(gi[int(np.argmin(d2))]), x, r)
        local, nbg, off = out
        rho = np.sqrt(np.maximum.reduceat((local**2).sum(axis=1), off[:-1]))
        need = rho + np.sqrt(rho**2 + rmax**2 - r**2)
        if need.max() > margin:
            margin = 1.25 * need.max()
            continue
        nb = gi[nbg]
        owner = np.repeat(np.arange(n), np.diff(off))
        # reduced shift n' relative to the reduced-wrapped positions -> the user's basis
        s_red = gn[nbg] - kshift[nb] + kshift[owner]
        sh = s_red @ u.T
        # validation: an edge whose power bisector passes on the far side of the centre
        d = xy[nbg] - xy[owner]
        c2 = (d**2).sum(axis=1) + r[owner] ** 2 - r[nb] ** 2
        if np.any(c2 < 0):
            e = int(np.argmax(c2 < 0))
            raise _outside_error(source, int(owner[e]), int(nb[e]), x, r)
        return local, nb.astype(np.int64), sh.astype(np.int64), off
    raise RuntimeError("qhull tessellation: ghost margin did not converge")  # pragma: no cover


def _check_centres(xy, rg, gi, n, rmax, source, x, r) -> None:
    """Raise for the first particle i (input order) whose centre lies inside a larger disk j,
    |P_i - P_j|^2 < R_j^2 - R_i^2, over the ghost points xy (particles first), naming the
    nearest such j. Only pairs closer than R_max can qualify (k-d tree search)."""
    from scipy.spatial import cKDTree

    dm = cKDTree(xy[:n]).sparse_distance_matrix(cKDTree(xy), rmax, output_type="ndarray")
    i, j, d = dm["i"], dm["j"], dm["v"]
    bad = (i != j) & (d * d + r[i] ** 2 - rg[j] ** 2 < 0)
    if np.any(bad):
        i, j, d = i[bad], j[bad], d[bad]
        first = i == i.min()
        k = int(np.argmin(np.where(first, d, np.inf)))
        raise _outside_error(source, int(i[k]), int(gi[j[k]]), x, r)


def lifted_ghosts(s: np.ndarray, hr: np.ndarray, fa: float, fb: float):
    """Fractional coordinates of the particles (first, unshifted) and of all their images with
    fractional coordinates in [-fa, 1 + fa] x [-fb, 1 + fb]; with the particle index and the
    integer image shift of each point."""
    n = s.shape[0]
    ma = int(np.ceil(fa)) + 1
    mb = int(np.ceil(fb)) + 1
    ga, gb = np.meshgrid(np.arange(-ma, ma + 1), np.arange(-mb, mb + 1), indexing="ij")
    shifts = np.column_stack([ga.ravel(), gb.ravel()]).astype(np.int64)
    shifts = shifts[np.any(shifts != 0, axis=1)]
    pts = [s]
    idx = [np.arange(n)]
    shf = [np.zeros((n, 2), dtype=np.int64)]
    step = max(1, 4_000_000 // max(n, 1))  # bound the temporary arrays
    for k in range(0, len(shifts), step):
        sh = shifts[k:k + step]
        t = s[None, :, :] + sh[:, None, :]  # (S, N, 2)
        keep = ((t[..., 0] >= -fa) & (t[..., 0] <= 1 + fa)
                & (t[..., 1] >= -fb) & (t[..., 1] <= 1 + fb))
        si, pi = np.nonzero(keep)
        pts.append(t[si, pi])
        idx.append(pi)
        shf.append(sh[si])
    return np.concatenate(pts), np.concatenate(idx), np.concatenate(shf)


def _fans(tri: np.ndarray, xy: np.ndarray, w_r: np.ndarray, n: int):
    """Cells of points 0..n-1 from the triangles of the regular triangulation: CCW fan walk.

    Returns (local vertices, ghost index of the neighbour across each edge, offsets), or
    (None, i, None) when particle i is not a vertex of the triangulation, or (None, -1, None)
    when a fan is open (the ghost layer is too thin).
    """
    a, b, c = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    tri = tri.copy()
    flip = cross < 0
    tri[flip, 1], tri[flip, 2] = tri[flip, 2].copy(), tri[flip, 1].copy()
    # power centre: 2 (P_b - P_a).c = (|P_b|^2 - w_b) - (|P_a|^2 - w_a), likewise for c
    lift = (xy**2).sum(axis=1) - w_r**2
    pa, pb, pc = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]
    m = np.stack([2 * (pb - pa), 2 * (pc - pa)], axis=1)  # (T, 2, 2)
    rhs = np.stack([lift[tri[:, 1]] - lift[tri[:, 0]], lift[tri[:, 2]] - lift[tri[:, 0]]], axis=1)
    cen = np.linalg.solve(m, rhs[..., None])[..., 0]
    # for each triangle and each corner i (in CCW order i, u, v): key (i, u) -> (triangle, v)
    nxt: dict[tuple[int, int], tuple[int, int]] = {}
    first: dict[int, int] = {}
    for t, (p, q, s_) in enumerate(tri.tolist()):
        for i, u_, v_ in ((p, q, s_), (q, s_, p), (s_, p, q)):
            if i < n:
                nxt[(i, u_)] = (t, v_)
                first.setdefault(i, u_)
    locs = []
    nbs = []
    off = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        if i not in first:
            return (None, i, None)
        u0 = first[i]
        u_ = u0
        vs = []
        ls = []
        for _ in range(10_000):
            if (i, u_) not in nxt:  # the fan reaches the edge of the ghost layer
                return (None, -1, None)
            t, v_ = nxt[(i, u_)]
            vs.append(cen[t] - xy[i])
            ls.append(v_)
            u_ = v_
            if u_ == u0:
                break
        else:  # pragma: no cover
            raise RuntimeError(f"qhull tessellation: open fan around particle {i}")
        vs_a = np.array(vs)
        ls_a = np.array(ls, dtype=np.int64)
        rho = np.sqrt((vs_a**2).sum(axis=1).max())
        vs_a, ls_a = _merge_close(vs_a, ls_a, RTOL * rho)
        locs.append(vs_a)
        nbs.append(ls_a)
        off[i + 1] = off[i] + len(ls_a)
    return np.concatenate(locs), np.concatenate(nbs), off


def _merge_close(v: np.ndarray, lab: np.ndarray, tol: float):
    """Drop zero-length edges (vertex k merged into k+1 when closer than tol)."""
    v = list(v)
    lab = list(lab)
    changed = True
    while changed and len(v) > 2:
        changed = False
        for k in range(len(v)):
            kn = (k + 1) % len(v)
            if np.hypot(*(v[kn] - v[k])) <= tol:
                del v[k]
                del lab[k]
                changed = True
                break
    return np.array(v), np.array(lab, dtype=np.int64)
