"""Numba kernels of the fast route: per-particle clipping of power half-planes, and the exact
closed-form descriptors of the resulting polygons.

All lengths are in the units of the inputs (m in the package). No Python objects are touched
in the loops; outputs go into preallocated flat arrays (vertices with offsets).

Power half-plane. For particle i at P_i (radius R_i) and an image Q of particle j (radius R_j),
with d = Q - P_i and y = x - P_i, the condition |x-P_i|^2 - R_i^2 <= |x-Q|^2 - R_j^2 reads

    y . d <= c,   c = (|d|^2 + R_i^2 - R_j^2) / 2,

a half-plane whose boundary lies at signed distance p = c / |d| from P_i.

Certified stopping radius. With R_max the largest radius, every candidate at distance |d| >= D
has p >= f(D) = (D^2 + R_i^2 - R_max^2) / (2 D), and f increases with D because
R_i^2 - R_max^2 <= 0. A half-plane can only cut the current polygon if p < rho, rho the largest
vertex distance from P_i. Candidates are gathered by Chebyshev rings of cell-list bins (ring K
done means every other image lies farther than K w_min, w_min the smaller bin width) and clipped
nearest first; the loop stops as soon as f(min(next candidate distance, K w_min)) >= rho, i.e.
for D >= rho + sqrt(rho^2 + R_max^2 - R_i^2).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange

from .._jit import copy_function as _copy_function

# error codes written into err[0]
OK = 0
ERR_CENTRE_OUTSIDE = 1  # err[1] = i, err[2] = j
ERR_CAND_BUFFER = 2  # candidate buffer too small
ERR_POLY_BUFFER = 3  # polygon work buffer too small
ERR_OPEN_CELL = 4  # polygon still has an edge of the starting box (should not happen)
ERR_RINGS = 5  # too many rings without certification (should not happen)


class TessParticles(NamedTuple):
    """The particles, sorted in bin order, as the clipping kernel reads them."""

    pos: np.ndarray
    """(N, 2) float: positions wrapped into the reduced cell ``hr`` (m)."""
    radii: np.ndarray
    """(N,) float: radii (m)."""
    kshift: np.ndarray
    """(N, 2) int64: ``k_i`` with ``pos_i = x_i - hr k_i``, x_i the position in the user's cell."""
    pbin: np.ndarray
    """(N, 2) int64: each particle's bin (column, row)."""


class BinGrid(NamedTuple):
    """The reduced cell and its cell-list bins."""

    hr: np.ndarray
    """(2, 2) float: the reduced cell (m), columns the cell vectors."""
    umat: np.ndarray
    """(2, 2) int64: ``hr = H umat``, H the user's cell."""
    nbx: int
    """Bins along the first cell vector."""
    nby: int
    """Bins along the second."""
    stx: int
    """Ring step along the first vector (bins), >= 1."""
    sty: int
    """Ring step along the second."""
    bin_start: np.ndarray
    """(nbx nby + 1,) int64: bin b holds ``bin_items[bin_start[b] .. bin_start[b + 1]]``."""
    bin_items: np.ndarray
    """(N,) int64: particle indices, bin by bin."""


class TessLimits(NamedTuple):
    """Scalars that bound the search and the buffers."""

    rmax: float
    """Largest radius (m)."""
    wmin: float
    """Smallest ring width (m): ring K done, every other image lies farther than K wmin."""
    box: float
    """Half size of the starting box (m)."""
    rtol: float
    """Relative tolerance of a cut (vertices within rtol rho dist of a line are on it)."""
    first_rings: int
    """Rings gathered in the first batch."""
    max_rings: int
    """Rings after which the stopping test must have passed (a bug check)."""
    cand_cap: int
    """Candidate buffer size."""
    poly_cap: int
    """Polygon work buffer size."""


class CellBuffers(NamedTuple):
    """The outputs: vertices of every cell in buffer slots, with per-particle offsets."""

    out_xy: np.ndarray
    """(S, 2) float: vertices relative to the particle centre, CCW (m)."""
    out_nb: np.ndarray
    """(S,) int64: the particle across edge k -> k+1."""
    out_sh: np.ndarray
    """(S, 2) int64: that neighbour's image shift in the user's cell basis."""
    vstart: np.ndarray
    """(N,) int64: slot of particle i's first vertex."""
    vcount: np.ndarray
    """(N,) int64: particle i's vertex count."""
    areas: np.ndarray
    """(N,) float: cell areas (m^2, shoelace)."""


