"""Files written by LAMMPS and Yade themselves (tests/io/fixtures, made by make_lammps.py and
make_yade.py), each checked against an independent computation of the descriptors."""

from __future__ import annotations

import gzip
import warnings
from pathlib import Path

import numpy as np
import pytest

from voidfabric.fabric import describe
from voidfabric.io import detect_format, iter_snapshots, read_snapshot
from voidfabric.io.lammps import PrecisionWarning

FIX = Path(__file__).parent / "fixtures"


def dump_frames(path: Path) -> list[dict]:
    """An independent, deliberately naive parse of a LAMMPS dump: every ITEM block as text."""
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt") as fh:
        lines = fh.read().splitlines()
    frames, k = [], 0
    while k < len(lines):
        frame = {}
        while not lines[k].startswith("ITEM: ATOMS"):
            item = lines[k][6:]
            if item.startswith("BOX BOUNDS"):
                frame["box"] = np.array([lines[k + j].split() for j in (1, 2, 3)], dtype=float)
                frame["flags"] = item
                k += 4
            else:
                frame[item] = lines[k + 1]
                k += 2
        cols = lines[k][12:].split()
        n = int(frame["NUMBER OF ATOMS"])
        table = np.array([ln.split() for ln in lines[k + 1:k + 1 + n]], dtype=float)
        frame["atoms"] = {c: table[:, j] for j, c in enumerate(cols)}
        frames.append(frame)
        k += 1 + n
    return frames


@pytest.mark.parametrize("name", ["lammps_custom.lammpstrj", "lammps_triclinic.lammpstrj.gz",
                                  "lammps_g.dump"])
def test_lammps_fixture_against_voro_plus_plus(name):
    path = FIX / name
    assert detect_format(path) == "lammps"
    ref = dump_frames(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PrecisionWarning)
        snaps = list(iter_snapshots(path))
    assert len(snaps) == len(ref) >= 2
    for snap, fr in zip(snaps, ref, strict=True):
        atoms = fr["atoms"]
        assert snap.metadata["timestep"] == int(fr["TIMESTEP"])
        if "TIME" in fr:
            assert snap.metadata["time"] == float(fr["TIME"])
        assert snap.metadata["ids"] == atoms["id"].astype(int).tolist()  # file order
        r = atoms["radius"] if "radius" in atoms else 0.5 * atoms["diameter"]
        np.testing.assert_array_equal(snap.radii, r)
        d = describe(snap)
        # LAMMPS's own radical Voronoi areas (voro++), same particles, same order
        # (in 2D voro++ reports the cell's volume: its area times the box's z extent)
        vor = atoms["c_vor[1]"] / (fr["box"][2, 1] - fr["box"][2, 0])
        digits = 1e-4 if name.endswith(".dump") else 1e-12
        np.testing.assert_allclose(d.cell_areas, vor, rtol=digits)
        # and the qhull reference route agrees with the fast route
        q = describe(snap, method="qhull")
        np.testing.assert_allclose(d.e_d, q.e_d, rtol=1e-9, atol=1e-12)
        assert np.sum(d.cell_areas) == pytest.approx(np.linalg.det(snap.cell), rel=1e-12)


def test_lammps_fixture_units_time_triclinic():
    s = read_snapshot(FIX / "lammps_custom.lammpstrj", frame=-1)
    assert s.metadata["units"] == "si" and s.metadata["timestep"] == 100
    t = read_snapshot(FIX / "lammps_triclinic.lammpstrj.gz")
    np.testing.assert_allclose(t.cell, [[6e-3, 1e-3], [0.0, 5e-3]], rtol=1e-15)
    with pytest.warns(PrecisionWarning, match="6 significant digits"):
        read_snapshot(FIX / "lammps_g.dump")


def test_lammps_sort_by_id():
    s = read_snapshot(FIX / "lammps_custom.lammpstrj", sort_by_id=True)
    u = read_snapshot(FIX / "lammps_custom.lammpstrj")
    assert s.metadata["ids"] == sorted(u.metadata["ids"]) != u.metadata["ids"]
    order = np.argsort(u.metadata["ids"])
    np.testing.assert_array_equal(s.positions, u.positions[order])
    np.testing.assert_allclose(describe(s).e_d, describe(u).e_d[order], rtol=1e-12, atol=1e-15)


TRUTH = np.load(FIX / "yade_truth.npz")


@pytest.mark.parametrize("name", ["yade_x_y_z_r.txt", "yade_x_y_z_r_matId.txt",
                                  "yade_id_x_y_z_r_matId.txt", "yade_x_y_z_r_attrs.txt",
                                  "yade_text.txt", "yade_vtk-spheres-00000000.vtk",
                                  "yade_spherepack.txt"])
def test_yade_fixture_against_exact_values(name):
    path = FIX / name
    ortho = "spherepack" in name
    cell = TRUTH["cell_ortho"] if ortho else TRUTH["cell"]
    needs_cell = name in ("yade_x_y_z_r_attrs.txt", "yade_text.txt")
    with pytest.warns(PrecisionWarning):  # Yade writes %g
        s = read_snapshot(path, cell=cell if needs_cell else None)
    np.testing.assert_allclose(s.cell, cell, rtol=1e-12)
    pos = TRUTH["positions_ortho"] if ortho else TRUTH["positions"]
    # the file's positions are the exact ones to Yade's 6 digits, up to a periodic image
    ds = np.linalg.solve(cell, (s.positions - pos).T).T
    np.testing.assert_allclose(ds - np.round(ds), 0, atol=2e-6)
    np.testing.assert_allclose(s.radii, TRUTH["radii"], rtol=1e-5)
    if "id_" in name:
        assert s.metadata["ids"] == TRUTH["ids"].tolist()  # 4, 17, 30 erased: ids with gaps
    if "attrs" in name:
        assert s.metadata["extra_columns"]["bodyId"] == TRUTH["ids"].tolist()
    # descriptors of the file against the qhull reference on the exact float64 positions:
    # equal to what 6 digits allow
    d = describe(s)
    ref = describe(pos, TRUTH["radii"], cell, method="qhull")
    np.testing.assert_allclose(d.cell_areas, ref.cell_areas, rtol=1e-4)
    np.testing.assert_allclose(d.e_d, ref.e_d, atol=2e-4)
    assert d.E_d == pytest.approx(ref.E_d, abs=2e-5)


def test_yade_plain_export_needs_a_cell():
    from voidfabric.errors import DataError

    with pytest.raises(DataError, match="no periodic cell"), warnings.catch_warnings():
        warnings.simplefilter("ignore", PrecisionWarning)
        read_snapshot(FIX / "yade_text.txt")
