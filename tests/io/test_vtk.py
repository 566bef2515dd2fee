"""ParaView export, checked by parsing the files back."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from voidfabric import Snapshot
from voidfabric.io.vtk import write_vtk


def _snapshot(contacts: bool = True) -> Snapshot:
    cell = np.array([[1.0, 0.25], [0.0, 1.0]])
    pos = np.array([[0.3, 0.5], [0.7, 0.5], [0.95, 0.5]])
    kw = {}
    if contacts:
        # 0-1 inside the cell; 2 touches 0 across the right boundary (image of 0 at +a1)
        kw = dict(contacts=[[0, 1], [2, 0]], contact_shifts=[[0, 0], [1, 0]],
                  contact_forces=[[-2.0, 0.0], [-3.0, 4.0]])
    return Snapshot(cell, pos, [0.2, 0.2, 0.15], velocities=[[1, 2], [3, 4], [5, 6]],
                    angular_velocities=[0.5, 0.0, -0.5], **kw)


def _parse_legacy(path):
    tok = path.read_text().split("\n")
    assert tok[0].startswith("# vtk DataFile Version")
    assert tok[2] == "ASCII" and tok[3] == "DATASET POLYDATA"
    words = " ".join(tok[4:]).split()
    out = {"point_data": {}, "cell_data": {}}
    k = 0
    section = None
    while k < len(words):
        w = words[k]
        if w == "FIELD":
            nfield = int(words[k + 2])
            k += 3
            for _ in range(nfield):
                name, nc, nt = words[k], int(words[k + 1]), int(words[k + 2])
                out[name] = np.array(words[k + 4:k + 4 + nc * nt], dtype=float)
                k += 4 + nc * nt
        elif w == "POINTS":
            n = int(words[k + 1])
            out["points"] = np.array(words[k + 3:k + 3 + 3 * n], dtype=float).reshape(n, 3)
            k += 3 + 3 * n
        elif w == "LINES":
            m, size = int(words[k + 1]), int(words[k + 2])
            arr = np.array(words[k + 3:k + 3 + size], dtype=int).reshape(m, 3)
            assert np.all(arr[:, 0] == 2)
            out["lines"] = arr[:, 1:]
            k += 3 + size
        elif w in ("POINT_DATA", "CELL_DATA"):
            section = "point_data" if w == "POINT_DATA" else "cell_data"
            count = int(words[k + 1])
            k += 2
        elif w == "SCALARS":
            name = words[k + 1]
            assert words[k + 4:k + 6] == ["LOOKUP_TABLE", "default"]
            out[section][name] = np.array(words[k + 6:k + 6 + count], dtype=float)
            k += 6 + count
        elif w == "VECTORS":
            name = words[k + 1]
            out[section][name] = np.array(words[k + 3:k + 3 + 3 * count],
                                          dtype=float).reshape(count, 3)
            k += 3 + 3 * count
        else:
            raise AssertionError(f"unexpected token {w!r}")
    return out


def _parse_vtp(path):
    root = ET.parse(path).getroot()
    assert root.get("type") == "PolyData"
    piece = root.find("PolyData/Piece")

    def arr(el):
        nc = int(el.get("NumberOfComponents", "1"))
        a = np.array(el.text.split(), dtype=float)
        return a.reshape(-1, nc) if nc > 1 else a

    out = {"points": arr(piece.find("Points/DataArray")),
           "cell": arr(root.find("PolyData/FieldData/DataArray")).ravel(),
           "point_data": {e.get("Name"): arr(e) for e in piece.findall("PointData/DataArray")},
           "cell_data": {e.get("Name"): arr(e) for e in piece.findall("CellData/DataArray")}}
    lines = {e.get("Name"): arr(e) for e in piece.findall("Lines/DataArray")}
    assert int(piece.get("NumberOfPoints")) == len(out["points"])
    m = int(piece.get("NumberOfLines"))
    np.testing.assert_array_equal(lines["offsets"], 2 * np.arange(1, m + 1))
    out["lines"] = lines["connectivity"].astype(int).reshape(m, 2)
    return out


@pytest.mark.parametrize(("suffix", "parse"), [(".vtk", _parse_legacy), (".vtp", _parse_vtp)])
def test_vtk_roundtrip(tmp_path, suffix, parse):
    snap = _snapshot()
    path = tmp_path / ("snap" + suffix)
    write_vtk(snap, path)
    g = parse(path)
    pts = g["points"]
    assert pts.shape == (4, 3)  # 3 particles + 1 ghost for the boundary-crossing contact
    np.testing.assert_array_equal(pts[:3, :2], snap.positions)
    np.testing.assert_array_equal(pts[:, 2], 0.0)
    np.testing.assert_allclose(pts[3, :2], snap.positions[0] + snap.cell[:, 0])
    np.testing.assert_array_equal(g["lines"], [[0, 1], [2, 3]])
    pd, cd = g["point_data"], g["cell_data"]
    np.testing.assert_array_equal(pd["radius"], [0.2, 0.2, 0.15, 0.2])
    np.testing.assert_array_equal(pd["velocity"][:3, :2], snap.velocities)
    np.testing.assert_array_equal(pd["angular_velocity"], [0.5, 0.0, -0.5, 0.5])
    np.testing.assert_array_equal(pd["particle_id"], [0, 1, 2, 0])
    np.testing.assert_array_equal(pd["ghost"], [0, 0, 0, 1])
    np.testing.assert_allclose(cd["force_magnitude"], [2.0, 5.0])
    np.testing.assert_allclose(cd["force"][:, :2], snap.contact_forces)
    # contact 0: branch 0 -> 1 along +x, force on 0 along -x: compression 2 N, no shear
    np.testing.assert_allclose(cd["normal_force"][0], 2.0)
    np.testing.assert_allclose(cd["tangential_force"][0], 0.0, atol=1e-12)
    # contact 1: branch along +x (to the image of 0), force (-3, 4): 3 N normal, 4 N tangential
    np.testing.assert_allclose(cd["normal_force"][1], 3.0)
    np.testing.assert_allclose(cd["tangential_force"][1], 4.0)
    np.testing.assert_array_equal(g["cell"], [1.0, 0.25, 0.0, 1.0])


@pytest.mark.parametrize(("suffix", "parse"), [(".vtk", _parse_legacy), (".vtp", _parse_vtp)])
def test_vtk_without_contacts(tmp_path, suffix, parse):
    snap = _snapshot(contacts=False)
    path = tmp_path / ("bare" + suffix)
    write_vtk(snap, path)
    g = parse(path)
    assert g["points"].shape == (3, 3)
    assert g.get("lines") is None or len(g["lines"]) == 0
    assert g["cell_data"] == {}
    np.testing.assert_array_equal(g["point_data"]["radius"], snap.radii)
