"""Periodic neighbour search in a sheared parallelogram cell.

The candidate list holds every pair (i, j, n) whose centres, with j's image ``x_j + Hr n``,
are closer than ``R_i + R_j + skin`` (m). Each unordered pair-with-image appears once, in
canonical orientation: ``i < j``, or ``i == j`` with ``n`` lexicographically positive.

Binning works in fractional coordinates of the reduced cell ``Hr``: the cell is cut into
``nb1 x nb2`` parallelogram bins whose perpendicular widths are at least the cut-off
``2 R_max + skin``, so the 3 x 3 bin stencil around a particle covers the disk of radius
cut-off around it, at any shear. With fewer than 3 bins along a direction the search falls back
to all pairs and all images within reach (small cells only).

Cell re-mapping ("flip", :func:`voidfabric.cell.reduce_basis`): an integer unimodular matrix M
makes ``H M`` the least skewed basis of the same lattice; positions and physics are unchanged,
only the image labels ``n`` of the pairs change (``n' = M^-1 n``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..cell import cell_widths
from ._kernels import N_PFLT, PFLT_N0, PFLT_N1, PFLT_RSTAR, PINT_I, PINT_J, PINT_SI, PINT_SJ

__all__ = ["build_pairs", "brute_force_pairs", "bin_counts", "bin_index", "spatial_order",
           "renumber_pairs", "transfer_springs", "incidence", "pair_arrays"]


def bin_counts(hr: np.ndarray, rcut: float) -> tuple[int, int]:
    """Number of bins along the two lattice directions of ``hr`` for cut-off ``rcut`` (m)."""
    w1, w2 = cell_widths(hr)
    return int(w1 // rcut), int(w2 // rcut)


@njit(cache=True, nogil=True)
def _canonical(i, j, n0, n1):
    return j > i or (j == i and (n0 > 0 or (n0 == 0 and n1 > 0)))


@njit(cache=True, nogil=True)
def _bin_pairs(x, rad, hr, skin, nb1, nb2, fill, pi, pj, psh):
    n = x.shape[0]
    hinv00 = hr[1, 1]
    hinv01 = -hr[0, 1]
    hinv10 = -hr[1, 0]
    hinv11 = hr[0, 0]
    det = hr[0, 0] * hr[1, 1] - hr[0, 1] * hr[1, 0]
    nbin = nb1 * nb2
    cap = pi.shape[0]  # pairs beyond it are counted, not written
    b = np.empty(n, dtype=np.int64)
    for i in range(n):
        s1 = (hinv00 * x[i, 0] + hinv01 * x[i, 1]) / det
        s2 = (hinv10 * x[i, 0] + hinv11 * x[i, 1]) / det
        c1 = int(math.floor(s1 * nb1))
        c2 = int(math.floor(s2 * nb2))
        c1 = min(max(c1, 0), nb1 - 1)  # positions are wrapped; guard rounding
        c2 = min(max(c2, 0), nb2 - 1)
        b[i] = c1 * nb2 + c2
    start = np.zeros(nbin + 1, dtype=np.int64)
    for i in range(n):
        start[b[i] + 1] += 1
    for q in range(nbin):
        start[q + 1] += start[q]
    pos = start[:-1].copy()
    members = np.empty(n, dtype=np.int64)
    for i in range(n):
        members[pos[b[i]]] = i
        pos[b[i]] += 1
    cnt = 0
    for i in range(n):
        c1 = b[i] // nb2
        c2 = b[i] % nb2
        xi = x[i, 0]
        yi = x[i, 1]
        for d1 in range(-1, 2):
            e1 = c1 + d1
            s0 = 0
            if e1 < 0:
                e1 += nb1
                s0 = -1
            elif e1 >= nb1:
                e1 -= nb1
                s0 = 1
            for d2 in range(-1, 2):
                e2 = c2 + d2
                s1 = 0
                if e2 < 0:
                    e2 += nb2
                    s1 = -1
                elif e2 >= nb2:
                    e2 -= nb2
                    s1 = 1
                q = e1 * nb2 + e2
                ox = hr[0, 0] * s0 + hr[0, 1] * s1 - xi
                oy = hr[1, 0] * s0 + hr[1, 1] * s1 - yi
                for t in range(start[q], start[q + 1]):
                    j = members[t]
                    if not _canonical(i, j, s0, s1):
                        continue
                    lx = x[j, 0] + ox
                    ly = x[j, 1] + oy
                    rc = rad[i] + rad[j] + skin
                    if lx * lx + ly * ly < rc * rc:
                        if fill and cnt < cap:
                            pi[cnt] = i
                            pj[cnt] = j
                            psh[cnt, 0] = s0
                            psh[cnt, 1] = s1
                        cnt += 1
    return cnt


@njit(cache=True, nogil=True)
def _brute_pairs(x, rad, hr, skin, kmax, fill, pi, pj, psh):
    n = x.shape[0]
    cnt = 0
    for i in range(n):
        for j in range(i, n):
            rc = rad[i] + rad[j] + skin
            for s0 in range(-kmax, kmax + 1):
                for s1 in range(-kmax, kmax + 1):
                    if not _canonical(i, j, s0, s1):
                        continue
                    lx = x[j, 0] + hr[0, 0] * s0 + hr[0, 1] * s1 - x[i, 0]
                    ly = x[j, 1] + hr[1, 0] * s0 + hr[1, 1] * s1 - x[i, 1]
                    if lx * lx + ly * ly < rc * rc:
                        if fill:
                            pi[cnt] = i
                            pj[cnt] = j
                            psh[cnt, 0] = s0
                            psh[cnt, 1] = s1
                        cnt += 1
    return cnt


def _empty(p: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (np.empty(p, dtype=np.int32), np.empty(p, dtype=np.int32),
            np.empty((p, 2), dtype=np.int32))


def brute_force_pairs(x: np.ndarray, rad: np.ndarray, hr: np.ndarray, skin: float):
    """Reference search over all pairs and all images in reach (O(N^2)); same output order
    convention as :func:`build_pairs` up to sorting. Returns ``(pi, pj, psh)``."""
    x = np.ascontiguousarray(x, dtype=float)
    rad = np.ascontiguousarray(rad, dtype=float)
    hr = np.ascontiguousarray(hr, dtype=float)
    rcut = 2.0 * float(rad.max()) + skin
    area = abs(float(np.linalg.det(hr)))
    wmin = min(area / float(np.hypot(*hr[:, 0])), area / float(np.hypot(*hr[:, 1])))
    # fractional coordinates in [0,1): |s_k| of any point within rcut is < rcut / w_k + 1
    kmax = int(math.ceil(rcut / wmin)) + 1
    a, b, c = _empty(0)
    p = _brute_pairs(x, rad, hr, skin, kmax, False, a, b, c)
    a, b, c = _empty(p)
    _brute_pairs(x, rad, hr, skin, kmax, True, a, b, c)
    return a, b, c


def build_pairs(x: np.ndarray, rad: np.ndarray, hr: np.ndarray, skin: float,
                expected: int | None = None):
    """All candidate pairs within ``R_i + R_j + skin`` (m); positions must be wrapped into
    ``hr``. Pairs come sorted by their first particle. Returns ``(pi, pj, psh)`` (int32).

    ``expected``: a guess of the number of pairs (the last list's, say). With room for it
    and a margin the search runs once, filling as it counts (a short guess still counts
    them all, and one more pass fills an exact list); without, it counts first, then fills.
    The pairs are the same either way."""
    rcut = 2.0 * float(rad.max()) + skin
    nb1, nb2 = bin_counts(hr, rcut)
    if nb1 < 3 or nb2 < 3:
        pi, pj, psh = brute_force_pairs(x, rad, hr, skin)
        order = np.argsort(pi, kind="stable")
        return pi[order], pj[order], psh[order]
    if expected is not None:
        a, b, c = _empty(int(1.25 * expected) + 64)
        p = _bin_pairs(x, rad, hr, skin, nb1, nb2, True, a, b, c)
        if p <= a.shape[0]:
            return a[:p], b[:p], c[:p]
    else:
        a, b, c = _empty(0)
        p = _bin_pairs(x, rad, hr, skin, nb1, nb2, False, a, b, c)
    # p is the count now (a short guess counted past its room): fill once more, exactly
    a, b, c = _empty(p)
    _bin_pairs(x, rad, hr, skin, nb1, nb2, True, a, b, c)
    return a, b, c


def bin_index(x: np.ndarray, hr: np.ndarray, rcut: float) -> np.ndarray:
    """Bin number of each (wrapped) particle, for spatial sorting; a serpentine order keeps
    consecutive bins adjacent."""
    nb1, nb2 = bin_counts(hr, rcut)
    return _serpentine_keys(np.linalg.solve(hr, x.T).T, max(nb1, 1), max(nb2, 1))


def spatial_order(x: np.ndarray, hr: np.ndarray, rcut: float) -> np.ndarray:
    """The permutation that sorts the (wrapped) particles by :func:`bin_index`, stably (ties
    keep their order): ``np.argsort(bin_index(x, hr, rcut), kind="stable")``, by counting."""
    keys = bin_index(x, hr, rcut)
    return _counting_order(keys, int(keys.max()) + 1 if keys.size else 0)


@njit(cache=True, nogil=True)
def _serpentine_keys(s, nb1, nb2):
    n = s.shape[0]
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        c1 = min(max(np.int64(math.floor(s[i, 0] * nb1)), 0), nb1 - 1)
        c2 = min(max(np.int64(math.floor(s[i, 1] * nb2)), 0), nb2 - 1)
        if c2 % 2 == 1:
            c1 = nb1 - 1 - c1
        out[i] = c2 * nb1 + c1
    return out


@njit(cache=True, nogil=True)
def _counting_order(keys, nkeys):
    start = np.zeros(nkeys + 1, dtype=np.int64)
    for i in range(keys.shape[0]):
        start[keys[i] + 1] += 1
    for q in range(nkeys):
        start[q + 1] += start[q]
    perm = np.empty(keys.shape[0], dtype=np.int64)
    for i in range(keys.shape[0]):
        perm[start[keys[i]]] = i
        start[keys[i]] += 1
    return perm


@njit(cache=True, nogil=True)
def renumber_pairs(perm, pi, pj, sh, images):
    """Old pairs in a new particle numbering, in canonical orientation.

    ``perm[k]`` is the old index of new particle k; ``images`` (n, 2) the cell vectors the
    wrap removed from each old particle (so a pair's image label changes by
    ``images[j] - images[i]``). Returns ``(i, j, shift)`` (int64), pair by pair.
    """
    n = perm.shape[0]
    inv = np.empty(n, dtype=np.int64)
    for k in range(n):
        inv[perm[k]] = k
    p = pi.shape[0]
    oi = np.empty(p, dtype=np.int64)
    oj = np.empty(p, dtype=np.int64)
    osh = np.empty((p, 2), dtype=np.int64)
    for k in range(p):
        a = pi[k]
        b = pj[k]
        s0 = sh[k, 0] + images[b, 0] - images[a, 0]
        s1 = sh[k, 1] + images[b, 1] - images[a, 1]
        i = inv[a]
        j = inv[b]
        if j < i or (j == i and (s0 < 0 or (s0 == 0 and s1 < 0))):
            i, j, s0, s1 = j, i, -s0, -s1
        oi[k] = i
        oj[k] = j
        osh[k, 0] = s0
        osh[k, 1] = s1
    return oi, oj, osh


@njit(cache=True, nogil=True)
def transfer_springs(n, old_i, old_j, old_sh, old_ft, new_i, new_j, new_sh, new_ft):
    """Copy the springs ``old_ft`` of old pairs onto the matching new pairs.

    Old pairs must already be expressed in the new particle numbering, new image convention and
    canonical orientation. New pairs must be sorted by ``new_i``. Returns the number of nonzero
    old springs that found no partner (must be 0: a lost contact).
    """
    ptr = np.zeros(n + 1, dtype=np.int64)
    for k in range(old_i.shape[0]):
        if old_ft[k] != 0.0:
            ptr[old_i[k] + 1] += 1
    for q in range(n):
        ptr[q + 1] += ptr[q]
    fill = ptr[:-1].copy()
    idx = np.empty(ptr[n], dtype=np.int64)
    for k in range(old_i.shape[0]):
        if old_ft[k] != 0.0:
            idx[fill[old_i[k]]] = k
            fill[old_i[k]] += 1
    used = np.zeros(ptr[n], dtype=np.bool_)
    for k in range(new_i.shape[0]):
        new_ft[k] = 0.0
        i = new_i[k]
        for q in range(ptr[i], ptr[i + 1]):
            o = idx[q]
            if (old_j[o] == new_j[k] and old_sh[o, 0] == new_sh[k, 0]
                    and old_sh[o, 1] == new_sh[k, 1]):
                new_ft[k] = old_ft[o]
                used[q] = True
                break
    lost = 0
    for q in range(ptr[n]):
        if not used[q]:
            lost += 1
    return lost


@njit(cache=True, nogil=True)
def incidence(n, pi, pj):
    """Slots of each pair in its two particles' contiguous force lists.

    Particle p's list ``[ptr[p], ptr[p+1])`` holds the pairs touching p in increasing pair
    order (a pair with ``i == j``, a particle and its own image, contributes twice: first as i,
    then as j). This fixed order is the order in which the net force of p is summed; it is also
    the order in which a serial pass over the pairs meets p, so a serial engine can sum the
    forces as it computes them and get the same bits as the gather of these lists.
    Returns ``(ptr (n+1,) int64, slot (P, 2) int32)`` with ``slot[k] = (slot in i's list,
    slot in j's list)``.
    """
    npair = pi.shape[0]
    cnt = np.zeros(n, dtype=np.int64)
    for k in range(npair):
        cnt[pi[k]] += 1
        cnt[pj[k]] += 1
    ptr = np.zeros(n + 1, dtype=np.int64)
    for q in range(n):
        ptr[q + 1] = ptr[q] + cnt[q]
    fill = ptr[:-1].copy()
    slot = np.empty((npair, 2), dtype=np.int32)
    for k in range(npair):
        slot[k, 0] = fill[pi[k]]
        fill[pi[k]] += 1
        slot[k, 1] = fill[pj[k]]
        fill[pj[k]] += 1
    return ptr, slot


@njit(cache=True, nogil=True)
def pair_arrays(n, rad, pi, pj, psh):
    """The engine's per-pair arrays of a pair list (sorted by ``pi``; see
    :mod:`voidfabric.dem._kernels`) in one pass.

    Returns ``(pairs, slot_ptr, slot, pint, pflt)``: ``pairs`` (P, 4) int32 ``(i, j, n0,
    n1)``; the incidence of :func:`incidence`; ``pint`` (P, 4) uint32 ``(i, j, si, sj)``;
    ``pflt`` (P, N_PFLT) float ``(n0, n1, R*, 0)`` with ``R* = R_i R_j / (R_i + R_j)`` (m).
    """
    p = pi.shape[0]
    pairs = np.empty((p, 4), dtype=np.int32)
    for k in range(p):
        pairs[k, 0] = pi[k]
        pairs[k, 1] = pj[k]
        pairs[k, 2] = psh[k, 0]
        pairs[k, 3] = psh[k, 1]
    slot_ptr, slot = incidence(n, pairs[:, 0], pairs[:, 1])
    pint = np.empty((p, 4), dtype=np.uint32)
    pflt = np.zeros((p, N_PFLT))
    for k in range(p):
        i = pairs[k, 0]
        j = pairs[k, 1]
        pint[k, PINT_I] = i
        pint[k, PINT_J] = j
        pint[k, PINT_SI] = slot[k, 0]
        pint[k, PINT_SJ] = slot[k, 1]
        pflt[k, PFLT_N0] = pairs[k, 2]
        pflt[k, PFLT_N1] = pairs[k, 3]
        ri = rad[i]
        rj = rad[j]
        pflt[k, PFLT_RSTAR] = ri * rj / (ri + rj)
    return pairs, slot_ptr, slot, pint, pflt
