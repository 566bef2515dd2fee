"""The fast route against the qhull reference, and the geometric invariants of the cells."""

import math

import numpy as np
import pytest
from fabric_helpers import UNIMODULAR, assert_same_cells, packing, rotation

from voidfabric.fabric import describe, tessellate
from voidfabric.fabric.descriptors import cell_moments


def test_fast_matches_qhull(any_packing):
    pos, r, cell = any_packing
    df = describe(pos, r, cell, method="fast")
    dq = describe(pos, r, cell, method="qhull")
    assert_same_cells(df.tessellation, dq.tessellation, rtol=1e-10)
    np.testing.assert_allclose(df.e_d, dq.e_d, rtol=0, atol=1e-10)
    np.testing.assert_allclose(df.S2, dq.S2, rtol=0, atol=1e-10 * np.abs(df.S0).max())
    assert np.array_equal(np.isnan(df.theta_d), np.isnan(dq.theta_d))


@pytest.mark.parametrize("method", ["fast", "qhull"])
def test_cell_invariants(any_packing, method):
    pos, r, cell = any_packing
    t = tessellate(pos, r, cell, method=method)
    det = np.linalg.det(cell)
    assert t.areas.sum() == pytest.approx(det, rel=1e-12)
    area, s0, _, pmin = cell_moments(t)
    np.testing.assert_allclose(area, t.areas, rtol=1e-12)
    np.testing.assert_allclose(s0, 2 * t.areas, rtol=1e-12)
    assert np.all(pmin > 0)  # every centre strictly inside its own cell
    scale = math.sqrt(det / t.n)
    for i in range(t.n):
        loc = t.local_polygon(i)
        # CCW around the particle's own centre: polar angles strictly increase once round
        ang = np.arctan2(loc[:, 1], loc[:, 0])
        steps = np.mod(np.diff(np.r_[ang, ang[0]]), 2 * math.pi)
        assert np.all(steps > 0) and steps.sum() == pytest.approx(2 * math.pi)
        nxt = np.roll(loc, -1, axis=0)
        assert np.hypot(*(nxt - loc).T).min() > 1e-9 * scale  # no zero-length edge
        # each edge lies on the power bisector of i and the image across it
        sl = slice(t.offsets[i], t.offsets[i + 1])
        q = t.positions[t.neighbors[sl]] + t.shifts[sl] @ cell.T
        for v in (t.vertices[sl], np.roll(t.vertices[sl], -1, axis=0)):
            pi = ((v - t.positions[i]) ** 2).sum(axis=1) - r[i] ** 2
            pj = ((v - q) ** 2).sum(axis=1) - r[t.neighbors[sl]] ** 2
            np.testing.assert_allclose(pi, pj, rtol=0, atol=1e-9 * scale**2)


def test_disks_inside_their_cells_without_overlap():
    for g in (0.0, 0.7, -2.3):
        pos, r, cell = packing(g, 0.0, seed=1)
        _, _, _, pmin = cell_moments(tessellate(pos, r, cell))
        assert np.all(pmin >= r * (1 - 1e-12))


def test_overlapping_pair_bisector_is_the_common_chord():
    # two overlapping disks: the radical axis passes through both intersection points
    cell = np.eye(2) * 4e-3
    pos = np.array([[1.0e-3, 2.0e-3], [1.5e-3, 2.0e-3]])
    r = np.array([0.3e-3, 0.4e-3])
    t = tessellate(pos, r, cell)
    d = 0.5e-3
    xc = (d * d + r[0] ** 2 - r[1] ** 2) / (2 * d)  # chord position from disk 0
    sl = slice(t.offsets[0], t.offsets[1])
    on_chord = [k for k, (j, s) in enumerate(t.edges(0)) if j == 1 and s == (0, 0)]
    assert len(on_chord) == 1
    v = t.vertices[sl][on_chord[0]]
    assert v[0] - pos[0, 0] == pytest.approx(xc, rel=1e-12)