class ChunkPlan(NamedTuple):
    """Chunks of consecutive particles, each with its own buffer slots and results."""

    starts: np.ndarray
    """(C + 1,) int64: chunk c is particles ``starts[c] <= i < starts[c + 1]``."""
    bases: np.ndarray
    """(C,) int64: chunk c writes slots ``bases[c] .. bases[c] + caps[c] - 1``."""
    caps: np.ndarray
    """(C,) int64."""
    err: np.ndarray
    """(C, 3) int64: each chunk's error code and the particles it names."""
    totals: np.ndarray
    """(C,) int64: each chunk's vertex count."""


@njit(cache=True, error_model="numpy")
def _clip(n, vx, vy, lab, a, sv, eps, line):
    """Clip polygon ``a`` of the double buffers (n vertices, CCW, edge k = vertex k -> k+1
    labelled lab[a, k]: the index of the line it lies on, -1 for the starting box) by the
    half-plane y.d <= c of line ``line``, given
    sv[k] = v_k.d - c; write the result into buffer 1 - a and return its vertex count (-1:
    buffer full). Vertices within eps of the line count as on it, so no duplicate vertices are
    created."""
    b = 1 - a
    m = 0
    cap = vx.shape[1]
    for k in range(n):
        kn = k + 1
        if kn == n:
            kn = 0
        xa = vx[a, k]
        ya = vy[a, k]
        xb = vx[a, kn]
        yb = vy[a, kn]
        sa = sv[k]
        sb = sv[kn]
        a_in = sa <= eps
        b_in = sb <= eps
        if a_in:
            if m + 2 > cap:
                return -1
            vx[b, m] = xa
            vy[b, m] = ya
            if b_in:
                lab[b, m] = lab[a, k]
                m += 1
            elif sa >= -eps:
                # A on the line, B out: the boundary leaves A along the new line
                lab[b, m] = line
                m += 1
            else:
                lab[b, m] = lab[a, k]
                m += 1
                t = sa / (sa - sb)
                vx[b, m] = xa + t * (xb - xa)
                vy[b, m] = ya + t * (yb - ya)
                lab[b, m] = line
                m += 1
        elif b_in and sb < -eps:
            # A out, B strictly in: re-enter at the intersection, then the old edge
            if m + 1 > cap:
                return -1
            t = sa / (sa - sb)
            vx[b, m] = xa + t * (xb - xa)
            vy[b, m] = ya + t * (yb - ya)
            lab[b, m] = lab[a, k]
            m += 1
    return m


@njit(cache=True, error_model="numpy")
def _merge(n, vx, vy, lab, a, tol):
    """Drop zero-length edges of polygon ``a`` in place: vertex k is merged into k+1 (its
    entry, the edge k -> k+1, removed) when |v_k - v_k+1| <= tol."""
    changed = True
    while changed and n > 2:
        changed = False
        for k in range(n):
            kn = k + 1
            if kn == n:
                kn = 0
            ex = vx[a, kn] - vx[a, k]
            ey = vy[a, kn] - vy[a, k]
            if ex * ex + ey * ey <= tol * tol:
                for q in range(k, n - 1):
                    vx[a, q] = vx[a, q + 1]
                    vy[a, q] = vy[a, q + 1]
                    lab[a, q] = lab[a, q + 1]
                n -= 1
                changed = True
                break
    return n


@njit(cache=True, error_model="numpy")
def _bound(dist, ri2, rmax2):
    """Lower bound of the power-bisector distance p over candidates at distance >= dist."""
    if dist <= 0.0:
        return -np.inf
    return (dist * dist + ri2 - rmax2) / (2.0 * dist)


@njit(cache=True, error_model="numpy")
def _wrap(g, nb):
    """(g mod nb, g floor-div nb), without an integer division in the common cases."""
    if g >= 0:
        if g < nb:
            return g, 0
        if g < 2 * nb:
            return g - nb, 1
    elif g >= -nb:
        return g + nb, -1
    w = g // nb
    return g - w * nb, w


