"""Fixtures of the fabric tests (the packings themselves are in fabric_helpers)."""

import pytest
from fabric_helpers import GAMMAS, packing


@pytest.fixture(params=[(g, ov) for g in GAMMAS + [3.7] for ov in (0.0, 0.15)],
                ids=lambda p: f"gamma={p[0]},overlap={p[1]}")
def any_packing(request):
    """Random polydisperse packings in square and sheared cells, with and without overlaps."""
    g, ov = request.param
    return packing(g, ov, seed=int(10 * abs(g)) + int(100 * ov))
