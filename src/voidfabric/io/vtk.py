"""ParaView export of a snapshot: VTK PolyData, hand-written (no VTK dependency).

``write_vtk(snapshot, path)`` writes legacy ASCII VTK (``.vtk``) or XML PolyData (``.vtp``):

* points: the particle centres (z = 0), followed by one *ghost* point per contact that
  crosses the periodic boundary (the image x_j + H n of its second particle), so that
  every contact line has its true length and direction;
* point data: ``radius`` (m), ``velocity`` (m/s, 3 components, z = 0) and
  ``angular_velocity`` (rad/s) where the snapshot has them, ``particle_id`` (the particle
  a point belongs to, 0-based) and ``ghost`` (1 for ghost points);
* lines: one per contact, i -> j (or its ghost);
* cell data (per contact): ``force`` (N, force on i from j, 3 components),
  ``force_magnitude`` (N), ``normal_force`` (N, compression positive) and
  ``tangential_force`` (N), where the snapshot has contact forces;
* field data: ``cell``, the matrix H row by row (h11 h12 h21 h22, m).

With a :class:`~voidfabric.fabric.Description` (``description=``) the particle points also carry
``e_d``, ``theta_d`` (rad; NaN where undefined), ``e_L``, ``cell_area`` (m^2), and the
orientation line ``director`` = e_d (cos theta_d, sin theta_d, 0); every particle point
carries ``id``, the input id (``metadata["ids"]``, else the 0-based index).

:func:`write_cells_vtk` writes the power cells as polygons (cell data ``id``, ``e_d``,
``theta_d``, ``e_L``, ``cell_area``), each around its particle's wrapped centre (so cells of
particles near the boundary reach outside the parallelogram), :func:`write_box_vtk` the
periodic cell's outline (a closed line through 0, a, a + b, b), and :func:`write_pvd` a
ParaView time series (``.pvd``) over such files. :func:`export_frame` writes all three.

In ParaView, draw the particles with a Glyph filter (sphere, scale by ``radius``, factor 2 for
the diameter) or the Point Gaussian representation, the contacts coloured by
``force_magnitude`` with a Tube filter, the cells coloured by ``e_d``.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ..errors import DataError
from ..snapshot import Snapshot
from ._common import PathLike

__all__ = ["export_frame", "vtk_geometry", "write_box_vtk", "write_cells_vtk", "write_pvd",
           "write_vtk"]


def _input_ids(snapshot: Snapshot) -> np.ndarray:
    ids = snapshot.metadata.get("ids") if isinstance(snapshot.metadata, dict) else None
    if ids is None or len(ids) != snapshot.n:
        return np.arange(snapshot.n, dtype=np.int64)
    return np.asarray(ids, dtype=np.int64)


def vtk_geometry(snapshot: Snapshot, description=None) -> dict[str, np.ndarray]:
    """The arrays written by :func:`write_vtk` (points, lines, point and cell data)."""
    n = snapshot.n
    x = snapshot.positions
    pts = [x]
    pid = [np.arange(n)]
    lines = np.zeros((0, 2), dtype=np.int64)
    out: dict[str, np.ndarray] = {}
    if snapshot.contacts is not None and len(snapshot.contacts):
        c = snapshot.contacts
        shifts = snapshot.contact_shifts
        crossing = np.any(shifts != 0, axis=1)
        ghost_pos = x[c[crossing, 1]] + shifts[crossing] @ snapshot.cell.T
        ghost_index = n + np.arange(int(crossing.sum()))
        end = c[:, 1].copy()
        end[crossing] = ghost_index
        lines = np.column_stack([c[:, 0], end]).astype(np.int64)
        pts.append(ghost_pos)
        pid.append(c[crossing, 1])
        if snapshot.contact_forces is not None:
            f = snapshot.contact_forces
            branch = np.vstack(pts)[end] - x[c[:, 0]]
            length = np.linalg.norm(branch, axis=1)
            nrm = np.divide(branch, length[:, None], out=np.zeros_like(branch),
                            where=length[:, None] > 0)
            fn = np.einsum("ij,ij->i", f, nrm)
            out["force"] = np.column_stack([f, np.zeros(len(f))])
            out["force_magnitude"] = np.linalg.norm(f, axis=1)
            out["normal_force"] = -fn  # force on i from j points away from j when compressive
            out["tangential_force"] = np.linalg.norm(f - fn[:, None] * nrm, axis=1)
    points = np.vstack(pts)
    particle_id = np.concatenate(pid).astype(np.int64)
    point_data: dict[str, np.ndarray] = {"radius": snapshot.radii[particle_id]}
    if snapshot.velocities is not None:
        v = snapshot.velocities[particle_id]
        point_data["velocity"] = np.column_stack([v, np.zeros(len(v))])
    if snapshot.angular_velocities is not None:
        point_data["angular_velocity"] = snapshot.angular_velocities[particle_id]
    point_data["particle_id"] = particle_id
    point_data["id"] = _input_ids(snapshot)[particle_id]
    point_data["ghost"] = (np.arange(len(points)) >= n).astype(np.int64)
    if description is not None:
        d = description
        if d.n != n:
            raise DataError(f"{snapshot.source}: the description has {d.n} particles, the "
                            f"snapshot {n}")
        point_data["e_d"] = d.e_d[particle_id]
        point_data["theta_d"] = d.theta_d[particle_id]
        point_data["e_L"] = d.e_L[particle_id]
        point_data["cell_area"] = d.cell_areas[particle_id]
        th = np.nan_to_num(d.theta_d, nan=0.0)
        vec = np.column_stack([d.e_d * np.cos(th), d.e_d * np.sin(th), np.zeros(n)])
        point_data["director"] = vec[particle_id]
    return {"points": np.column_stack([points, np.zeros(len(points))]), "lines": lines,
            "point_data": point_data, "cell_data": out,
            "cell": snapshot.cell.reshape(-1)}


def _fmt(a: np.ndarray) -> str:
    a = np.asarray(a)
    if a.dtype.kind in "iub":
        return " ".join(str(int(v)) for v in a.ravel())
    return " ".join(repr(float(v)) if np.isfinite(v) else "nan" for v in a.ravel())


def _rows(a: np.ndarray) -> str:
    a = np.asarray(a)
    if a.ndim == 1:
        a = a[:, None]
    return "\n".join(_fmt(row) for row in a)


def _legacy(g: dict, title: str) -> str:
    pts, lines = g["points"], g["lines"]
    out = ["# vtk DataFile Version 3.0", title[:255].replace("\n", " "), "ASCII",
           "DATASET POLYDATA", "FIELD FieldData 1", "cell 4 1 double", _fmt(g["cell"]),
           f"POINTS {len(pts)} double", _rows(pts)]
    if len(lines):
        out += [f"LINES {len(lines)} {3 * len(lines)}",
                "\n".join(f"2 {a} {b}" for a, b in lines)]
    out.append(f"POINT_DATA {len(pts)}")
    for name, arr in g["point_data"].items():
        out += _legacy_array(name, arr)
    if len(lines) and g["cell_data"]:
        out.append(f"CELL_DATA {len(lines)}")
        for name, arr in g["cell_data"].items():
            out += _legacy_array(name, arr)
    return "\n".join(out) + "\n"


def _legacy_array(name: str, arr: np.ndarray) -> list[str]:
    kind = "int" if arr.dtype.kind in "iub" else "double"
    if arr.ndim == 2:
        return [f"VECTORS {name} {kind}", _rows(arr)]
    if kind == "double" and not np.all(np.isfinite(arr)):
        arr = np.where(np.isfinite(arr), arr, np.nan)
    return [f"SCALARS {name} {kind} 1", "LOOKUP_TABLE default", _rows(arr)]


def _xml_array(name: str | None, arr: np.ndarray, indent: str) -> str:
    kind = "Int64" if arr.dtype.kind in "iub" else "Float64"
    comps = arr.shape[1] if arr.ndim == 2 else 1
    attr = f' Name={quoteattr(name)}' if name else ""
    return (f'{indent}<DataArray type="{kind}"{attr} NumberOfComponents="{comps}" '
            f'format="ascii">\n{indent}  {_fmt(arr)}\n{indent}</DataArray>')


def _xml(g: dict, title: str) -> str:
    pts, lines = g["points"], g["lines"]
    pd, cd = g["point_data"], g["cell_data"]
    vec_p = ' Vectors="velocity"' if "velocity" in pd else ""
    out = ['<?xml version="1.0"?>',
           f"<!-- {title.replace('--', '- -')} -->",
           '<VTKFile type="PolyData" version="0.1" byte_order="LittleEndian">',
           "  <PolyData>",
           "    <FieldData>",
           f'      <DataArray type="Float64" Name="cell" NumberOfTuples="1" '
           f'NumberOfComponents="4" format="ascii">\n        {_fmt(g["cell"])}\n'
           "      </DataArray>",
           "    </FieldData>",
           f'    <Piece NumberOfPoints="{len(pts)}" NumberOfVerts="0" '
           f'NumberOfLines="{len(lines)}" NumberOfStrips="0" NumberOfPolys="0">',
           f'      <PointData Scalars="radius"{vec_p}>']
    out += [_xml_array(k, v, "        ") for k, v in pd.items()]
    out.append("      </PointData>")
    if len(lines) and cd:
        out.append('      <CellData Scalars="force_magnitude" Vectors="force">')
        out += [_xml_array(k, v, "        ") for k, v in cd.items()]
        out.append("      </CellData>")
    out += ["      <Points>", _xml_array(None, pts, "        "), "      </Points>",
            "      <Lines>",
            _xml_array("connectivity", lines.reshape(-1).astype(np.int64), "        "),
            _xml_array("offsets", 2 * np.arange(1, len(lines) + 1, dtype=np.int64),
                       "        "),
            "      </Lines>", "    </Piece>", "  </PolyData>", "</VTKFile>"]
    return "\n".join(out) + "\n"


def _write(path: PathLike, text: str) -> None:
    try:
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)
    except OSError as exc:
        raise DataError(f"{path}: cannot write ({exc.strerror or exc})") from None


def write_vtk(snapshot: Snapshot, path: PathLike, description=None) -> None:
    """Write ``snapshot`` for ParaView: ``.vtp`` gives XML PolyData, anything else legacy VTK.

    See the module docstring for the arrays written (``description``: the fabric arrays).
    """
    g = vtk_geometry(snapshot, description)
    title = f"voidfabric snapshot {snapshot.source}, N={snapshot.n}, SI units"
    _write(path, _xml(g, title) if Path(path).suffix.lower() == ".vtp" else _legacy(g, title))


def _polydata(points: np.ndarray, kind: str, connectivity: np.ndarray, offsets: np.ndarray,
              cell_data: dict[str, np.ndarray], title: str) -> str:
    """XML PolyData with one kind of cells ("Lines" or "Polys")."""
    pts = np.column_stack([points, np.zeros(len(points))])
    counts = {"Verts": 0, "Lines": 0, "Strips": 0, "Polys": 0}
    counts[kind] = len(offsets)
    out = ['<?xml version="1.0"?>', f"<!-- {title.replace('--', '- -')} -->",
           '<VTKFile type="PolyData" version="0.1" byte_order="LittleEndian">', "  <PolyData>",
           f'    <Piece NumberOfPoints="{len(pts)}" NumberOfVerts="0" '
           f'NumberOfLines="{counts["Lines"]}" NumberOfStrips="0" '
           f'NumberOfPolys="{counts["Polys"]}">']
    if cell_data:
        first = next(iter(cell_data))
        out.append(f'      <CellData Scalars="{first}">')
        out += [_xml_array(k, v, "        ") for k, v in cell_data.items()]
        out.append("      </CellData>")
    out += ["      <Points>", _xml_array(None, pts, "        "), "      </Points>",
            f"      <{kind}>",
            _xml_array("connectivity", connectivity.astype(np.int64), "        "),
            _xml_array("offsets", offsets.astype(np.int64), "        "),
            f"      </{kind}>", "    </Piece>", "  </PolyData>", "</VTKFile>"]
    return "\n".join(out) + "\n"


def write_cells_vtk(description, path: PathLike, ids: np.ndarray | None = None) -> None:
    """The power cells of ``description`` as XML PolyData polygons (m), with cell data
    ``id`` (``ids``, else the 0-based index), ``e_d``, ``theta_d`` (rad), ``e_L`` and
    ``cell_area`` (m^2)."""
    t = description.tessellation
    n = t.n
    ids = np.arange(n, dtype=np.int64) if ids is None else np.asarray(ids, dtype=np.int64)
    data = {"e_d": description.e_d, "theta_d": description.theta_d, "e_L": description.e_L,
            "cell_area": description.cell_areas, "id": ids}
    _write(path, _polydata(t.vertices, "Polys", np.arange(len(t.vertices)), t.offsets[1:],
                           data, f"voidfabric power cells, N={n}, SI units"))


def write_box_vtk(cell: np.ndarray, path: PathLike) -> None:
    """The periodic cell's outline (closed polyline 0, a, a + b, b; m) as XML PolyData."""
    h = np.asarray(cell, dtype=float)
    a, b = h[:, 0], h[:, 1]
    pts = np.array([[0.0, 0.0], a, a + b, b])
    _write(path, _polydata(pts, "Lines", np.array([0, 1, 2, 3, 0]), np.array([5]), {},
                           "voidfabric periodic cell outline, SI units"))


