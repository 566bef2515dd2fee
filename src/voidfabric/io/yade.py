"""Yade's sphere files: ``yade.export.textExt`` / ``text``, ``textClumps``, ``SpherePack.save``,
and ``export.VTKExporter.exportSpheres`` (legacy VTK).

**textExt** (``yade/py/export.py``) writes a first line ``#format NAME`` and, for each sphere,
tab-separated ``%g`` values whose columns NAME fixes:

====================  ==========================================================
``x_y_z_r``           x y z r (the default, also ``export.text``)
``x_y_z_r_matId``     x y z r materialId
``id_x_y_z_r_matId``  bodyId x y z r materialId (bodyId -> ``metadata["ids"]``)
``x_y_z_r_attrs``     x y z r, then the ``attrs`` values; the column names are on the
                      comment line ``# x y z r NAME ...`` Yade writes before the data
``x_y_z_r_clumpId``   x y z r clumpId (``export.textClumps``)
====================  ==========================================================

Further comment lines (``# ...``) are skipped. ``jointedPM`` (no radius) and ``liggghts_in``
(a LIGGGHTS data file) are refused with a message.

**SpherePack.save** (``SpherePack::toFile``): an optional first line
``##PERIODIC:: Lx Ly Lz`` (the periodic cell, orthogonal) and ``x y z r [clumpId]`` rows
(space separated, C++ default precision: 6 digits).

**VTKExporter.exportSpheres**: ``# vtk DataFile Version 3.0.`` / comment / ``ASCII`` /
``DATASET POLYDATA`` / ``POINTS n double`` + n rows / ``POINT_DATA n`` / ``SCALARS radius
double 1`` / ``LOOKUP_TABLE default`` + n values / further ``SCALARS``/``VECTORS``/``TENSORS``.
The cell is not in that file: it comes from ``cell=``, or from the ``exportPeriodicCell`` file
of the same export (``BASE-periCell-NNNNNNNN.vtk`` beside ``BASE-spheres-NNNNNNNN.vtk``: 8
corner points, ``hSize`` times the unit cube corners).

Cells: a ``# cell h11 h12 h21 h22`` line (H row by row), a ``# hSize ...`` line (Yade's
``O.cell.hSize``, 9 numbers row by row, its in-plane block taken after checking the
out-of-plane part is trivial), the ``##PERIODIC::`` header, or ``cell=`` (any layout of
:func:`voidfabric.boxes.as_cell`), which wins. Yade's periodic cell has its origin at 0.

The analysed plane is x-y unless ``plane="xz"|"yz"`` says otherwise; a third coordinate that
varies (a 3D packing) is an error without ``plane``. Yade writes ``%g`` (6 significant
digits): a :class:`~voidfabric.io.lammps.PrecisionWarning` says so (write the file with
``numpy.savetxt(..., fmt="%.17g")`` from ``O.bodies`` for exact descriptors).
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..boxes import cell_from_3x3, check_constant, plane_axes
from ..snapshot import Snapshot
from ._common import (
    PathLike,
    cell_argument,
    check_cell,
    fast_table,
    located,
    make_snapshot,
    read_lines,
    to_float,
)
from .lammps import MIN_DIGITS, PrecisionWarning, precision_message, significant_digits
from .text import _is_number, split_row

__all__ = ["CellWarning", "read_yade", "read_yade_vtk", "YADE_FORMATS"]


class CellWarning(UserWarning):
    """The periodic cell a file gives may not be the packing's (a format that keeps no shear,
    a cell file from another export)."""

_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_WORD = re.compile(r"\b[A-Za-z_][A-Za-z_0-9]*\b")

#: textExt format name -> its columns (None: the attrs names come from the header line)
YADE_FORMATS: dict[str, tuple[str, ...] | None] = {
    "x_y_z_r": ("x", "y", "z", "r"),
    "x_y_z_r_matId": ("x", "y", "z", "r", "matId"),
    "id_x_y_z_r_matId": ("id", "x", "y", "z", "r", "matId"),
    "x_y_z_r_attrs": None,
    "x_y_z_r_clumpId": ("x", "y", "z", "r", "clumpId"),
}
_REFUSED = {"jointedPM": "has no radius column (it lists joint normals)",
            "liggghts_in": "is a LIGGGHTS data file, not a sphere table"}


def _precision(path: PathLike, toks: list[list[str]], cols: list[int], *,
               stacklevel: int = 4) -> None:
    """Warn when the numbers in columns ``cols`` of the first rows carry too few digits;
    ``stacklevel`` as for :func:`warnings.warn`, counted from here."""
    best = 0
    for row in toks[:100]:
        for c in cols:
            if c < len(row):
                best = max(best, significant_digits(row[c]))
    if 0 < best < MIN_DIGITS:
        warnings.warn(precision_message(path, best), PrecisionWarning, stacklevel=stacklevel)


def _hsize(rest: str, path: PathLike, k: int, plane: str | None) -> np.ndarray:
    nums = _NUMBER.findall(_WORD.sub(" ", rest))  # drop "Matrix3" and the like
    if len(nums) != 9:
        raise located(path, k, f"'# hSize' needs the 9 entries of Yade's O.cell.hSize, found "
                               f"{len(nums)}")
    m = np.array([to_float(t, path, k, "hSize entry") for t in nums]).reshape(3, 3)
    return cell_from_3x3(m, plane, f"{path}:{k}: hSize")


@dataclass
class _YadeText:
    """What one pass over a Yade text export found: the data rows (line numbers and tokens),
    the format its ``#format`` line names, the columns, the last free comment, and the cell
    its header gives (with the SpherePack header's line, whose cell has no shear)."""

    rows: list[int] = field(default_factory=list)
    toks: list[list[str]] = field(default_factory=list)
    fmt: str | None = None
    names: tuple[str, ...] | None = None
    last_comment: str | None = None
    header: np.ndarray | None = None
    periodic_header: tuple[int, list[float]] | None = None


def read_yade(path: PathLike, cell: Any = None, *, plane: str | None = None,
              sort_by_id: bool = False, **opts: Any) -> Snapshot:
    """Read a Yade textExt / textClumps / SpherePack.save file (layouts in the module
    docstring); ``cell`` replaces the file's cell; ``plane`` picks the analysed plane."""
    if opts:
        raise located(path, None, f"unknown option(s) for the yade format: {sorted(opts)}")
    a, b, c = plane_axes(plane, str(path))
    lines = read_lines(path)
    scan = _scan_text(lines, path, plane)
    names = _column_names(scan, path)
    h = _text_cell(scan, cell, plane, path)
    if not scan.rows:
        raise located(path, len(lines) or 1, "no data rows (the packing has no particles)")
    data = _text_table(scan, names, path)
    col = {n: j for j, n in enumerate(names)}
    xyz = data[:, [col["x"], col["y"], col["z"]]]
    _precision(path, scan.toks, [col["x"], col["y"], col["r"]])
    radii = data[:, col["r"]]
    if not np.all(radii > 0):
        i = int(np.argmax(~(radii > 0)))
        raise located(path, scan.rows[i], f"radius {radii[i]:g} must be > 0")
    if plane is None:
        check_constant(xyz[:, c], xyz[:, [a, b]], str(path), "xyz"[c])
    meta: dict[str, Any] = {"format": "yade", "yade_format": scan.fmt or "x_y_z_r"}
    order = np.arange(len(scan.rows))
    if "id" in col:
        ids = data[:, col["id"]].astype(np.int64)
        if sort_by_id:
            order = np.argsort(ids, kind="stable")
        meta["ids"] = ids[order].tolist()
    extra = {n: data[order, j].tolist() for n, j in col.items()
             if n not in ("x", "y", "z", "r", "id")}
    if extra:
        meta["extra_columns"] = extra
    return make_snapshot(path, h, xyz[order][:, [a, b]], radii[order], metadata=meta)


def _scan_text(lines: list[str], path: PathLike, plane: str | None) -> _YadeText:
    """One pass over the lines: header lines (``##PERIODIC::``, ``# format``, ``# cell``,
    ``# hSize``), free comments and data rows."""
    scan = _YadeText()
    for k, raw in enumerate(lines, start=1):
        s = raw.strip()
        if not s:
            continue
        if s.startswith("##PERIODIC::"):
            nums = s.split()[1:]
            if len(nums) != 3:
                raise located(path, k, "'##PERIODIC::' needs the 3 cell sizes Lx Ly Lz, found "
                                       f"{len(nums)}")
            size = [to_float(t, path, k, "cell size") for t in nums]
            scan.header = cell_from_3x3(np.diag(size), plane, f"{path}:{k}: ##PERIODIC::")
            scan.periodic_header = (k, size)
            scan.fmt = scan.fmt or "SpherePack"
            continue
        # Yade joins the lines of a several-line comment= without their '#' and newlines
        # ("hSize ...# x y z r id" for x_y_z_r_attrs): every '#' starts a comment
        data, *comments = s.split("#")
        data = data.strip()
        if data and not _is_number(split_row(data)[0]):
            comments.insert(0, data)  # a comment line Yade wrote without its '#'
            data = ""
        for comment in comments:
            _header_comment(scan, comment, path, k, plane)
        if data:
            scan.rows.append(k)
            scan.toks.append(split_row(data))
    return scan


def _header_comment(scan: _YadeText, comment: str, path: PathLike, k: int,
                    plane: str | None) -> None:
    """Take in one comment of line ``k``: a format, a cell, an hSize, or a free comment."""
    if not comment.strip():
        return
    words = comment.split(None, 1)
    key = words[0].rstrip(":") if words else ""
    rest = words[1] if len(words) > 1 else ""
    if key == "format" and not scan.rows:
        fmt = rest.strip()
        if fmt in _REFUSED:
            raise located(path, k, f"Yade format {fmt!r} {_REFUSED[fmt]}")
        if fmt not in YADE_FORMATS:
            raise located(path, k, f"unknown Yade #format {fmt!r}; known: "
                                   f"{', '.join(YADE_FORMATS)}")
        scan.fmt, scan.names = fmt, YADE_FORMATS[fmt]
    elif key.lower() == "cell":
        t = split_row(rest)
        if len(t) != 4:
            raise located(path, k, f"'# cell' needs 4 numbers h11 h12 h21 h22, found "
                                   f"{len(t)}")
        scan.header = check_cell([to_float(v, path, k, "cell entry") for v in t], path, k)
    elif key.lower() in ("hsize", "periodic"):
        scan.header = _hsize(rest, path, k, plane)
        scan.periodic_header = None
    else:
        scan.last_comment = comment.strip()


def _column_names(scan: _YadeText, path: PathLike) -> tuple[str, ...]:
    """The columns: the ``#format``'s, the ``x y z r NAME ...`` comment of ``x_y_z_r_attrs``,
    or (no format line: SpherePack.save, a plain table) x y z r and numbered extras."""
    if scan.fmt == "x_y_z_r_attrs":
        got = (scan.last_comment or "").split()
        if got[:4] != ["x", "y", "z", "r"]:
            raise located(path, scan.rows[0] if scan.rows else None, "#format x_y_z_r_attrs "
                          "needs the comment line '# x y z r NAME ...' Yade writes with "
                          "comment=")
        return tuple(got)
    if scan.names is not None:
        return scan.names
    ncol = len(scan.toks[0]) if scan.toks else 4
    if scan.fmt == "SpherePack" and ncol == 5:
        return ("x", "y", "z", "r", "clumpId")
    return ("x", "y", "z", "r") + tuple(f"col{j}" for j in range(4, ncol))


def _text_cell(scan: _YadeText, cell: Any, plane: str | None, path: PathLike) -> np.ndarray:
    """The cell: the one given, else the file's (a SpherePack header's has no shear: warned),
    else one line saying how to give it."""
    if cell is not None:
        return cell_argument(cell, plane=plane, path=path)
    if scan.header is None:
        raise located(path, None, "no periodic cell: a Yade text export does not store it; "
                                  "pass cell=[h11, h12, h21, h22] (CLI: --cell), or add a "
                                  "'# hSize ...' line with O.cell.hSize")
    if scan.periodic_header is not None:
        k, size = scan.periodic_header
        warnings.warn(f"{path}:{k}: a SpherePack file keeps the periodic cell's lengths "
                      f"only ('##PERIODIC:: {' '.join(f'{v:g}' for v in size)}'), not its "
                      "shear; read with the orthogonal cell. If the cell was sheared "
                      "(O.cell.hSize with off-diagonal terms), give it with --cell H11 H12 "
                      "H21 H22 (API: cell=)", CellWarning, stacklevel=4)
    return scan.header


def _text_table(scan: _YadeText, names: tuple[str, ...], path: PathLike) -> np.ndarray:
    """The data rows as an (N, columns) float array; a row of the wrong width or a value that
    is not a number is refused with its line."""
    ncol = len(names)
    for k, t in zip(scan.rows, scan.toks, strict=True):
        if len(t) != ncol:
            what = (f"missing column {names[len(t)]!r}" if len(t) < ncol
                    else "extra column(s)")
            raise located(path, k, f"{len(t)} values, expected {ncol} ({' '.join(names)}, "
                                   f"#format {scan.fmt or 'x_y_z_r'}); {what}")
    data = fast_table(scan.toks, list(range(ncol)))
    if data is None:
        data = np.empty((len(scan.rows), ncol))
        for i, (k, t) in enumerate(zip(scan.rows, scan.toks, strict=True)):
            for j, v in enumerate(t):
                data[i, j] = to_float(v, path, k, f"column {names[j]!r}")
    return data


def _numbered(folder: Path, base: str, kind: str) -> dict[int, Path]:
    pat = re.compile(re.escape(base) + f"-{kind}-" + r"(\d+)\.vtk")
    out = {}
    for p in folder.iterdir():
        m = pat.fullmatch(p.name)
        if m and p.is_file():
            out[int(m.group(1))] = p
    return out


def _peri_cell(path: Path) -> tuple[Path | None, str | None]:
    """The ``exportPeriodicCell`` file of the export that wrote ``path``, and a warning when
    that pairing is not certain (None: certain, or no cell file at all).

    Yade numbers the cell files with its *interactions* counter, not the spheres': in a loop
    of ``exportSpheres`` + ``exportPeriodicCell`` every cell file is ``-periCell-00000000``
    (overwritten: it holds the last export's cell), and with ``exportInteractions`` before
    ``exportPeriodicCell`` the cell of ``-spheres-N`` is ``-periCell-(N+1)``. The numbers are
    matched where the two series line up; otherwise the cell file is the one written closest
    in time to the spheres file, and the warning says which and why it may be wrong.
    """
    m = re.fullmatch(r"(.*)-spheres-(\d+)\.vtk", path.name)
    if not m:
        return None, None
    base, n = m.group(1), int(m.group(2))
    folder = path.parent
    cells = _numbered(folder, base, "periCell")
    if not cells:
        return None, None
    spheres = _numbered(folder, base, "spheres")
    if set(cells) == set(spheres):
        return cells[n], None
    if set(cells) == {k + 1 for k in spheres}:
        return cells[n + 1], None
    if len(cells) == 1 and len(spheres) > 1 and n == max(spheres):
        return next(iter(cells.values())), None  # the one cell file: the last export's
    mine = path.stat().st_mtime
    best = min(cells.values(), key=lambda p: abs(p.stat().st_mtime - mine))
    if len(cells) == 1:
        why = (f"Yade's exportPeriodicCell wrote one cell file for the {len(spheres)} "
               f"exports (it numbers cell files by the interactions' counter), so it holds "
               f"the cell of the last export ({spheres[max(spheres)].name})")
    else:
        why = ("the cell files' numbers do not follow the spheres files'; it is the one "
               "written closest in time to this file")
    return best, (f"{path}: the periodic cell is taken from {best.name}, which may be another "
                  f"export's: {why}. Give this frame's cell with --cell (API: cell=), or "
                  "export with exportPeriodicCell(numLabel=...) matching exportSpheres")


@dataclass
class _VtkSpheres:
    """What a legacy-VTK sphere file holds: points (n, 3), radii and the optional ids, ghost
    flags and ``cell`` field data, as found."""

    points: np.ndarray | None = None
    radii: np.ndarray | None = None
    field_cell: np.ndarray | None = None
    ids: np.ndarray | None = None
    ghost: np.ndarray | None = None


def _vtk_field(toks: list[list[str]], k: int, path: PathLike) -> tuple[np.ndarray | None, int]:
    """Read the FIELD block whose header is line index ``k``: (its 2x2 ``cell`` array, or
    None, the index after the block)."""
    cell = None
    nf = _count(toks, k, 2, path)
    k += 1
    for _ in range(nf):
        ncomp, ntup = _count(toks, k, 1, path), _count(toks, k, 2, path)
        name = toks[k][0]
        vals, k = _numbers(toks, k + 1, ncomp * ntup, path)
        if name == "cell" and ncomp * ntup == 4:
            cell = np.array(vals).reshape(2, 2)
    return cell, k


def _vtk_scalars(found: _VtkSpheres, toks: list[list[str]], k: int, n: int, path: PathLike
                 ) -> int:
    """Read the SCALARS block whose header is line index ``k`` (``n`` values, after an
    optional LOOKUP_TABLE line), keep it in ``found`` where it is one of the radius, id or
    ghost arrays, and return the index after the block."""
    name = toks[k][1]
    k += 1
    if k < len(toks) and toks[k] and toks[k][0].upper() == "LOOKUP_TABLE":
        k += 1
    vals, k = _numbers(toks, k, n, path)
    if name in ("radius", "radii"):
        found.radii = np.array(vals)
    elif name in ("id", "ids"):
        found.ids = np.array(vals, dtype=np.int64)
    elif name == "ghost":  # the package's own export: periodic image points
        found.ghost = np.array(vals) != 0
    return k


def _scan_vtk(lines: list[str], path: PathLike) -> _VtkSpheres:
    """Walk the file's blocks once: DATASET, POINTS, FIELD and the point SCALARS."""
    toks = [ln.split() for ln in lines]
    found = _VtkSpheres()
    n = None
    section: tuple[str, int] | None = None
    k = 0
    while k < len(toks):
        t = toks[k]
        if not t:
            k += 1
            continue
        head = t[0].upper()
        if head == "DATASET" and len(t) > 1 and t[1].upper() != "POLYDATA":
            raise located(path, k + 1, f"VTK dataset {t[1]!r} holds no spheres (expected "
                                       "POLYDATA)")
        if head == "POINTS":
            n = _count(toks, k, 1, path)
            # one frame deeper than the reader: attributed to the caller of the public reader
            _precision(path, toks[k + 1:k + 1 + min(n, 100)], [0, 1, 2], stacklevel=5)
            vals, k = _numbers(toks, k + 1, 3 * n, path)
            found.points = np.array(vals).reshape(n, 3)
            continue
        if head == "FIELD":
            cell, k = _vtk_field(toks, k, path)
            found.field_cell = cell if cell is not None else found.field_cell
            continue
        if head in ("POINT_DATA", "CELL_DATA"):
            # the attribute blocks that follow belong to the points or to the cells (lines)
            section = (head, _count(toks, k, 1, path))
            k += 1
            continue
        if head == "SCALARS" and n is not None:
            where, count = section if section is not None else ("POINT_DATA", n)
            if where == "POINT_DATA":
                k = _vtk_scalars(found, toks, k, count, path)
            else:  # per-cell values (the export's contact forces): read past, not kept
                k = _vtk_scalars(_VtkSpheres(), toks, k, count, path)
            continue
        k += 1
    return found


def _count(toks: list[list[str]], k: int, i: int, path: PathLike) -> int:
    """Token ``i`` of line index ``k`` as a block's element count: a non-negative integer,
    else a located one-line error."""
    if k >= len(toks) or len(toks[k]) <= i:
        raise located(path, min(k, len(toks)) + 1, "a count is missing")
    token = toks[k][i]
    try:
        value = int(token)
    except ValueError:
        raise located(path, k + 1, f"count {token!r} is not an integer") from None
    if value < 0:
        raise located(path, k + 1, f"count {value} is negative")
    return value


def _peri_cell_matrix(peri: Path, plane: str | None) -> np.ndarray:
    """The 2x2 cell of Yade's ``exportPeriodicCell`` file ``peri`` (its 8 corner POINTS)."""
    ptoks = [ln.split() for ln in read_lines(peri)]
    start = next((i + 1 for i, t in enumerate(ptoks) if t and t[0].upper() == "POINTS"),
                 None)
    if start is None:
        raise located(peri, None, "no POINTS in Yade's periodic cell file")
    corners, _ = _numbers(ptoks, start, 24, peri)
    v = np.array(corners).reshape(8, 3)  # hSize * (001, 011, 111, 101, 000, 010, 110, 100)
    h3 = np.column_stack([v[7] - v[4], v[5] - v[4], v[0] - v[4]])
    return cell_from_3x3(h3, plane, f"{peri}: periodic cell")


def _vtk_file_cell(path: PathLike, plane: str | None, field_cell: np.ndarray | None
                   ) -> np.ndarray:
    """The cell without ``cell=``: the matching ``-periCell-`` file (warning where the pairing
    is uncertain), else the file's ``cell`` field data."""
    peri, doubt = _peri_cell(Path(path))
    if peri is not None:
        if doubt is not None:
            # attributed to the code that called the public reader, as from read_yade_vtk
            warnings.warn(doubt, CellWarning, stacklevel=4)
        return _peri_cell_matrix(peri, plane)
    if field_cell is not None:
        return field_cell
    raise located(path, None, "no periodic cell: pass cell= (CLI: --cell), or keep Yade's "
                              "exportPeriodicCell file (BASE-periCell-N.vtk) beside it")


def read_yade_vtk(path: PathLike, cell: Any = None, *, plane: str | None = None,
                  sort_by_id: bool = False, **opts: Any) -> Snapshot:
    """Read a legacy-VTK sphere file (Yade's ``VTKExporter.exportSpheres``, or the package's
    own ``.vtk`` export): POINTS and the ``radius`` point scalars; the cell from ``cell=``, the
    matching ``-periCell-`` file, or the file's ``cell`` field data."""
    if opts:
        raise located(path, None, f"unknown option(s) for the vtk format: {sorted(opts)}")
    a, b, c = plane_axes(plane, str(path))
    found = _scan_vtk(read_lines(path), path)
    pts, radii, ids = found.points, found.radii, found.ids
    if pts is None or radii is None:
        raise located(path, None, "a VTK sphere file needs POINTS and a 'radius' point scalar")
    if found.ghost is not None:
        keep = ~found.ghost
        pts, radii = pts[keep], radii[keep]
        ids = ids[keep] if ids is not None and ids.size == keep.size else ids
    n = radii.size
    if cell is not None:
        h = cell_argument(cell, plane=plane, path=path)
    else:
        h = _vtk_file_cell(path, plane, found.field_cell)
    pts = pts[:n]
    if plane is None:
        check_constant(pts[:, c], pts[:, [a, b]], str(path), "xyz"[c])
    meta: dict[str, Any] = {"format": "vtk"}
    order = np.arange(n)
    if ids is not None and ids.size >= n:
        ids = ids[:n]
        if sort_by_id:
            order = np.argsort(ids, kind="stable")
        meta["ids"] = ids[order].tolist()
    if not np.all(radii > 0):
        i = int(np.argmax(~(radii > 0)))
        raise located(path, None, f"radius of point {i} is {radii[i]:g}, must be > 0")
    return make_snapshot(path, h, pts[order][:, [a, b]], radii[order], metadata=meta)


def _numbers(toks: list[list[str]], k: int, count: int, path: PathLike
             ) -> tuple[list[float], int]:
    out: list[float] = []
    while len(out) < count:
        if k >= len(toks):
            raise located(path, k, f"file ends after {len(out)} of {count} values")
        out += [to_float(v, path, k + 1, "value") for v in toks[k]]
        k += 1
    return out[:count], k
