"""Property-based tests (hypothesis) of the tessellation invariants on random packings."""

import math

import numpy as np
from fabric_helpers import assert_same_cells, rotation, rsa_packing
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from voidfabric.fabric import describe, tessellate
from voidfabric.fabric.descriptors import cell_moments

SETTINGS = settings(max_examples=12, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


@st.composite
def packings(draw):
    seed = draw(st.integers(0, 2**31 - 1))
    n = draw(st.integers(1, 30))
    gamma = draw(st.floats(-3.0, 3.0, allow_nan=False))
    aspect = draw(st.floats(0.5, 2.0))
    overlap = draw(st.sampled_from([0.0, 0.1]))
    rng = np.random.default_rng(seed)
    area = n * 0.6e-6  # m^2 per disk: packing fraction about 0.5
    w = math.sqrt(area * aspect)
    h = area / w
    cell = np.array([[w, gamma * h], [0.0, h]])
    pos, r = rsa_packing(rng, n, cell, overlap=overlap)
    return pos, r, cell


# found by hypothesis: one disk in a square cell sheared by 1e-10, whose cell has a degenerate
# vertex (a zero-length edge in one route, two in the other)
_DEGENERATE = (np.array([[2.08975890e-04, 3.17379552e-05]]), np.array([0.00030902]),
               np.array([[7.74596669e-04, 7.74596669e-14], [0.0, 7.74596669e-04]]))


@SETTINGS
@given(packings())
@example(_DEGENERATE)
def test_routes_agree_and_cells_partition_the_cell(p):
    pos, r, cell = p
    tf = tessellate(pos, r, cell)
    tq = tessellate(pos, r, cell, method="qhull")
    assert_same_cells(tf, tq, rtol=1e-9)
    assert math.isclose(tf.areas.sum(), np.linalg.det(cell), rel_tol=1e-11)
    _, _, _, pmin = cell_moments(tf)
    assert np.all(pmin > 0)


@SETTINGS
@given(packings(), st.integers(-3, 3), st.integers(-3, 3), st.floats(0, 2 * math.pi))
def test_equivalent_cell_and_rotation(p, k, m, alpha):
    pos, r, cell = p
    u = np.array([[1, k], [0, 1]]) @ np.array([[1, 0], [m, 1]])  # det 1
    d0 = describe(pos, r, cell, check=False)
    d1 = describe(pos, r, cell @ u, check=False)
    np.testing.assert_allclose(d1.e_d, d0.e_d, rtol=1e-8, atol=1e-11)
    np.testing.assert_allclose(d1.cell_areas, d0.cell_areas, rtol=1e-9)
    q = rotation(alpha)
    d2 = describe(pos @ q.T, r, q @ cell, check=False)
    np.testing.assert_allclose(d2.e_d, d0.e_d, rtol=1e-8, atol=1e-11)
    ok = np.isfinite(d0.theta_d) & (d0.e_d > 1e-8)
    dth = np.mod(d2.theta_d[ok] - d0.theta_d[ok] - alpha + math.pi / 2, math.pi) - math.pi / 2
    np.testing.assert_allclose(dth, 0, atol=1e-6)
    assert math.isclose(d2.abs_A_d, d0.abs_A_d, rel_tol=1e-7, abs_tol=1e-9)


@SETTINGS
@given(st.floats(0.5, 2.0), st.floats(0, 2 * math.pi), st.integers(-4, 4), st.integers(-2, 2),
       st.sampled_from(["fast", "qhull"]))
def test_degenerate_rectangular_lattices_any_frame(ratio, alpha, k, m, method):
    # co-circular 4-fold corners, rotated and given in a sheared equivalent cell: every cell is
    # still exactly one a x b rectangle with 4 vertices and the closed-form e_d
    from fabric_helpers import rect_lattice

    a, b = 0.7e-3, 0.7e-3 * ratio
    pos, cell = rect_lattice(3, 2, a, b)
    q = rotation(alpha)
    u = np.array([[1, k], [0, 1]]) @ np.array([[1, 0], [m, 1]])
    d = describe(pos @ q.T, np.full(len(pos), 0.2e-3), q @ cell @ u, method=method, check=False)
    t = d.tessellation
    assert np.all(np.diff(t.offsets) == 4)
    np.testing.assert_allclose(d.cell_areas, a * b, rtol=1e-9)
    e = 2 * abs(a * a * math.atan(b / a) - b * b * math.atan(a / b)) / (a * b)
    np.testing.assert_allclose(d.e_d, e, rtol=1e-8, atol=1e-9)
