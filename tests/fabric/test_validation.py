"""User errors of the fabric API: one DataError each, naming what is wrong."""

import numpy as np
import pytest
from fabric_helpers import packing

from voidfabric import DataError, Snapshot
from voidfabric.fabric import describe, tessellate

CELL = np.eye(2) * 4e-3
METHODS = ["fast", "qhull"]


@pytest.mark.parametrize("method", METHODS)
def test_centre_inside_larger_disk_names_the_particle(method):
    # particle 2 (R = 0.1 mm) sits 0.2 mm from particle 0 (R = 0.4 mm):
    # |P_2 - P_0|^2 = 0.04 < R_0^2 - R_2^2 = 0.15 (mm^2)
    pos = [[1e-3, 1e-3], [3e-3, 3e-3], [1.2e-3, 1e-3], [3e-3, 1e-3]]
    r = [0.4e-3, 0.3e-3, 0.1e-3, 0.3e-3]
    with pytest.raises(DataError, match=r"particle 2 .*outside its own power cell.*particle 0"):
        describe(pos, r, CELL, method=method, check=False)
    # with the plausibility checks (the default) the cause is named: a 75 % overlap
    with pytest.raises(DataError, match=r"particle 0 and particle 2 overlap by 0\.0003 = 300"):
        describe(pos, r, CELL, method=method)


@pytest.mark.parametrize("method", METHODS)
def test_centre_inside_larger_disk_across_the_boundary(method):
    # the offending neighbour is a periodic image (particle 0 near x = 0, particle 1 near x = L)
    pos = [[0.05e-3, 2e-3], [3.9e-3, 2e-3], [2e-3, 0.5e-3]]
    r = [0.4e-3, 0.1e-3, 0.3e-3]
    with pytest.raises(DataError, match=r"particle 1 "):
        tessellate(pos, r, CELL, method=method)


@pytest.mark.parametrize("method", METHODS)
def test_centre_inside_larger_disk_hidden_point(method):
    # a tiny disk deep inside a large one has an empty power cell: still named
    pos = [[2e-3, 2e-3], [2.01e-3, 2e-3], [0.5e-3, 0.5e-3]]
    r = [0.45e-3, 0.05e-3, 0.3e-3]
    with pytest.raises(DataError, match=r"particle 1 "):
        tessellate(pos, r, CELL, method=method)


def test_centre_on_the_edge_of_the_limit_is_accepted():
    # |P_i - P_j|^2 slightly above R_j^2 - R_i^2: the centre is just inside its cell
    rj, ri = 0.4e-3, 0.1e-3
    d = np.sqrt(rj**2 - ri**2) * 1.001
    pos = [[1e-3, 2e-3], [1e-3 + d, 2e-3], [3e-3, 3e-3]]
    t = tessellate(pos, [rj, ri, 0.3e-3], CELL)
    assert t.areas.sum() == pytest.approx(16e-6, rel=1e-12)


@pytest.mark.parametrize(
    "pos,r,cell,msg",
    [
        ([[0, 0], [1e-3, 1e-3]], [1e-4], CELL, "radii has shape"),
        ([[0, 0, 0, 0]], [1e-4], CELL, "positions have shape"),
        ([[0, 0, 0], [1e-3, 1e-3, 1e-4]], [1e-4, 1e-4], CELL, "z varies"),
        ([[np.nan, 0]], [1e-4], CELL, "non-finite"),
        ([[0, 0]], [-1e-4], CELL, "radius of particle 0"),
        ([[0, 0]], [1e-4], np.array([[1e-3, 2e-3], [1e-3, 2e-3]]), "singular"),
        ([[0, 0]], [1e-4], np.array([[0, 1e-3], [1e-3, 0]]), "left-handed"),
        (np.zeros((0, 2)), [], CELL, "no particles"),
    ],
)
def test_invalid_arrays(pos, r, cell, msg):
    with pytest.raises(DataError, match=msg):
        describe(pos, r, cell)


def test_unknown_method():
    with pytest.raises(DataError, match="unknown tessellation method 'voro'"):
        describe([[1e-3, 1e-3]], [1e-4], CELL, method="voro")


def test_snapshot_with_extra_arrays():
    snap = Snapshot(CELL, [[1e-3, 1e-3]], [1e-4])
    with pytest.raises(DataError, match="either a Snapshot"):
        describe(snap, [1e-4], CELL)
    with pytest.raises(DataError, match="all required"):
        describe([[1e-3, 1e-3]])


def test_snapshot_input_equals_arrays_and_outside_particles_are_wrapped():
    pos, r, cell = packing(0.7, 0.1, seed=2)
    d0 = describe(pos, r, cell)
    d1 = describe(Snapshot(cell, pos, r, source="file.json"))
    far = pos + np.array([5, -3]) @ cell.T  # every particle far outside the cell
    d2 = describe(far, r, cell)
    for d in (d1, d2):
        np.testing.assert_allclose(d.e_d, d0.e_d, rtol=1e-9, atol=1e-13)
        np.testing.assert_allclose(d.cell_areas, d0.cell_areas, rtol=1e-9)
    np.testing.assert_allclose(d2.tessellation.positions, d0.tessellation.positions, atol=1e-15)


def test_error_message_starts_with_the_source():
    snap = Snapshot(CELL, [[1e-3, 1e-3], [1.05e-3, 1e-3]], [0.4e-3, 0.1e-3], source="pack.json")
    with pytest.raises(DataError, match=r"^pack.json: particle 1 "):
        describe(snap, check=False)
    with pytest.raises(DataError, match=r"^pack.json: particle 0 and particle 1 overlap"):
        describe(snap)


def test_both_routes_name_the_same_first_particle():
    # particles 3 and 1 both sit inside larger disks: the lowest index is named, with the
    # nearest offending disk
    pos = [[1e-3, 1e-3], [1.1e-3, 1e-3], [3e-3, 3e-3], [3.05e-3, 3e-3]]
    r = [0.4e-3, 0.1e-3, 0.4e-3, 0.1e-3]
    msgs = []
    for method in METHODS:
        with pytest.raises(DataError) as exc:
            tessellate(pos, r, CELL, method=method)
        msgs.append(str(exc.value))
    assert msgs[0] == msgs[1] and "particle 1 " in msgs[0] and "particle 0 " in msgs[0]
