"""The periodic cell's geometry: analytic cases and invariants."""

import itertools
import math

import numpy as np
import pytest

from voidfabric import cell
from voidfabric.errors import DataError


def _sheared(gamma: float, lx: float = 1.0, ly: float = 1.0) -> np.ndarray:
    return np.array([[lx, gamma * ly], [0.0, ly]])


CELLS = [
    np.eye(2),
    _sheared(0.3, 2.0, 1.0),
    _sheared(-7.4, 1.0, 3.0),
    _sheared(1234.56, 1.0, 1e-3),
    np.array([[0.7, -0.2], [0.3, 1.1]]),
    np.array([[1.0, 5.0], [2.0, 11.0]]),  # det 1, heavily skewed columns
]


@pytest.mark.parametrize("h", CELLS)
def test_wrap_of_lattice_shifts_returns_the_image_counts(h):
    rng = np.random.default_rng(3)
    s = rng.uniform(0.0, 1.0, (200, 2))
    inside = s @ h.T
    n = rng.integers(-50, 51, (200, 2))
    wrapped, images = cell.wrap(inside + n @ h.T, h)
    assert images.dtype == np.int64
    assert np.array_equal(images, n)
    assert np.allclose(wrapped, inside, rtol=0, atol=1e-9 * np.abs(h).max())
    frac = np.linalg.solve(h, wrapped.T).T
    assert np.all((frac >= 0.0) & (frac < 1.0))


def test_wrap_just_below_an_integer_stays_consistent():
    h = _sheared(0.1)
    x = np.array([[-1e-18, 0.5], [0.5, -5e-17]])
    wrapped, images = cell.wrap(x, h)
    frac = np.linalg.solve(h, wrapped.T).T
    assert np.all((frac >= 0.0) & (frac < 1.0))
    assert np.allclose(wrapped + images @ h.T, x, atol=1e-15)


@pytest.mark.parametrize("h", CELLS)
def test_reduce_basis_is_unimodular_and_reduced(h):
    hr, m = cell.reduce_basis(h)
    assert m.dtype == np.int64
    assert round(np.linalg.det(m)) == 1
    assert np.allclose(hr, h @ m)
    assert np.linalg.det(hr) == pytest.approx(np.linalg.det(h), rel=1e-9)
    a, b = hr[:, 0], hr[:, 1]
    shorter = min(a @ a, b @ b)
    assert abs(a @ b) <= 0.5 * shorter * (1 + 1e-12)
    # a Gauss-reduced basis holds the shortest lattice vector and the shortest one not
    # parallel to it (successive minima), found here by enumerating lattice points
    first, second = sorted([a, b], key=lambda v: float(v @ v))
    points = np.array(list(itertools.product(range(-60, 61), repeat=2)), dtype=float) @ h.T
    norms = (points**2).sum(axis=1)
    nonzero = norms > 0
    assert first @ first == pytest.approx(norms[nonzero].min(), rel=1e-9)
    cross = np.abs(points[:, 0] * first[1] - points[:, 1] * first[0])
    independent = cross > 1e-9 * float(first @ first) ** 0.5 * norms**0.5
    assert second @ second == pytest.approx(norms[independent].min(), rel=1e-9)


def test_reduce_basis_of_a_heavily_sheared_square_cell_is_square():
    for gamma in (1.0, 3.0, 41.0, -17.0, 1e6):
        hr, m = cell.reduce_basis(_sheared(gamma))
        assert np.allclose(np.abs(hr.T @ hr), np.eye(2), atol=1e-6)
        assert np.array_equal(m[:, 0], [1, 0])
        assert m[0, 1] == -round(gamma)


def test_reduce_basis_leaves_a_reduced_cell_alone():
    h = _sheared(0.3)
    hr, m = cell.reduce_basis(h)
    assert np.array_equal(m, np.eye(2, dtype=np.int64))
    assert np.array_equal(hr, h)


def test_skew_limit_delays_the_reduction():
    h = _sheared(0.8)
    assert np.array_equal(cell.reduce_basis(h, skew_limit=1.0)[1], np.eye(2))
    assert not np.array_equal(cell.reduce_basis(h)[1], np.eye(2))