@njit(cache=True, error_model="numpy")
def _gather_ring(r, grid, pos, i, bx, by, cd2, cj, cw0, cw1, m):
    """Append the images in ring r of bins around (bx, by) of ``grid`` (:class:`BinGrid`):
    the bins with |ox| <= r stx and |oy| <= r sty that are not in ring r - 1 (stx, sty >= 1
    make the rings about square in space when the bins are not), each with its periodic image
    shift, to the candidates (squared distance cd2 (m^2), particle cj, image shift cw0, cw1)
    from position m on. Returns the new count, or -1 when the buffer is full."""
    hr, _, nbx, nby, stx, sty, bin_start, bin_items = grid
    cap = cd2.shape[0]
    ax = r * stx
    ay = r * sty
    inx = (r - 1) * stx  # inner rectangle, already gathered (none for r = 0)
    iny = (r - 1) * sty
    px = pos[i, 0]
    py = pos[i, 1]
    for oy in range(-ay, ay + 1):
        inner_row = r > 0 and -iny <= oy <= iny
        iy, wy = _wrap(by + oy, nby)
        ox = -ax
        while ox <= ax:
            if inner_row and ox == -inx:
                ox = inx + 1  # skip the inner rectangle
                continue
            ix, wx = _wrap(bx + ox, nbx)
            ox += 1
            sx = wx * hr[0, 0] + wy * hr[0, 1] - px
            sy = wx * hr[1, 0] + wy * hr[1, 1] - py
            b = iy * nbx + ix
            for q in range(bin_start[b], bin_start[b + 1]):
                j = bin_items[q]
                if j == i and wx == 0 and wy == 0:
                    continue
                if m >= cap:
                    return -1
                ddx = pos[j, 0] + sx
                ddy = pos[j, 1] + sy
                cd2[m] = ddx * ddx + ddy * ddy
                cj[m] = j
                cw0[m] = wx
                cw1[m] = wy
                m += 1
    return m


@njit(cache=True, error_model="numpy")
def _gather_block(rr, grid, pos, i, bx, by, cd2, cj, cw0, cw1):
    """The images in rings 0 .. rr around bin (bx, by) of ``grid`` (:class:`BinGrid`), i.e. the
    bins with |ox| <= rr stx and |oy| <= rr sty, as the candidates of :func:`_gather_ring` from
    position 0 on; returns their count, or -1 when the buffer is full. The bins of a row are
    consecutive in ``bin_items``, so the part of a row that does not cross the cell's edge is
    one range there: gathered row by row, a range per image of the row, not bin by bin. The
    set is that of rings 0 .. rr, in another order, which matters only to candidates at
    exactly the same distance (the nearest-first selection takes the first of them). The
    inner loop repeats :func:`_gather_ring`'s on purpose: as one shared function (not
    inlined here) it made the tessellation slower."""
    hr, _, nbx, nby, stx, sty, bin_start, bin_items = grid
    cap = cd2.shape[0]
    ax = rr * stx
    ay = rr * sty
    px = pos[i, 0]
    py = pos[i, 1]
    m = 0
    for oy in range(-ay, ay + 1):
        iy, wy = _wrap(by + oy, nby)
        row = iy * nbx
        g = bx - ax
        g1 = bx + ax
        while g <= g1:
            ix, wx = _wrap(g, nbx)
            last = ix + (g1 - g)  # the row's last bin, if this image holds it
            if last > nbx - 1:
                last = nbx - 1
            g += last - ix + 1
            sx = wx * hr[0, 0] + wy * hr[0, 1] - px
            sy = wx * hr[1, 0] + wy * hr[1, 1] - py
            q0 = bin_start[row + ix]
            q1 = bin_start[row + last + 1]
            if m + (q1 - q0) > cap:
                return -1
            for q in range(q0, q1):
                j = bin_items[q]
                if j == i and wx == 0 and wy == 0:
                    continue
                ddx = pos[j, 0] + sx
                ddy = pos[j, 1] + sy
                cd2[m] = ddx * ddx + ddy * ddy
                cj[m] = j
                cw0[m] = wx
                cw1[m] = wy
                m += 1
    return m


