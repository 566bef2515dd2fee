"""Perfect lattices with answers derived by hand, in both routes.

Closed form of S2 for a rectangle a x b centred on its particle: an edge at distance p, normal
angle phi, seen under the half-angle alpha contributes
p^2 e^{2i phi} [2u - tan u - 2i ln cos u]_{-alpha}^{alpha} = p^2 e^{2i phi} (4 alpha - 2 tan alpha)
(the log term cancels between the symmetric ends):

* the two edges x = +-a/2 (p = a/2, phi = 0, pi, tan alpha = b/a): 2 (a^2 alpha - a b / 2),
  alpha = atan(b/a);
* the two edges y = +-b/2 (p = b/2, phi = +-pi/2, e^{2i phi} = -1, tan beta = a/b):
  -2 (b^2 beta - a b / 2), beta = atan(a/b);

so S2 = 2 (a^2 atan(b/a) - b^2 atan(a/b)) (real), S0 = 2ab, and
e_d = 2|S2|/S0 = 2 |a^2 atan(b/a) - b^2 atan(a/b)| / (a b), theta_d = 0 for a > b (S2 > 0),
pi/2 for a < b. For a = 2, b = 1: e_d = 4 atan(1/2) - atan(2) = 0.747441718...
Square (a = b) and regular hexagon: S2 = 0 by the 4- and 6-fold symmetry, e_d = 0, theta_d NaN.
"""

import math

import numpy as np
import pytest
from fabric_helpers import (
    UNIMODULAR,
    assert_same_cells,
    hex_lattice,
    rect_lattice,
    rotation,
    square_lattice,
)

from voidfabric.fabric import describe, tessellate

METHODS = ["fast", "qhull"]
A = 0.7e-3  # lattice spacing (m)


def rect_e_d(a: float, b: float) -> float:
    return 2 * abs(a * a * math.atan(b / a) - b * b * math.atan(a / b)) / (a * b)


def test_rect_closed_form_value():
    assert rect_e_d(2.0, 1.0) == pytest.approx(4 * math.atan(0.5) - math.atan(2.0), rel=1e-15)
    assert rect_e_d(2.0, 1.0) == pytest.approx(0.7474417182091340, rel=1e-14)
    assert rect_e_d(1.0, 1.0) == 0.0


@pytest.mark.parametrize("method", METHODS)
def test_square_lattice(method):
    pos, cell = square_lattice(5, A)
    d = describe(pos, np.full(len(pos), 0.3e-3), cell, method=method)
    t = d.tessellation
    assert np.all(np.diff(t.offsets) == 4)  # no duplicate vertex at the 4-fold corners
    np.testing.assert_allclose(d.cell_areas, A * A, rtol=1e-12)
    for i in range(t.n):
        loc = t.local_polygon(i)
        np.testing.assert_allclose(np.abs(loc), A / 2, rtol=1e-12)
        assert sorted(j for j, _ in t.edges(i)) == sorted(set(j for j, _ in t.edges(i)))
    assert np.all(d.e_d < 1e-12)
    assert np.all(np.isnan(d.theta_d))
    assert d.A_d == 0.0 and math.isnan(d.Theta_d)
    np.testing.assert_allclose(d.e_L, A * A / (math.pi * 0.3e-3**2) - 1, rtol=1e-12)


@pytest.mark.parametrize("method", METHODS)
def test_hexagonal_lattice(method):
    pos, cell = hex_lattice(4, A)
    d = describe(pos, np.full(len(pos), 0.3e-3), cell, method=method)
    t = d.tessellation
    assert np.all(np.diff(t.offsets) == 6)
    np.testing.assert_allclose(d.cell_areas, math.sqrt(3) / 2 * A * A, rtol=1e-12)
    for i in range(t.n):
        loc = t.local_polygon(i)
        np.testing.assert_allclose(np.hypot(loc[:, 0], loc[:, 1]), A / math.sqrt(3), rtol=1e-12)
        nb = t.local_polygon(i)
        ang = np.arctan2(nb[:, 1], nb[:, 0])
        steps = np.mod(np.diff(np.r_[ang, ang[0]]), 2 * math.pi)
        np.testing.assert_allclose(steps, math.pi / 3, rtol=1e-10)  # regular, CCW
    assert np.all(d.e_d < 1e-12)
    assert np.all(np.isnan(d.theta_d)) and d.A_d == 0.0


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("a,b,theta", [(2 * A, A, 0.0), (A, 1.6 * A, math.pi / 2)])
def test_rectangular_lattice(method, a, b, theta):
    pos, cell = rect_lattice(3, 4, a, b)
    r = 0.3 * min(a, b)
    d = describe(pos, np.full(len(pos), r), cell, method=method)
    t = d.tessellation
    assert np.all(np.diff(t.offsets) == 4)  # the diagonal neighbours only touch the corners
    np.testing.assert_allclose(d.cell_areas, a * b, rtol=1e-12)
    np.testing.assert_allclose(d.S0, 2 * a * b, rtol=1e-12)
    s2 = 2 * (a * a * math.atan(b / a) - b * b * math.atan(a / b))
    np.testing.assert_allclose(d.S2.real, s2, rtol=1e-12)
    np.testing.assert_allclose(d.S2.imag, 0, atol=1e-12 * a * b)
    np.testing.assert_allclose(d.e_d, rect_e_d(a, b), rtol=1e-12)
    dth = np.mod(d.theta_d - theta + math.pi / 2, math.pi) - math.pi / 2
    np.testing.assert_allclose(dth, 0, atol=1e-12)
    # every theta_d identical: |A_d| = 2, Theta_d = theta, sign + (0 and pi/2 count positive)
    assert d.A_d == pytest.approx(2.0, rel=1e-12)
    assert d.Theta_d == pytest.approx(theta, abs=1e-9)
    assert d.E_d == pytest.approx(rect_e_d(a, b), rel=1e-12)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("u", UNIMODULAR, ids=lambda u: str(u.tolist()))
