"""LAMMPS text dump files (``.dump``, ``.lammpstrj``; ``dump custom`` / ``dump atom`` style).

Each frame reads::

    ITEM: TIMESTEP
    1000
    ITEM: NUMBER OF ATOMS
    3
    ITEM: BOX BOUNDS pp pp pp                    orthogonal: "lo hi" on 3 lines
    0.0 1.0
    0.0 1.0
    -0.5 0.5
    ITEM: ATOMS id type x y z radius vx vy       columns in any order
    3 1 0.7 0.8 0.0 0.05 0.0 0.0
    ...

or, for a triclinic box, ``ITEM: BOX BOUNDS xy xz yz pp pp pp`` followed by
``xlo_bound xhi_bound xy`` / ``ylo_bound yhi_bound xz`` / ``zlo_bound zhi_bound yz``.
LAMMPS writes the *bounding box* of the tilted cell there, so the cell edges are recovered as

    xlo = xlo_bound - min(0, xy, xz, xy + xz),   xhi = xhi_bound - max(0, xy, xz, xy + xz),
    ylo = ylo_bound - min(0, yz),                yhi = yhi_bound - max(0, yz),

and the 2D cell (x-y plane) is ``H = [[xhi - xlo, xy], [0, yhi - ylo]]``. Positions are taken
relative to the cell origin (xlo, ylo), which is kept in ``metadata["lammps_origin"]``.

Columns: coordinates from ``x y`` (else ``xu yu``, ``xs ys`` or ``xsu ysu``; scaled ones are
fractional, x = H s); ``radius`` or ``diameter`` (required); ``id`` (optional: particles are
sorted by id); ``vx vy`` -> velocities, ``omegaz`` -> angular velocities. Other columns are
ignored. Optional ``ITEM: TIME`` and ``ITEM: UNITS`` sections are read into metadata; no
unit conversion is done (use ``units si`` in LAMMPS, or convert afterwards).

A dump with several frames: ``read_lammps(path, frame=k)`` (default 0, negative counts from
the end) or ``iter_lammps(path)`` over all of them. A non-periodic x or y boundary is kept
with a warning (the fabric analysis treats the cell as periodic).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from typing import Any

import numpy as np

from ..errors import DataError
from ..snapshot import Snapshot
from ._common import (
    PathLike,
    check_cell,
    fast_table,
    iter_lines,
    located,
    make_snapshot,
    to_float,
)

__all__ = ["read_lammps", "iter_lammps", "cell_from_bounds"]

_COORDS = (("x", "y", False), ("xu", "yu", False), ("xs", "ys", True), ("xsu", "ysu", True))


class _Lines:
    """Line reader with one line of push-back; tracks line numbers."""

    def __init__(self, path: PathLike) -> None:
        self.path = path
        self._it = iter_lines(path)
        self._back: tuple[int, str] | None = None
        self.last = 0

    def next(self) -> tuple[int, str] | None:
        if self._back is not None:
            item, self._back = self._back, None
        else:
            item = next(self._it, None)
        if item is not None:
            self.last = item[0]
        return item

    def push(self, item: tuple[int, str]) -> None:
        self._back = item

    def need(self, what: str) -> tuple[int, str]:
        item = self.next()
        if item is None:
            raise located(self.path, self.last + 1, f"file ends where {what} was expected "
                                                    "(truncated file?)")
        return item

    def next_nonblank(self) -> tuple[int, str] | None:
        while True:
            item = self.next()
            if item is None or item[1].strip():
                return item


def cell_from_bounds(bounds: np.ndarray, tilts: tuple[float, float, float] = (0.0, 0.0, 0.0)
                     ) -> tuple[np.ndarray, np.ndarray]:
    """2D cell H (m) and origin (xlo, ylo) from a dump's bounding box and tilt factors.

    ``bounds`` is the (3, 2) array of the BOX BOUNDS lines; ``tilts`` = (xy, xz, yz).
    """
    xy, xz, yz = tilts
    xlo = bounds[0, 0] - min(0.0, xy, xz, xy + xz)
    xhi = bounds[0, 1] - max(0.0, xy, xz, xy + xz)
    ylo = bounds[1, 0] - min(0.0, yz)
    yhi = bounds[1, 1] - max(0.0, yz)
    return np.array([[xhi - xlo, xy], [0.0, yhi - ylo]]), np.array([xlo, ylo])


def _int(token: str, path: PathLike, line: int, what: str) -> int:
    try:
        return int(token)
    except ValueError:
        raise located(path, line, f"{what} {token!r} is not an integer") from None


def _frame(lines: _Lines, frame_index: int, cell: np.ndarray | None, parse: bool
           ) -> Snapshot | None:
    """Read one frame; return None at a clean end of file (or when ``parse`` is False)."""
    path = lines.path
    first = lines.next_nonblank()
    if first is None:
        raise EOFError
    k, s = first
    if s.strip() != "ITEM: TIMESTEP":
        raise located(path, k, f"expected 'ITEM: TIMESTEP', found {s.strip()[:40]!r}")
    k, s = lines.need("the timestep")
    timestep = _int(s.strip(), path, k, "timestep")
    meta: dict[str, Any] = {"format": "lammps", "timestep": timestep, "frame": frame_index}
    n_atoms = None
    bounds = None
    tilts = (0.0, 0.0, 0.0)
    triclinic = False
    box_line: int | None = None
    while True:
        k, s = lines.need("an 'ITEM:' line")
        head = s.strip()
        if not head.startswith("ITEM:"):
            raise located(path, k, f"expected an 'ITEM:' line, found {head[:40]!r}")
        item = head[5:].strip()
        if item == "TIME":
            kk, v = lines.need("the time")
            meta["time"] = to_float(v.strip(), path, kk, "time")
        elif item == "UNITS":
            kk, v = lines.need("the unit style")
            meta["units"] = v.strip()
        elif item == "NUMBER OF ATOMS":
            kk, v = lines.need("the number of atoms")
            n_atoms = _int(v.strip(), path, kk, "number of atoms")
            if n_atoms <= 0:
                raise located(path, kk, f"number of atoms is {n_atoms}; the packing is empty")
        elif item.startswith("BOX BOUNDS"):
            flags = item[len("BOX BOUNDS"):].split()
            if "abc" in flags or "origin" in flags:
                raise located(path, k, "general triclinic boxes (BOX BOUNDS abc origin) are not "
                                       "supported; dump with the restricted triclinic box")
            triclinic = "xy" in flags
            box_line = k
            ncol = 3 if triclinic else 2
            bounds = np.empty((3, 2))
            tilt = [0.0, 0.0, 0.0]
            for d, axis in enumerate("xyz"):
                kk, v = lines.need(f"the {axis} box bounds")
                toks = v.split()
                if len(toks) != ncol:
                    want = "lo hi tilt" if triclinic else "lo hi"
                    raise located(path, kk, f"{axis} box bounds line has {len(toks)} values, "
                                            f"expected {ncol} ({want})")
                vals = [to_float(t, path, kk, f"{axis} box bound") for t in toks]
                bounds[d] = vals[:2]
                if triclinic:
                    tilt[d] = vals[2]
            tilts = (tilt[0], tilt[1], tilt[2])
            periodic = [f for f in flags if f not in ("xy", "xz", "yz")]
            meta["boundary"] = " ".join(periodic)
            if len(periodic) >= 2 and (periodic[0] != "pp" or periodic[1] != "pp"):
                warnings.warn(f"{path}:{k}: x-y boundaries are '{periodic[0]} {periodic[1]}', "
                              "not periodic; the cell is treated as periodic", stacklevel=4)
        elif item.startswith("ATOMS"):
            columns = item[len("ATOMS"):].split()
            atoms_line = k
            break
        else:
            raise located(path, k, f"unknown dump section 'ITEM: {item}'")
    if n_atoms is None:
        raise located(path, atoms_line, "no 'ITEM: NUMBER OF ATOMS' before 'ITEM: ATOMS'")
    if bounds is None and cell is None:
        raise located(path, atoms_line, "no 'ITEM: BOX BOUNDS' before 'ITEM: ATOMS'")
    if not parse:
        for j in range(n_atoms):
            kk, v = lines.need(f"atom line {j + 1} of {n_atoms}")
            if v.lstrip().startswith("ITEM:"):
                raise located(path, kk, f"frame has {j} atom lines, 'ITEM: NUMBER OF ATOMS' "
                                        f"says {n_atoms} (truncated frame?)")
        return None
    if len(set(columns)) != len(columns):
        raise located(path, atoms_line, "duplicate column names in 'ITEM: ATOMS'")
    col = {name: j for j, name in enumerate(columns)}
    pair = next(((a, b, sc) for a, b, sc in _COORDS if a in col and b in col), None)
    size = "radius" if "radius" in col else "diameter" if "diameter" in col else None
    missing = []
    if pair is None:
        missing.append("x y (or xu yu, xs ys, xsu ysu)")
    if size is None:
        missing.append("radius or diameter")
    if missing:
        raise located(path, atoms_line, f"'ITEM: ATOMS {' '.join(columns)}' lacks "
                                        f"{' and '.join(missing)}")
    wanted = [pair[0], pair[1], size]
    has_id = "id" in col
    if has_id:
        wanted.append("id")
    vel = "vx" in col and "vy" in col
    if vel:
        wanted += ["vx", "vy"]
    if "omegaz" in col:
        wanted.append("omegaz")
    idx = [col[w] for w in wanted]
    nc = len(columns)
    first_line = atoms_line + 1
    raw: list[list[str]] = []
    for j in range(n_atoms):
        kk, v = lines.need(f"atom line {j + 1} of {n_atoms}")
        if j == 0:
            first_line = kk
        toks = v.split()
        if len(toks) != nc:
            if v.lstrip().startswith("ITEM:"):
                raise located(path, kk, f"frame has {j} atom lines, 'ITEM: NUMBER OF ATOMS' "
                                        f"says {n_atoms} (truncated frame?)")
            what = "missing" if len(toks) < nc else "extra"
            raise located(path, kk, f"{len(toks)} values, expected {nc} ({' '.join(columns)}); "
                                    f"{what} column(s)")
        raw.append(toks)
    data = fast_table(raw, idx)
    if data is None:  # find and report the first bad value
        data = np.empty((n_atoms, len(wanted)))
        for j, toks in enumerate(raw):
            for c, (w, i) in enumerate(zip(wanted, idx, strict=True)):
                data[j, c] = to_float(toks[i], path, first_line + j, f"column {w!r}")
    line_of = first_line + np.arange(n_atoms)
    if has_id:
        ids = data[:, wanted.index("id")]
        if not np.all(ids == np.round(ids)):
            j = int(np.argmax(ids != np.round(ids)))
            raise located(path, int(line_of[j]), f"atom id {ids[j]!r} is not an integer")
        order = np.argsort(ids, kind="stable")
        sids = ids[order]
        dup = np.flatnonzero(sids[1:] == sids[:-1])
        if dup.size:
            j = int(order[dup[0] + 1])
            raise located(path, int(line_of[j]), f"atom id {int(ids[j])} appears twice")
        data = data[order]
        line_of = line_of[order]
        meta["ids"] = sids.astype(np.int64).tolist()
    sizes = data[:, 2]
    radii = sizes if size == "radius" else 0.5 * sizes
    if np.any(radii <= 0):
        j = int(np.argmax(radii <= 0))
        raise located(path, int(line_of[j]), f"{size} {sizes[j]:g} must be > 0")
    if bounds is not None:
        h, origin = cell_from_bounds(bounds, tilts)
        meta["lammps_origin"] = origin.tolist()
        meta["lammps_tilts"] = list(tilts)
    if cell is not None:
        h = cell
    else:
        h = check_cell(h, path, box_line, origin="box")
    xy = data[:, :2]
    if pair[2]:
        positions = xy @ h.T
    else:
        positions = xy - (np.asarray(meta["lammps_origin"]) if bounds is not None else 0.0)
    fields: dict[str, Any] = {}
    if vel:
        fields["velocities"] = data[:, [wanted.index("vx"), wanted.index("vy")]]
    if "omegaz" in col:
        fields["angular_velocities"] = data[:, wanted.index("omegaz")]
    return make_snapshot(path, h, positions, radii, metadata=meta, **fields)


def iter_lammps(path: PathLike, cell: Any = None) -> Iterator[Snapshot]:
    """Yield every frame of a LAMMPS dump as a Snapshot, in file order.

    ``cell`` (2x2 or h11 h12 h21 h22, m), when given, replaces every frame's box.
    """
    h = None if cell is None else check_cell(cell, path, None, origin="the cell argument")
    lines = _Lines(path)
    k = 0
    while True:
        try:
            snap = _frame(lines, k, h, parse=True)
        except EOFError:
            if k == 0:
                raise located(path, 1, "empty file (expected 'ITEM: TIMESTEP')") from None
            return
        yield snap
        k += 1


def read_lammps(path: PathLike, frame: int = 0, cell: Any = None, **opts: Any) -> Snapshot:
    """Read frame ``frame`` (0 = first, -1 = last) of a LAMMPS dump as a Snapshot."""
    if opts:
        raise located(path, None, f"unknown option(s) for the lammps format: {sorted(opts)}")
    if isinstance(frame, bool) or not isinstance(frame, int | np.integer):
        raise DataError(f"{path}: frame must be an integer, got {frame!r}")
    frame = int(frame)
    h = None if cell is None else check_cell(cell, path, None, origin="the cell argument")
    if frame < 0:
        count = 0
        lines = _Lines(path)
        while True:
            try:
                _frame(lines, count, h, parse=False)
            except EOFError:
                break
            count += 1
        if count == 0:
            raise located(path, 1, "empty file (expected 'ITEM: TIMESTEP')")
        if frame < -count:
            raise DataError(f"{path}: frame {frame} requested, the dump has {count} frame(s)")
        frame += count
    lines = _Lines(path)
    for k in range(frame + 1):
        try:
            snap = _frame(lines, k, h, parse=(k == frame))
        except EOFError:
            if k == 0:
                raise located(path, 1, "empty file (expected 'ITEM: TIMESTEP')") from None
            raise DataError(f"{path}: frame {frame} requested, the dump has {k} frame(s)"
                            ) from None
    assert snap is not None
    return snap
