"""An independent R_c(theta): bisection along the ray against the power-distance inequality,
over brute-force periodic images (no tessellation, no neighbour search, no lattice reduction).
"""

from __future__ import annotations

import numpy as np


def images_near(pos: np.ndarray, radii: np.ndarray, cell: np.ndarray, i: int, reach: float):
    """All periodic images (points, radii) within ``reach`` (m) of particle i, except i itself.
    The range of shifts is taken from the rows of H^-1, so it is complete for any cell."""
    hinv = np.linalg.inv(cell)
    m = np.ceil(np.hypot(hinv[:, 0], hinv[:, 1]) * reach).astype(int) + 1
    pts = []
    rad = []
    for a in range(-m[0], m[0] + 1):
        for b in range(-m[1], m[1] + 1):
            q = pos + cell @ np.array([a, b])
            keep = ((q - pos[i]) ** 2).sum(axis=1) <= reach**2
            if a == 0 and b == 0:
                keep[i] = False
            pts.append(q[keep])
            rad.append(radii[keep])
    return np.concatenate(pts), np.concatenate(rad)


def ray_cast(pos: np.ndarray, radii: np.ndarray, cell: np.ndarray, i: int, theta: np.ndarray,
             t_max: float, iterations: int = 48) -> np.ndarray:
    """R_c(theta) of particle i (m), by bisection in [0, t_max] of "x = P_i + t u is in the cell
    of i", i.e. |x - P_i|^2 - R_i^2 <= |x - Q|^2 - R_Q^2 for every image Q. t_max must reach
    past the cell boundary (checked)."""
    # an image Q can claim a point x with |x - P_i| <= t_max only if
    # |x - Q|^2 < t_max^2 + R_Q^2, so images farther than this never matter
    reach = t_max + np.sqrt(t_max**2 + radii.max() ** 2)
    q, rq = images_near(pos, radii, cell, i, reach * (1 + 1e-9))
    u = np.stack([np.cos(theta), np.sin(theta)], axis=-1)

    def inside(t):
        x = pos[i] + t[:, None] * u  # (M, 2)
        own = t**2 - radii[i] ** 2
        other = ((x[:, None, :] - q[None, :, :]) ** 2).sum(axis=2) - rq[None, :] ** 2
        return own <= other.min(axis=1)

    lo = np.zeros(len(theta))
    hi = np.full(len(theta), t_max)
    assert not np.any(inside(hi)), "t_max does not reach the cell boundary"
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        ok = inside(mid)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    return 0.5 * (lo + hi)