def write_pvd(entries: list[tuple[float, str]], path: PathLike) -> None:
    """A ParaView collection: ``entries`` of (time, file name relative to ``path``)."""
    pvd = ['<?xml version="1.0"?>',
           '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
           "  <Collection>"]
    for k, (t, name) in enumerate(entries):
        pvd.append(f'    <DataSet timestep="{t:.17g}" part="0" file={quoteattr(name)} '
                   f'name="{k}"/>')
    pvd += ["  </Collection>", "</VTKFile>"]
    _write(path, "\n".join(pvd) + "\n")


def export_frame(snapshot: Snapshot, folder: PathLike, label: str, description=None
                 ) -> dict[str, str]:
    """Write ``LABEL.vtp`` (particles), ``LABEL_cells.vtp`` (power cells; with a description)
    and ``LABEL_box.vtp`` (cell outline) into ``folder``; return kind -> file name."""
    folder = Path(folder)
    names = {"particles": f"{label}.vtp", "box": f"{label}_box.vtp"}
    write_vtk(snapshot, folder / names["particles"], description)
    write_box_vtk(snapshot.cell, folder / names["box"])
    if description is not None:
        names["cells"] = f"{label}_cells.vtp"
        write_cells_vtk(description, folder / names["cells"], _input_ids(snapshot))
    return names