@njit(cache=True, error_model="numpy")
def _tess_range(i0, i1, base, cap, particles, grid, limits, out, err):
    """Power cells of particles i0 <= i < i1 (see the module docstring) from the records
    :class:`TessParticles`, :class:`BinGrid` and :class:`TessLimits`; one call's state never
    carries from one particle to the next, so any split of the particles gives the same
    polygons, bit for bit.

    Outputs, for this range, into ``out`` (:class:`CellBuffers`) in the buffer slots
    base .. base + cap - 1. Returns the range's vertex count (may exceed cap: then nothing
    past cap was written and the caller retries with a larger buffer). err[0] != 0 flags a
    failure, err[1] (and err[2]) name the particles.
    """
    pos, radii, kshift, pbin = particles
    hr = grid.hr
    umat = grid.umat
    rmax, wmin, box, rtol, first_rings, max_rings, cand_cap, poly_cap = limits
    out_xy, out_nb, out_sh, vstart, vcount, areas = out
    rmax2 = rmax * rmax
    vx = np.empty((2, poly_cap))
    vy = np.empty((2, poly_cap))
    lab = np.empty((2, poly_cap), dtype=np.int64)
    # the lines that cut the current cell: the particle across each and its image shift
    line_j = np.empty(cand_cap, dtype=np.int64)
    line_s0 = np.empty(cand_cap, dtype=np.int64)
    line_s1 = np.empty(cand_cap, dtype=np.int64)
    sv = np.empty(poly_cap)
    cd2 = np.empty(cand_cap)
    cj = np.empty(cand_cap, dtype=np.int64)
    cw0 = np.empty(cand_cap, dtype=np.int64)
    cw1 = np.empty(cand_cap, dtype=np.int64)
    total = 0
    for i in range(i0, i1):
        vstart[i] = base + total
        ri2 = radii[i] * radii[i]
        bx = pbin[i, 0]
        by = pbin[i, 1]
        # starting box (half size box), CCW, labels -1
        cur = 0
        vx[0, 0] = -box
        vy[0, 0] = -box
        vx[0, 1] = box
        vy[0, 1] = -box
        vx[0, 2] = box
        vy[0, 2] = box
        vx[0, 3] = -box
        vy[0, 3] = box
        for k in range(4):
            lab[0, k] = -1
        nv = 4
        nl = 0
        rho = box * np.sqrt(2.0)
        done = False
        r_lo = 0
        r_hi = first_rings
        while not done:
            if r_lo > max_rings:
                err[0] = ERR_RINGS
                err[1] = i
                return total
            if r_lo == 0:
                m = _gather_block(r_hi, grid, pos, i, bx, by, cd2, cj, cw0, cw1)
            else:
                m = 0
                for r in range(r_lo, r_hi + 1):
                    m = _gather_ring(r, grid, pos, i, bx, by, cd2, cj, cw0, cw1, m)
                    if m < 0:
                        break
            if m < 0:
                err[0] = ERR_CAND_BUFFER
                err[1] = i
                return total
            dk = r_hi * wmin  # every image not gathered yet lies farther than this
            # nearest first: selection of the nearest remaining candidate (most cells stop
            # after ~7 of ~25, so this beats a full sort)
            for a in range(m):
                q = a
                dq = cd2[a]
                for b in range(a + 1, m):
                    if cd2[b] < dq:
                        dq = cd2[b]
                        q = b
                if q != a:
                    cd2[q] = cd2[a]
                    cd2[a] = dq
                    tj = cj[q]
                    cj[q] = cj[a]
                    cj[a] = tj
                    tj = cw0[q]
                    cw0[q] = cw0[a]
                    cw0[a] = tj
                    tj = cw1[q]
                    cw1[q] = cw1[a]
                    cw1[a] = tj
                q = a
                d2 = dq
                dist = np.sqrt(d2)
                dlow = dist if dist < dk else dk
                if _bound(dlow, ri2, rmax2) >= rho * (1.0 + 1e-12):
                    done = True
                    break
                j = cj[q]
                c2 = d2 + ri2 - radii[j] * radii[j]
                if c2 < 0.0:
                    err[0] = ERR_CENTRE_OUTSIDE
                    err[1] = i
                    err[2] = j
                    return total
                c = 0.5 * c2
                wx = cw0[q]
                wy = cw1[q]
                ddx = pos[j, 0] + wx * hr[0, 0] + wy * hr[0, 1] - pos[i, 0]
                ddy = pos[j, 1] + wx * hr[1, 0] + wy * hr[1, 1] - pos[i, 1]
                eps = rtol * rho * dist
                # quick test: does the line cut the polygon at all?
                smax = -np.inf
                for k in range(nv):
                    sk = vx[cur, k] * ddx + vy[cur, k] * ddy - c
                    sv[k] = sk
                    if sk > smax:
                        smax = sk
                if smax <= eps:
                    continue
                # image shift in the reduced basis relative to the reduced-wrapped positions,
                # then in the user's basis relative to the user-wrapped positions
                s0 = wx - kshift[j, 0] + kshift[i, 0]
                s1 = wy - kshift[j, 1] + kshift[i, 1]
                if nl >= cand_cap:
                    err[0] = ERR_CAND_BUFFER
                    err[1] = i
                    return total
                line_j[nl] = j
                line_s0[nl] = umat[0, 0] * s0 + umat[0, 1] * s1
                line_s1[nl] = umat[1, 0] * s0 + umat[1, 1] * s1
                nv = _clip(nv, vx, vy, lab, cur, sv, eps, nl)
                nl += 1
                if nv < 0:
                    err[0] = ERR_POLY_BUFFER
                    err[1] = i
                    return total
                cur = 1 - cur
                if nv < 3:
                    err[0] = ERR_CENTRE_OUTSIDE
                    err[1] = i
                    err[2] = j
                    return total
                rho = 0.0
                for k in range(nv):
                    rr = vx[cur, k] * vx[cur, k] + vy[cur, k] * vy[cur, k]
                    if rr > rho:
                        rho = rr
                rho = np.sqrt(rho)
            if not done:
                if _bound(dk, ri2, rmax2) >= rho * (1.0 + 1e-12):
                    done = True
                else:
                    r_lo = r_hi + 1
                    r_hi = r_lo
        nv = _merge(nv, vx, vy, lab, cur, rtol * rho)
        for k in range(nv):
            if lab[cur, k] < 0:
                err[0] = ERR_OPEN_CELL
                err[1] = i
                return total
        ar = 0.0
        for k in range(nv):
            kn = k + 1
            if kn == nv:
                kn = 0
            ar += vx[cur, k] * vy[cur, kn] - vy[cur, k] * vx[cur, kn]
        areas[i] = 0.5 * ar
        vcount[i] = nv
        if total + nv <= cap:
            o = base + total
            for k in range(nv):
                out_xy[o + k, 0] = vx[cur, k]
                out_xy[o + k, 1] = vy[cur, k]
                ln = lab[cur, k]
                out_nb[o + k] = line_j[ln]
                out_sh[o + k, 0] = line_s0[ln]
                out_sh[o + k, 1] = line_s1[ln]
        total += nv
    return total




