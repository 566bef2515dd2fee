"""Yade's text formats read by their own description (export.py, SpherePack::toFile)."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from voidfabric.errors import DataError
from voidfabric.io import detect_format, read_snapshot
from voidfabric.io.lammps import PrecisionWarning

CELL = np.array([[4e-3, 0.0], [0.0, 3e-3]])
POS = np.array([[1e-3, 1e-3], [3e-3, 1e-3], [2e-3, 2.2e-3]])
R = [0.3e-3, 0.35e-3, 0.4e-3]


def _rows(fmt: str, z: np.ndarray, ids=(4, 9, 2)) -> list[str]:
    out = []
    for k, (p, r) in enumerate(zip(POS, R, strict=True)):
        x, y, zz = repr(float(p[0])), repr(float(p[1])), repr(float(z[k]))
        cols = {"x_y_z_r": [x, y, zz, repr(r)], "x_y_z_r_matId": [x, y, zz, repr(r), "0"],
                "id_x_y_z_r_matId": [str(ids[k]), x, y, zz, repr(r), "1"],
                "x_y_z_r_clumpId": [x, y, zz, repr(r), "7"],
                "x_y_z_r_attrs": [x, y, zz, repr(r), "1.5", "2.5"]}[fmt]
        out.append("\t".join(cols))
    return out


@pytest.mark.parametrize("fmt", ["x_y_z_r", "x_y_z_r_matId", "id_x_y_z_r_matId",
                                 "x_y_z_r_clumpId", "x_y_z_r_attrs"])
def test_every_textext_format(tmp_path, fmt):
    z = np.full(3, 2.5e-3)  # the layer at z = Lz/2: a reader that took r from z would fail here
    head = [f"#format {fmt}", "# hSize 0.004 0 0 0 0.003 0 0 0 0.005"]
    if fmt == "x_y_z_r_attrs":
        head.append("# x y z r mass volume")
    p = tmp_path / "e.txt"
    p.write_text("\n".join(head + _rows(fmt, z)) + "\n")
    assert detect_format(p) == "yade"
    s = read_snapshot(p)
    np.testing.assert_array_equal(s.positions, POS)
    np.testing.assert_array_equal(s.radii, R)
    np.testing.assert_array_equal(s.cell, CELL)
    if fmt.startswith("id_"):
        assert s.metadata["ids"] == [4, 9, 2]
        assert read_snapshot(p, sort_by_id=True).metadata["ids"] == [2, 4, 9]
        np.testing.assert_array_equal(read_snapshot(p, sort_by_id=True).radii,
                                      np.array(R)[[2, 0, 1]])
    if fmt == "x_y_z_r_attrs":
        assert s.metadata["extra_columns"] == {"mass": [1.5] * 3, "volume": [2.5] * 3}


def test_spherepack_save(tmp_path):
    p = tmp_path / "sp.txt"
    rows = [f"{x!r} {y!r} 0.0005 {r!r} -1" for (x, y), r in zip(POS.tolist(), R, strict=True)]
    p.write_text("##PERIODIC:: 0.004 0.003 0.001\n" + "\n".join(rows) + "\n")
    s = read_snapshot(p)
    np.testing.assert_array_equal(s.cell, CELL)
    np.testing.assert_array_equal(s.positions, POS)
    assert s.metadata["extra_columns"]["clumpId"] == [-1.0] * 3


def test_xz_layer_needs_the_plane(tmp_path):
    # the same layer in the x-z plane of a 3D cell (y constant)
    p = tmp_path / "xz.txt"
    rows = [f"{x!r}\t0.0025\t{y!r}\t{r!r}" for (x, y), r in zip(POS.tolist(), R, strict=True)]
    p.write_text("#format x_y_z_r\n# hSize 0.004 0 0 0 0.005 0 0 0 0.003\n" + "\n".join(rows)
                 + "\n")
    with pytest.raises(DataError, match="x varies|z varies|y varies"):
        read_snapshot(p)
    s = read_snapshot(p, plane="xz")
    np.testing.assert_array_equal(s.positions, POS)
    np.testing.assert_array_equal(s.cell, CELL)


def test_varying_z_refused_without_plane(tmp_path):
    p = tmp_path / "z.txt"
    p.write_text("\n".join(["#format x_y_z_r", "# hSize 0.004 0 0 0 0.003 0 0 0 0.005"]
                           + _rows("x_y_z_r", np.array([1e-3, 2e-3, 3e-3]))) + "\n")
    with pytest.raises(DataError, match="z varies.*plane"):
        read_snapshot(p)
    np.testing.assert_array_equal(read_snapshot(p, plane="xy").positions, POS)


@pytest.mark.parametrize(("fmt", "msg"), [("jointedPM", "no radius"),
                                          ("liggghts_in", "LIGGGHTS"),
                                          ("x_y_z", "unknown Yade #format")])
def test_refused_formats(tmp_path, fmt, msg):
    p = tmp_path / "f.txt"
    p.write_text(f"#format {fmt}\n1 2 3 4 5\n")
    with pytest.raises(DataError, match=msg):
        read_snapshot(p, format="yade", cell=CELL)


def test_attrs_without_column_names(tmp_path):
    p = tmp_path / "a.txt"
    p.write_text("#format x_y_z_r_attrs\n" + "\n".join(_rows("x_y_z_r_attrs", np.zeros(3))))
    with pytest.raises(DataError, match="x y z r NAME"):
        read_snapshot(p, cell=CELL)


def test_g_format_warns(tmp_path):
    p = tmp_path / "g.txt"
    rows = [f"{x:g}\t{y:g}\t0\t{r:g}" for (x, y), r in zip(POS.tolist() * 1, R, strict=True)]
    p.write_text("#format x_y_z_r\n" + "\n".join(rows) + "\n")
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        read_snapshot(p, cell=CELL)
    # these short numbers are exact, but the file cannot say so: the warning is about digits
    assert any(issubclass(w.category, PrecisionWarning) for w in got)


def test_own_legacy_vtk_with_contacts_reads_back(tmp_path):
    """The package's legacy VTK export of a packing with contacts (cell data after the point
    data) reads back: the per-contact SCALARS are counted by CELL_DATA, not by the points."""
    from voidfabric.dem import Simulation
    from voidfabric.io.vtk import write_vtk
    from voidfabric.testing.packings import dense_packing

    sim = Simulation(dense_packing(40, seed=2), threads=1)
    full = sim.to_snapshot()
    assert full.contacts is not None and len(full.contacts) > 5
    # fewer contacts than points, so reading a contact array with the point count fails
    snap = dataclasses.replace(full, contacts=full.contacts[:5],
                               contact_shifts=full.contact_shifts[:5],
                               contact_forces=full.contact_forces[:5])
    path = tmp_path / "own.vtk"
    write_vtk(snap, path)
    text = path.read_text()
    assert "CELL_DATA" in text and text.index("CELL_DATA") > text.index("POINT_DATA")
    back = read_snapshot(path)
    assert back.n == snap.n
    np.testing.assert_array_equal(back.positions, snap.positions)
    np.testing.assert_array_equal(back.radii, snap.radii)


def test_vtk_negative_data_count_is_located(tmp_path):
    path = tmp_path / "bad.vtk"
    path.write_text("# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\nPOINTS 1 double\n"
                    "0.001 0.001 0\nPOINT_DATA -1\nSCALARS radius double 1\n"
                    "LOOKUP_TABLE default\n0.0003\n")
    with pytest.raises(DataError, match=r"bad.vtk:7: count -1 is negative"):
        read_snapshot(path, cell=CELL)


@pytest.mark.parametrize("points, message", [("x", "count 'x' is not an integer"),
                                             ("-2", "count -2 is negative"),
                                             ("", "a count is missing")])
def test_vtk_bad_points_count_is_located(tmp_path, points, message):
    path = tmp_path / "badp.vtk"
    path.write_text("# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\n"
                    f"POINTS {points}\n0.001 0.001 0\n")
    with pytest.raises(DataError, match=rf"badp.vtk:5: {message}"):
        read_snapshot(path, cell=CELL)