def test_equivalent_cell_gives_identical_results(method, u):
    pos, cell = rect_lattice(3, 4, 2 * A, A)
    r = np.full(len(pos), 0.3 * A)
    d0 = describe(pos, r, cell, method=method)
    d1 = describe(pos, r, cell @ u, method=method)
    np.testing.assert_allclose(d1.e_d, d0.e_d, rtol=1e-12)
    np.testing.assert_allclose(d1.cell_areas, d0.cell_areas, rtol=1e-12)
    np.testing.assert_allclose(np.mod(d1.theta_d - d0.theta_d + 1, math.pi) - 1, 0, atol=1e-12)
    assert_same_cells(d0.tessellation, d1.tessellation, rtol=1e-12)


@pytest.mark.parametrize("alpha", [0.3, 1.2, 2.9])
def test_rotated_rectangular_lattice(alpha):
    a, b = 2 * A, A
    pos, cell = rect_lattice(3, 4, a, b)
    q = rotation(alpha)
    d = describe(pos @ q.T, np.full(len(pos), 0.3 * b), q @ cell)
    np.testing.assert_allclose(d.e_d, rect_e_d(a, b), rtol=1e-12)
    np.testing.assert_allclose(d.theta_d, alpha % math.pi, atol=1e-12)
    assert d.Theta_d == pytest.approx(alpha % math.pi, abs=1e-12)
    assert d.A_d == pytest.approx(2.0 if (alpha % math.pi) < math.pi / 2 else -2.0)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("gamma", [0.0, 0.5, -1.0, 2.0])
def test_single_particle_is_the_wigner_seitz_cell(method, gamma):
    # one disk per cell: its power cell is the Voronoi cell of the lattice, area det H
    cell = np.array([[A, gamma * A], [0.0, A]])
    t = tessellate([[0.1 * A, 0.2 * A]], [0.2 * A], cell, method=method)
    assert t.areas[0] == pytest.approx(A * A, rel=1e-12)
    assert all(j == 0 for j, _ in t.edges(0))
    n_edges = len(t.edges(0))
    assert n_edges in (4, 6)
    # the square lattice (any gamma integer) has 4 edges
    if float(gamma).is_integer():
        assert n_edges == 4


def test_tessellation_contract_fields():
    pos, cell = hex_lattice(2, A)
    t = tessellate(pos, np.full(len(pos), 0.3e-3), cell)
    v = t.offsets[-1]
    assert t.n == len(pos)
    assert t.vertices.shape == (v, 2) and t.neighbors.shape == (v,) and t.shifts.shape == (v, 2)
    assert t.shifts.dtype.kind == "i" and t.neighbors.dtype.kind == "i"
    np.testing.assert_allclose(t.polygon(3), t.vertices[t.offsets[3]:t.offsets[4]])
    np.testing.assert_allclose(t.polygon(3) - t.positions[3], t.local_polygon(3), atol=1e-18)


@pytest.mark.parametrize("which", ["square", "hex", "rect", "rect_sheared"])
def test_routes_agree_on_degenerate_lattices(which):
    if which == "square":
        pos, cell = square_lattice(4, A)
    elif which == "hex":
        pos, cell = hex_lattice(3, A)
    else:
        pos, cell = rect_lattice(3, 4, 2 * A, A)
        if which == "rect_sheared":
            cell = cell @ np.array([[1, -2], [0, 1]])  # gamma = -3, the same lattice
    r = np.full(len(pos), 0.25 * A)
    tf = tessellate(pos, r, cell)
    tq = tessellate(pos, r, cell, method="qhull")
    assert_same_cells(tf, tq, rtol=1e-12)
    np.testing.assert_array_equal(tf.offsets, tq.offsets)