def _tessellate_chunks(plan, particles, grid, limits, out):
    """:func:`_tess_range` over the chunks of ``plan`` (:class:`ChunkPlan`), chunk c writing
    its own slots of ``out``, its vertex count into ``plan.totals[c]`` and its error into
    ``plan.err[c]`` (parallel over the chunks in the ``parallel=True`` variant)."""
    starts = plan.starts
    bases = plan.bases
    caps = plan.caps
    err = plan.err
    totals = plan.totals
    for c in prange(starts.shape[0] - 1):
        totals[c] = _tess_range(starts[c], starts[c + 1], bases[c], caps[c], particles, grid,
                                limits, out, err[c])


# two variants of one source: several threads (chunks in prange), and one thread (no
# threading layer at all); the same polygons either way
tessellate_chunks = njit(cache=True, parallel=True, error_model="numpy")(_tessellate_chunks)
tessellate_chunks_serial = njit(cache=True, error_model="numpy")(
    _copy_function(_tessellate_chunks, "_tessellate_chunks_serial"))


@njit(cache=True, error_model="numpy")
def bin_kernel(s, nbx, nby, pbin, bin_start, items):
    """Counting sort of the particles into nbx x nby bins of the fractional coordinates s
    (N,2) in [0, 1): pbin (N,2) the bin of each particle, bin_start (nbx nby + 1,) and items
    (N,) the particles bin by bin (stable)."""
    n = s.shape[0]
    nb = nbx * nby
    for b in range(nb + 1):
        bin_start[b] = 0
    for i in range(n):
        ix = min(int(s[i, 0] * nbx), nbx - 1)
        iy = min(int(s[i, 1] * nby), nby - 1)
        pbin[i, 0] = ix
        pbin[i, 1] = iy
        bin_start[iy * nbx + ix + 1] += 1
    for b in range(nb):
        bin_start[b + 1] += bin_start[b]
    fill = bin_start[:nb].copy()
    for i in range(n):
        b = pbin[i, 1] * nbx + pbin[i, 0]
        items[fill[b]] = i
        fill[b] += 1


@njit(cache=True, error_model="numpy")
def gather_kernel(srt, pos, r, kshift, pbin, pos_s, r_s, k_s, b_s):
    """The particles' arrays in the order ``srt`` (copies: x_s[k] = x[srt[k]])."""
    for k in range(srt.shape[0]):
        i = srt[k]
        pos_s[k, 0] = pos[i, 0]
        pos_s[k, 1] = pos[i, 1]
        r_s[k] = r[i]
        k_s[k, 0] = kshift[i, 0]
        k_s[k, 1] = kshift[i, 1]
        b_s[k, 0] = pbin[i, 0]
        b_s[k, 1] = pbin[i, 1]


