"""Shared test packings of the fabric tests (cached per session: generation is pure Python)."""

import numpy as np
import pytest
from fabric_helpers import rsa_packing, sheared_cell

SIDE = 6.0e-3  # m: about 60 disks of radius 0.15-0.45 mm at packing fraction 0.5
GAMMAS = [0.0, 0.7, -2.3]


def _packing(gamma: float, overlap: float, seed: int, n: int = 60):
    rng = np.random.default_rng(seed)
    cell = sheared_cell(SIDE, gamma)
    pos, radii = rsa_packing(rng, n, cell, overlap=overlap)
    return pos, radii, cell


_CACHE: dict = {}


def packing(gamma: float, overlap: float = 0.0, seed: int = 0, n: int = 60):
    """(positions, radii, cell) of an RSA packing in a square cell sheared by gamma."""
    key = (gamma, overlap, seed, n)
    if key not in _CACHE:
        _CACHE[key] = _packing(gamma, overlap, seed, n)
    return _CACHE[key]


@pytest.fixture(params=[(g, ov) for g in GAMMAS + [3.7] for ov in (0.0, 0.15)],
                ids=lambda p: f"gamma={p[0]},overlap={p[1]}")
def any_packing(request):
    """Random polydisperse packings in square and sheared cells, with and without overlaps."""
    g, ov = request.param
    return packing(g, ov, seed=int(10 * abs(g)) + int(100 * ov))