@pytest.mark.parametrize("h", [
    np.array([[1.0, 2.0], [1.0, 2.0]]),
    np.array([[1.0, 1.0], [1.0, 1.0 + 1e-13]]),
    np.zeros((2, 2)),
    np.array([[1.0, np.nan], [0.0, 1.0]]),
])
def test_singular_cells_raise_one_line_data_errors(h):
    with pytest.raises(DataError, match="cell matrix") as info:
        cell.reduce_basis(h)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("h", CELLS)
def test_minimum_image_against_brute_force(h):
    rng = np.random.default_rng(11)
    d = rng.uniform(-30.0, 30.0, (300, 2)) * np.abs(h).max()
    d_min, shifts = cell.minimum_image(d, h)
    assert shifts.dtype == np.int64
    assert np.allclose(d_min, d + shifts @ h.T, rtol=0, atol=1e-9 * np.abs(d).max())
    hr, _ = cell.reduce_basis(h)
    # brute force: every image within 8 cells of the reduced lattice around the rounded one
    window = np.array(list(itertools.product(range(-8, 9), repeat=2)), dtype=float) @ hr.T
    base = d - np.rint(np.linalg.solve(hr, d.T).T) @ hr.T
    best = np.min(((base[:, None, :] + window[None]) ** 2).sum(axis=2), axis=1)
    assert np.allclose((d_min**2).sum(axis=1), best, rtol=1e-9, atol=1e-20)


def test_minimum_image_of_one_vector():
    d_min, shift = cell.minimum_image(np.array([0.9, -0.2]), np.eye(2))
    assert np.allclose(d_min, [-0.1, -0.2])
    assert shift.tolist() == [-1, 0]


def test_area_and_widths():
    h = _sheared(2.5, 2.0, 3.0)
    assert cell.area(h) == pytest.approx(6.0)
    wa, wb = cell.cell_widths(h)
    assert wa == pytest.approx(6.0 / math.hypot(7.5, 3.0))
    assert wb == pytest.approx(3.0)  # the sheared cell keeps its height


def test_void_ratio_of_a_square_lattice():
    # one disk of radius R in a square of side 2R: e = (4 - pi) / pi
    r = 0.3e-3
    h = np.eye(2) * 2 * r
    assert cell.solid_area([r]) == pytest.approx(math.pi * r * r)
    assert cell.void_ratio(h, [r]) == pytest.approx((4 - math.pi) / math.pi)
    # a hexagonal lattice of touching disks: e = 2 sqrt(3) / pi - 1, whatever the shear
    hex_cell = np.array([[2 * r, r], [0.0, math.sqrt(3) * r]])
    e = cell.void_ratio(hex_cell @ np.array([[1, 7], [0, 1]]), [r])
    assert e == pytest.approx(2 * math.sqrt(3) / math.pi - 1)


def test_d50_is_twice_the_median_radius():
    assert cell.d50([1.0, 2.0, 4.0]) == pytest.approx(4.0)
    rng = np.random.default_rng(5)
    radii = rng.uniform(0.15e-3, 0.45e-3, 200_001)
    assert cell.d50(radii) == pytest.approx(cell.d50_uniform(0.15e-3, 0.45e-3), rel=2e-3)
    assert cell.d50_uniform(0.15e-3, 0.45e-3) == pytest.approx(0.6e-3)


def test_inertial_number():
    # I = gamma_dot d50 sqrt(rho / p): 1e-3 at 100 kPa for the study's grains
    rate = 1e-3 / (0.6e-3 * math.sqrt(2650.0 / 1e5))
    assert cell.inertial_number(rate, 0.6e-3, 2650.0, 1e5) == pytest.approx(1e-3)
    assert cell.inertial_number(-rate, 0.6e-3, 2650.0, 1e5) == pytest.approx(1e-3)
    assert cell.inertial_number(rate, 0.6e-3, 2650.0, 0.0) == math.inf
    assert cell.inertial_number(0.0, 0.6e-3, 2650.0, 0.0) == 0.0