def _unsort(srt, vstart, vcount, xy, nb, sh, areas, r_off, r_xy, r_nb, r_sh, r_areas):
    """Permute polygons computed in the order ``srt`` (slot k holds particle srt[k], its
    neighbours numbered by slot; its vertices are xy[vstart[k]:vstart[k] + vcount[k]]) back
    to input order, contiguous, renumbering the neighbours. The copy is split over the
    particles in the ``parallel=True`` variant (each writes its own output range)."""
    n = srt.shape[0]
    r_off[0] = 0
    for k in range(n):  # sequential reads; the writes scatter (cheaper than scattered reads)
        r_off[srt[k] + 1] = vcount[k]
        r_areas[srt[k]] = areas[k]
    for i in range(n):
        r_off[i + 1] += r_off[i]
    for k in prange(n):
        i = srt[k]
        o = r_off[i]
        for q in range(vstart[k], vstart[k] + vcount[k]):
            r_xy[o, 0] = xy[q, 0]
            r_xy[o, 1] = xy[q, 1]
            r_nb[o] = srt[nb[q]]
            r_sh[o, 0] = sh[q, 0]
            r_sh[o, 1] = sh[q, 1]
            o += 1


unsort_kernel = njit(cache=True, error_model="numpy")(_copy_function(_unsort, "_unsort_serial"))
unsort_kernel_parallel = njit(cache=True, parallel=True, error_model="numpy")(_unsort)


def _descriptors(loc, offsets, area, s0, s2re, s2im, pmin):
    """Exact S0, S2 and the cell area of every polygon (vertices ``loc`` relative to the particle
    centre, CCW; flat with ``offsets``).

    An edge from V1 to V2 at distance p from the centre, with outward normal n = (cos phi,
    sin phi), length L and subtended angle dth = u2 - u1, contributes to
    S2 = closed-integral of R_c^2 e^{2 i theta} d theta:
        p^2 e^{2 i phi} [2u - tan u - 2i ln cos u]_{u1}^{u2}
      = e^{2 i phi} (2 p^2 dth - p L + 2i p^2 ln(|V2| / |V1|)),
    using tan u = t / p (t the coordinate along the edge) and cos u = p / |V|; and p L to S0
    (= 2 A_cell). pmin receives the smallest edge distance p of each polygon.
    Units: area (length^2), S0 and S2 (length^2).
    """
    n = offsets.shape[0] - 1
    for i in prange(n):
        o0 = offsets[i]
        o1 = offsets[i + 1]
        sr = 0.0
        si = 0.0
        a0 = 0.0
        pm = np.inf
        x1 = loc[o0, 0]
        y1 = loc[o0, 1]
        q1 = x1 * x1 + y1 * y1
        for k in range(o0, o1):
            kn = k + 1
            if kn == o1:
                kn = o0
            x2 = loc[kn, 0]
            y2 = loc[kn, 1]
            q2 = x2 * x2 + y2 * y2
            ex = x2 - x1
            ey = y2 - y1
            el = np.sqrt(ex * ex + ey * ey)
            nx = ey / el
            ny = -ex / el
            p = x1 * nx + y1 * ny
            if p < pm:
                pm = p
            dth = np.arctan2(x1 * y2 - y1 * x2, x1 * x2 + y1 * y2)
            pp = p * p
            re = 2.0 * pp * dth - p * el
            im = pp * np.log(q2 / q1)  # 2 p^2 ln(|V2| / |V1|)
            c2 = nx * nx - ny * ny
            sn2 = 2.0 * nx * ny
            sr += c2 * re - sn2 * im
            si += c2 * im + sn2 * re
            a0 += 0.5 * p * el
            x1 = x2
            y1 = y2
            q1 = q2
        area[i] = a0
        s0[i] = 2.0 * a0
        s2re[i] = sr
        s2im[i] = si
        pmin[i] = pm


# each cell's values in its own loop iteration, the same operations in the same order: the
# serial and the parallel variant give the same bits
descriptors_kernel = njit(cache=True, error_model="numpy")(
    _copy_function(_descriptors, "_descriptors_serial"))
descriptors_kernel_parallel = njit(cache=True, parallel=True, error_model="numpy")(_descriptors)