@pytest.mark.parametrize("gamma", [0.0, 0.7, -2.3])
def test_rotation_translation_rewrap(gamma):
    pos, r, cell = packing(gamma, 0.1, seed=3)
    d0 = describe(pos, r, cell)
    rng = np.random.default_rng(5)
    # rotation of the whole packing: e_d, areas unchanged; theta_d turns with it (mod pi)
    alpha = 0.8
    q = rotation(alpha)
    d1 = describe(pos @ q.T, r, q @ cell)
    np.testing.assert_allclose(d1.e_d, d0.e_d, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(d1.cell_areas, d0.cell_areas, rtol=1e-10)
    dth = np.mod(d1.theta_d - d0.theta_d - alpha + math.pi / 2, math.pi) - math.pi / 2
    np.testing.assert_allclose(dth, 0, atol=1e-8)
    dm = np.mod(d1.Theta_d - d0.Theta_d - alpha + math.pi / 2, math.pi) - math.pi / 2
    assert abs(dm) < 1e-8 and d1.abs_A_d == pytest.approx(d0.abs_A_d, rel=1e-9)
    # translation by any vector and re-wrapping by lattice vectors change nothing
    shift = np.array([1.234e-3, -0.77e-3])
    jumps = rng.integers(-3, 4, size=pos.shape) @ cell.T
    for p in (pos + shift, pos + jumps):
        d2 = describe(p, r, cell)
        np.testing.assert_allclose(d2.e_d, d0.e_d, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(d2.cell_areas, d0.cell_areas, rtol=1e-10)
        assert_same_cells(d0.tessellation, d2.tessellation, rtol=1e-10)


@pytest.mark.parametrize("u", UNIMODULAR, ids=lambda u: str(u.tolist()))
def test_equivalent_cells_random_packing(u):
    pos, r, cell = packing(0.7, 0.1, seed=4)
    d0 = describe(pos, r, cell)
    for method in ("fast", "qhull"):
        d1 = describe(pos, r, cell @ u, method=method)
        np.testing.assert_allclose(d1.e_d, d0.e_d, rtol=1e-9, atol=1e-12)
        assert_same_cells(d0.tessellation, d1.tessellation, rtol=1e-10)


def test_large_shear_equals_reduced_cell():
    # gamma = 7.3 is the gamma = 0.3 cell times a unimodular matrix: same packing
    pos, r, cell = packing(0.3, 0.0, seed=6)
    big = cell @ np.array([[1, 7], [0, 1]])
    assert big[0, 1] / big[1, 1] == pytest.approx(7.3)
    assert_same_cells(tessellate(pos, r, cell), tessellate(pos, r, big))
    assert_same_cells(tessellate(pos, r, big, method="qhull"), tessellate(pos, r, big))


@pytest.mark.parametrize("gamma", [0.0, -1.4])
def test_strong_polydispersity_stopping_radius(gamma):
    # a few disks 8x larger than the rest: the stopping radius must use R_max (a large disk far
    # away can still cut a small disk's cell)
    from fabric_helpers import min_image, sheared_cell

    rng = np.random.default_rng(21)
    cell = sheared_cell(8e-3, gamma)
    big = np.array([[2e-3, 2e-3], [6e-3, 5.5e-3]])
    small = []
    while len(small) < 120:
        p = cell @ rng.random(2)
        d_big = np.min(np.hypot(*min_image(big - p, cell).T))
        d_small = np.hypot(*min_image(np.array(small) - p, cell).T) if small else [1.0]
        if d_big > 1.75e-3 and np.min(d_small) > 0.3e-3:
            small.append(p)
    pos = np.vstack([big, small])
    r = np.r_[1.6e-3, 1.6e-3, np.full(len(small), 0.2e-3)]
    tf = tessellate(pos, r, cell)
    tq = tessellate(pos, r, cell, method="qhull")
    assert_same_cells(tf, tq)
    assert tf.areas.sum() == pytest.approx(np.linalg.det(cell), rel=1e-12)


@pytest.mark.parametrize("method", ["fast", "qhull"])
@pytest.mark.parametrize("shape", [(2, 1.0, 0.0), (3, 20.0, 0.3), (5, 0.05, 1.9), (1, 1000.0, 0.3),
                                   (2, 1e-3, 0.3)])
def test_few_particles_and_thin_cells(method, shape):
    # few particles in thin or tilted cells: neighbours are images several cells away
    n, aspect, gamma = shape
    rng = np.random.default_rng(n)
    h = np.sqrt(n * 1e-6 / aspect)
    cell = np.array([[aspect * h, gamma * h], [0.0, h]])
    pos = cell @ rng.random((2, n))
    r = np.full(n, 0.1 * min(aspect * h, h))
    t = tessellate(pos.T, r, cell, method=method)
    # (qhull loses digits on cells a thousand times longer than wide)
    rtol = 1e-12 if method == "fast" else 1e-9
    assert t.areas.sum() == pytest.approx(np.linalg.det(cell), rel=rtol)
    if method == "fast":
        assert_same_cells(t, tessellate(pos.T, r, cell, method="qhull"), rtol=1e-9)
