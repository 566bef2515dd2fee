"""One cell conversion for every entry point (voidfabric.boxes), checked against freud itself."""

from __future__ import annotations

import numpy as np
import pytest

import voidfabric as vf
from voidfabric.boxes import as_cell, as_positions, from_lammps_bounds
from voidfabric.errors import DataError

H = np.array([[4e-3, 1e-3], [0.0, 3e-3]])


class FreudLike:
    """An object with freud Box attributes (xy is a dimensionless tilt factor)."""

    def __init__(self, lx, ly, xy, is2d=True, xz=0.0, yz=0.0):
        self.Lx, self.Ly, self.xy, self.is2D, self.xz, self.yz = lx, ly, xy, is2d, xz, yz


@pytest.mark.parametrize("layout", [
    H, H.tolist(), H.reshape(-1).tolist(),
    [[4e-3, 1e-3, 0.0], [0.0, 3e-3, 0.0], [0.0, 0.0, 2e-3]],     # 3x3 (Yade hSize)
    {"xlo": -1e-3, "xhi": 3e-3, "ylo": 0.5e-3, "yhi": 3.5e-3, "xy": 1e-3},  # LAMMPS
    [-1e-3, 3e-3, 0.5e-3, 3.5e-3, 1e-3],
    FreudLike(4e-3, 3e-3, 1e-3 / 3e-3),
])
def test_every_layout_gives_the_same_h(layout):
    np.testing.assert_allclose(as_cell(layout), H, rtol=1e-15, atol=0)


def test_lammps_bounding_box_form():
    # a triclinic dump writes the bounding box: xlo_bound = xlo + min(0, xy, ...)
    h, origin = from_lammps_bounds(-1.5e-3, 3e-3, 0.0, 3e-3, -0.5e-3, bounding_box=True)
    np.testing.assert_allclose(h, [[4e-3, -0.5e-3], [0.0, 3e-3]], atol=1e-18)
    np.testing.assert_allclose(origin, [-1e-3, 0.0], atol=1e-18)


@pytest.mark.parametrize("bad,msg", [
    ([[1, 0, 0.1], [0, 1, 0], [0, 0, 1]], "out-of-plane part is\\s+not trivial"),
    ([[1, 0, 0], [0, 1, 0], [0.2, 0, 1]], "not trivial"),
    ({"Lx": 1, "Ly": 1, "xy": 0.1}, "ambiguous"),
    ([[1, 0], [0, -1]], "left-handed"),
    ([True, False, False, True], "booleans"),
    ("1 0 0 1", "not a cell"),
    (np.zeros((2, 3)), "shape"),
])
def test_refusals_are_one_line(bad, msg):
    with pytest.raises(DataError, match=msg) as exc:
        as_cell(bad)
    assert "\n" not in str(exc.value)


def test_3x3_other_planes():
    m = np.diag([2.0, 3.0, 5.0])
    np.testing.assert_array_equal(as_cell(m, plane="xz"), [[2.0, 0.0], [0.0, 5.0]])
    np.testing.assert_array_equal(as_cell(m, plane="yz"), [[3.0, 0.0], [0.0, 5.0]])


def test_positions_n3():
    x = np.array([[1.0, 2.0, 0.5], [3.0, 4.0, 0.5]])
    np.testing.assert_array_equal(as_positions(x), x[:, :2])
    x[1, 2] = 0.7
    with pytest.raises(DataError, match="z varies"):
        as_positions(x)
    np.testing.assert_array_equal(as_positions(x, plane="xz"), x[:, [0, 2]])


def _square_lattice():
    a = 1e-3
    g = (np.arange(4) + 0.5) * a
    pos = np.array([(x, y) for y in g for x in g])
    rng = np.random.default_rng(3)
    pos = pos + rng.uniform(-0.1, 0.1, pos.shape) * a
    return pos, rng.uniform(0.3, 0.45, len(pos)) * a, 4 * a


def test_describe_accepts_every_layout_alike():
    pos, r, L = _square_lattice()
    h = np.array([[L, 0.3 * L], [0.0, L]])
    ref = vf.describe(pos, r, h)
    p3 = np.column_stack([pos, np.full(len(r), 7e-4)])
    for cell in (h.reshape(-1).tolist(), np.diag([1.0, 1.0, 1.0]) * 0 + np.array(
            [[L, 0.3 * L, 0], [0, L, 0], [0, 0, 1e-3]]), FreudLike(L, L, 0.3),
            {"xlo": 0, "xhi": L, "ylo": 0, "yhi": L, "xy": 0.3 * L}):
        d = vf.describe(p3, r, cell)
        np.testing.assert_allclose(d.e_d, ref.e_d, rtol=1e-10, atol=1e-14)
        assert d.E_d == pytest.approx(ref.E_d, rel=1e-12)


def test_against_freud_itself():
    freud = pytest.importorskip("freud")
    pos, r, L = _square_lattice()
    for xy in (0.0, 0.25, -0.4):
        box = freud.box.Box.from_box([L, L, 0, xy, 0, 0])
        assert box.is2D
        h = as_cell(box)
        # freud's own lattice vectors, as the columns of its matrix
        np.testing.assert_allclose(h, box.to_matrix()[:2, :2], rtol=1e-15, atol=0)
        np.testing.assert_allclose(as_cell(box.to_matrix()), h, rtol=1e-15, atol=0)
        # freud's wrap and ours agree on fractional coordinates (freud's box is centred on
        # the origin, and freud computes in single precision)
        x3 = np.column_stack([pos + [3 * L, -2 * L], np.zeros(len(r))])
        f = box.make_fractional(box.wrap(x3))[:, :2]
        s = np.linalg.solve(h, (pos + [3 * L, -2 * L]).T).T + 0.5
        np.testing.assert_allclose(f, s - np.floor(s), atol=1e-6)
        d_box = vf.describe(x3, r, box)
        d_mat = vf.describe(pos, r, h)
        np.testing.assert_allclose(d_box.e_d, d_mat.e_d, rtol=1e-9, atol=1e-13)
