"""Lattice helpers for the periodic cell: Lagrange-Gauss basis reduction and widths.

The cell matrix H (2x2, m) has the lattice vectors as columns. Two cells H and H U with U an
integer matrix of determinant +1 describe the same periodic packing; every computation in
:mod:`voidfabric.fabric` first maps H to its reduced basis so that results do not depend on
which equivalent cell was given and strongly sheared cells cost no more than square ones.
"""

from __future__ import annotations

import numpy as np

__all__ = ["reduce_basis", "cell_widths"]


def reduce_basis(cell: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lagrange-Gauss reduction of the lattice spanned by the columns of ``cell``.

    Returns ``(Hr, U)`` with ``Hr = cell @ U``, ``U`` an integer (int64) matrix with
    det U = +1, and the columns a, b of ``Hr`` satisfying |a| <= |b| and |a.b| <= |a|^2/2
    (the angle between them lies in [60, 120] degrees). Units follow ``cell`` (m).
    """
    h = np.asarray(cell, dtype=float)
    u = np.eye(2, dtype=np.int64)
    for _ in range(10_000):
        hr = h @ u
        a, b = hr[:, 0], hr[:, 1]
        aa, bb = float(a @ a), float(b @ b)
        if bb < aa:
            # (a, b) -> (b, -a) keeps the orientation (det) of the basis
            u = np.column_stack([u[:, 1], -u[:, 0]])
            continue
        mu = int(np.rint(float(a @ b) / aa))
        if mu == 0:
            break
        u = np.column_stack([u[:, 0], u[:, 1] - mu * u[:, 0]])
    else:  # pragma: no cover - the reduction always terminates quickly
        raise RuntimeError("lattice reduction did not converge")
    return h @ u, u


def cell_widths(cell: np.ndarray) -> tuple[float, float]:
    """Distances (m) between opposite sides of the cell: across the first and second coordinate.

    ``w_a = det H / |b|`` is the distance between the lines s_a = const, s_a + 1 (fractional
    coordinate along the first column a); ``w_b = det H / |a|`` likewise.
    """
    h = np.asarray(cell, dtype=float)
    det = abs(float(np.linalg.det(h)))
    return det / float(np.hypot(*h[:, 1])), det / float(np.hypot(*h[:, 0]))
