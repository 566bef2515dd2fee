"""Cross-check against pyvoro (voro++), an optional extra: skipped where it is not installed."""

import numpy as np
import pytest
from fabric_helpers import packing

from voidfabric.fabric import tessellate

pytestmark = pytest.mark.optional


def test_areas_and_neighbours_match_pyvoro():
    pyvoro = pytest.importorskip("pyvoro")
    pos, r, cell = packing(0.0, 0.1, seed=14)
    t = tessellate(pos, r, cell)
    k = 1e3  # voro++ works with absolute tolerances: give it mm
    side = cell[0, 0] * k
    cells = pyvoro.compute_2d_voronoi((t.positions * k).tolist(), [[0, side], [0, side]],
                                      2 * r.max() * k, radii=(r * k).tolist(),
                                      periodic=[True, True], z_height=2 * r.max() * k)
    areas = np.array([c["volume"] for c in cells]) / k**2
    np.testing.assert_allclose(areas, t.areas, rtol=1e-10)
    for i, c in enumerate(cells):
        theirs = sorted(f["adjacent_cell"] for f in c["faces"])
        assert theirs == sorted(j for j, _ in t.edges(i))
