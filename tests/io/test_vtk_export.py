"""export-vtk read back with the vtk package itself (optional extra; skipped without it)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from voidfabric.cli import main
from voidfabric.fabric import describe
from voidfabric.io import iter_snapshots, read_snapshot

vtk = pytest.importorskip("vtk")
from vtk.util.numpy_support import vtk_to_numpy  # noqa: E402

pytestmark = pytest.mark.optional
FIX = Path(__file__).parent / "fixtures"


def _read(path: Path):
    r = vtk.vtkXMLPolyDataReader()
    r.SetFileName(str(path))
    r.Update()
    out = r.GetOutput()
    assert out.GetNumberOfPoints() > 0, path
    return out


def _point_array(pd, name):
    arr = pd.GetPointData().GetArray(name)
    assert arr is not None, name
    return vtk_to_numpy(arr)


def test_trajectory_export_reads_back(tmp_path, capsys):
    src = FIX / "lammps_custom.lammpstrj"
    dest = tmp_path / "vtk"
    assert main(["export-vtk", str(src), "--out", str(dest)]) == 0
    snaps = list(iter_snapshots(src))
    pvd = ET.parse(dest / "snapshots.pvd").getroot()
    sets = pvd.find("Collection").findall("DataSet")
    assert [float(s.get("timestep")) for s in sets] == [s.metadata["time"] for s in snaps]
    for ds, snap in zip(sets, snaps, strict=True):
        d = describe(snap)
        pd = _read(dest / ds.get("file"))
        n = snap.n
        pts = vtk_to_numpy(pd.GetPoints().GetData())[:n]
        np.testing.assert_array_equal(pts[:, :2], snap.positions)
        np.testing.assert_array_equal(_point_array(pd, "id")[:n], snap.metadata["ids"])
        np.testing.assert_array_equal(_point_array(pd, "e_d")[:n], d.e_d)
        np.testing.assert_array_equal(_point_array(pd, "cell_area")[:n], d.cell_areas)
        np.testing.assert_array_equal(_point_array(pd, "radius")[:n], snap.radii)
        # the power cells: N polygons whose areas (computed by vtk) are the cell areas
        cells = _read(dest / ds.get("file").replace(".vtp", "_cells.vtp"))
        assert cells.GetNumberOfPolys() == n
        areas = np.array([vtk.vtkPolygon.ComputeArea(cells.GetCell(i).GetPoints(),
                                                     cells.GetCell(i).GetNumberOfPoints(),
                                                     list(range(cells.GetCell(i)
                                                                .GetNumberOfPoints())),
                                                     [0.0, 0.0, 0.0])
                          for i in range(n)])
        np.testing.assert_allclose(areas, d.cell_areas, rtol=1e-9)
        cid = vtk_to_numpy(cells.GetCellData().GetArray("id"))
        np.testing.assert_array_equal(cid, snap.metadata["ids"])
        # the cell outline: 0, a, a + b, b
        box = _read(dest / ds.get("file").replace(".vtp", "_box.vtp"))
        bp = vtk_to_numpy(box.GetPoints().GetData())[:, :2]
        h = snap.cell
        np.testing.assert_allclose(bp, [[0, 0], h[:, 0], h[:, 0] + h[:, 1], h[:, 1]],
                                   rtol=1e-15)
        assert box.GetNumberOfLines() == 1


def test_single_file_and_sort_by_id(tmp_path):
    src = FIX / "lammps_triclinic.lammpstrj.gz"
    dest = tmp_path / "one"
    assert main(["export-vtk", str(src), "--first-frame", "--sort-by-id", "--out",
                 str(dest)]) == 0
    files = sorted(p.name for p in dest.glob("*.vtp"))
    assert files == ["lammps_triclinic.vtp", "lammps_triclinic_box.vtp",
                     "lammps_triclinic_cells.vtp"]
    snap = read_snapshot(src, sort_by_id=True)
    pd = _read(dest / "lammps_triclinic.vtp")
    ids = _point_array(pd, "id")[:snap.n]
    assert ids.tolist() == sorted(ids.tolist()) == snap.metadata["ids"]


def test_run_folder_export_has_fabric(tmp_path):
    from voidfabric.protocols.writers import SERIES_COLUMNS
    from voidfabric.store import RunWriter

    snap = read_snapshot(FIX / "lammps_custom.lammpstrj")
    w = RunWriter.create(tmp_path / "run", {"name": "x"}, SERIES_COLUMNS)
    w.append_records([{"t": 0.0, "step": 0}])
    w.add_snapshot(snap, step=0, t=0.0, gamma=0.0, reason="consolidated", record=0)
    w.set_status("finished", "test")
    if hasattr(w, "close"):  # the run folder lock (store) releases on close
        w.close()
    assert main(["export-vtk", str(tmp_path / "run")]) == 0
    dest = tmp_path / "run" / "vtk"
    pd = _read(dest / "snap_00000.vtp")
    d = describe(snap)
    np.testing.assert_allclose(_point_array(pd, "e_d")[:snap.n], d.e_d, rtol=1e-12)
    assert (dest / "cells.pvd").exists() and (dest / "box.pvd").exists()


def test_legacy_vtk_reads_back_and_round_trips(tmp_path):
    from voidfabric.io.vtk import write_vtk

    snap = read_snapshot(FIX / "lammps_custom.lammpstrj")
    d = describe(snap)
    path = tmp_path / "p.vtk"
    write_vtk(snap, path, d)
    r = vtk.vtkPolyDataReader()
    r.SetFileName(str(path))
    r.ReadAllScalarsOn()  # the legacy reader keeps only the first SCALARS otherwise
    r.ReadAllVectorsOn()
    r.Update()
    pd = r.GetOutput()
    np.testing.assert_allclose(_point_array(pd, "e_d")[:snap.n], d.e_d, rtol=1e-15)
    # and the package reads its own legacy export back (vtk format)
    back = read_snapshot(path)
    np.testing.assert_array_equal(back.positions, snap.positions)
    np.testing.assert_array_equal(back.radii, snap.radii)
    assert back.metadata["ids"] == snap.metadata["ids"]
