"""Small generators of test packings (SI units: radii 0.15-0.45 mm) and comparison helpers."""

from __future__ import annotations

import numpy as np

RMIN = 0.15e-3
RMAX = 0.45e-3


def sheared_cell(side: float, gamma: float) -> np.ndarray:
    """Cell matrix of a square of side ``side`` (m) sheared by gamma = H_xy / H_yy."""
    return np.array([[side, gamma * side], [0.0, side]])


def min_image(d: np.ndarray, cell: np.ndarray) -> np.ndarray:
    """Shortest periodic image of displacement vectors d (..., 2), brute force over +-3 cells
    of the reduced basis (enough for the cells used here)."""
    from voidfabric.cell import reduce_basis

    hr, _ = reduce_basis(cell)
    s = np.linalg.solve(hr, d.reshape(-1, 2).T).T
    s -= np.rint(s)
    base = s @ hr.T
    best = base.copy()
    bestd = (base**2).sum(axis=1)
    for a in range(-2, 3):
        for b in range(-2, 3):
            v = base + hr @ np.array([a, b])
            dd = (v**2).sum(axis=1)
            m = dd < bestd
            best[m] = v[m]
            bestd[m] = dd[m]
    return best.reshape(d.shape)


def rsa_packing(rng: np.random.Generator, n: int, cell: np.ndarray,
                overlap: float = 0.0, tries: int = 20000):
    """Random sequential addition of n disks with radii uniform in [RMIN, RMAX] (m) into the
    periodic ``cell``; pairs may overlap by up to ``overlap`` times the smaller radius.
    The radii are scaled down if the cell is too small to hold them. Returns (positions, radii).
    """
    area = abs(np.linalg.det(cell))
    radii = np.sort(rng.uniform(RMIN, RMAX, n))[::-1]
    phi = np.pi * (radii**2).sum() / area
    if phi > 0.5:
        radii *= np.sqrt(0.5 / phi)
    pos = np.empty((0, 2))
    placed = []
    for r in radii:
        for _ in range(tries):
            p = cell @ rng.random(2)
            if pos.shape[0] == 0:
                break
            d = np.sqrt((min_image(pos - p, cell) ** 2).sum(axis=1))
            rr = np.array(placed)
            if np.all(d >= rr + r - overlap * np.minimum(rr, r)):
                break
        else:
            raise RuntimeError("RSA packing: could not place a disk")
        pos = np.vstack([pos, p])
        placed.append(r)
    perm = rng.permutation(n)
    return pos[perm], np.array(placed)[perm]


def square_lattice(m: int, a: float):
    """m x m square lattice of spacing a (m): positions, cell."""
    g = (np.arange(m) + 0.25) * a
    pos = np.array([[x, y] for x in g for y in g])
    return pos, np.eye(2) * (m * a)


def rect_lattice(mx: int, my: int, a: float, b: float):
    """mx x my rectangular lattice of spacings a (x) and b (y) (m): positions, cell."""
    pos = np.array([[(i + 0.3) * a, (j + 0.6) * b] for i in range(mx) for j in range(my)])
    return pos, np.diag([mx * a, my * b])


def hex_lattice(m: int, a: float):
    """Hexagonal lattice, 2m x m points of spacing a (m) in a rectangular cell: positions, cell."""
    pos = []
    h = a * np.sqrt(3) / 2
    for j in range(2 * m):
        for i in range(m):
            pos.append([(i + 0.5 * (j % 2) + 0.1) * a, (j + 0.2) * h])
    return np.array(pos), np.diag([m * a, 2 * m * h])


def rotation(alpha: float) -> np.ndarray:
    """2x2 rotation matrix by ``alpha`` (rad)."""
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[c, -s], [s, c]])


def branches(t, i: int, min_edge: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Neighbours of cell i and their branch vectors (m), sorted by the branch direction:
    comparable across equivalent cells (the branch is physical, the shift depends on the cell).
    Neighbours across an edge no longer than ``min_edge`` (m) are left out.
    """
    sl = slice(t.offsets[i], t.offsets[i + 1])
    v = t.vertices[sl]
    keep = np.hypot(*(np.roll(v, -1, axis=0) - v).T) > min_edge
    b = t.positions[t.neighbors[sl]] + t.shifts[sl] @ t.cell.T - t.positions[i]
    b, nb = b[keep], t.neighbors[sl][keep]
    ang = np.arctan2(b[:, 1], b[:, 0])
    ang[ang < -np.pi + 1e-9] += 2 * np.pi  # the direction -x sorts last, whatever its rounding
    order = np.argsort(ang)
    return nb[order], b[order]


def assert_same_cells(t1, t2, rtol: float = 1e-10) -> None:
    """The two tessellations have the same neighbours (with the same physical images) and
    areas, particle by particle. A degenerate vertex (four or more cells meeting at a point,
    as in a square lattice) may come out of the two routes as a point or as an edge of zero
    length within rounding: neighbours across edges shorter than 1e-9 of the mean cell size
    are not compared (they carry no area and no moment)."""
    assert t1.n == t2.n
    scale = np.sqrt(np.abs(np.linalg.det(t1.cell)) / t1.n)
    for i in range(t1.n):
        j1, b1 = branches(t1, i, 1e-9 * scale)
        j2, b2 = branches(t2, i, 1e-9 * scale)
        assert j1.tolist() == j2.tolist(), f"particle {i}: neighbours {j1} vs {j2}"
        np.testing.assert_allclose(b1, b2, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(t1.areas, t2.areas, rtol=rtol)


UNIMODULAR = [
    np.array([[1, 3], [0, 1]]),
    np.array([[2, 1], [1, 1]]),
    np.array([[1, -5], [1, -4]]),
    np.array([[0, -1], [1, 0]]),
]


SIDE = 6.0e-3  # m: about 60 disks of radius 0.15-0.45 mm at packing fraction 0.5
GAMMAS = [0.0, 0.7, -2.3]
_CACHE: dict = {}


def packing(gamma: float, overlap: float = 0.0, seed: int = 0, n: int = 60):
    """(positions, radii, cell) of an RSA packing of n disks in a square cell of side SIDE
    sheared by gamma (cached: generation is pure Python)."""
    key = (gamma, overlap, seed, n)
    if key not in _CACHE:
        rng = np.random.default_rng(seed)
        cell = sheared_cell(SIDE, gamma)
        pos, radii = rsa_packing(rng, n, cell, overlap=overlap)
        _CACHE[key] = (pos, radii, cell)
    return _CACHE[key]
