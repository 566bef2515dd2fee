"""LAMMPS data files (``write_data``, ``read_data``): the state LAMMPS users keep between runs.

Layout (LAMMPS ``read_data`` documentation)::

    LAMMPS data file via write_data, version ..., timestep = 55, units = si   (title line)

    200 atoms
    1 atom types

    0 0.016 xlo xhi
    0 0.014 ylo yhi
    -0.005 0.005 zlo zhi
    0.0025 0 0 xy xz yz            (triclinic boxes only: tilt lengths)

    Atoms # sphere

    23 1 0.000517 2650 0.001535 0.000255 0 0 0 0     (id type diameter density x y z ix iy iz)
    ...

    Velocities

    23 0.0711 0.0680 0 0 0 0                          (id vx vy vz [wx wy wz])

Atom styles with a diameter: ``sphere`` and ``granular`` (``id type diameter density x y z``),
``bpm/sphere`` (``id type molecule diameter density x y z``) and ``hybrid`` styles with a
``sphere`` (or ``bpm/sphere``) sub-style (``id type x y z`` then each sub-style's own fields in
the order of the ``atom_style hybrid`` command). ``write_data`` writes ``Atoms # hybrid``
without the sub-styles, so those are given with ``atom_style="hybrid sphere dipole"`` (CLI:
``--atom-style``), as in the input script; a comment ``# hybrid sphere dipole`` is read too.
Radii are half the diameters; image flags (three trailing integers) are accepted and, the cell
being periodic, not needed. The cell is ``a = (xhi - xlo, 0)``, ``b = (xy, yhi - ylo)`` in the
analysed plane (``plane=``, default xy; a tilt out of the plane is refused). Particle ids are
kept in ``metadata["ids"]``, the title's timestep in ``metadata["timestep"]``. Every error
names the file and line.
"""

from __future__ import annotations

import re
from typing import Any, NamedTuple

import numpy as np

from ..boxes import cell_from_3x3, check_constant, plane_axes
from ..snapshot import Snapshot
from ._common import PathLike, cell_argument, check_file, located, make_snapshot, read_lines

__all__ = ["ATOM_FIELDS", "looks_like_data_file", "read_lammps_data"]

#: the per-atom fields of each atom style in a data file's Atoms section, without the leading
#: ``id type`` and, for sub-styles of ``hybrid``, without ``x y z`` (LAMMPS read_data docs)
ATOM_FIELDS: dict[str, tuple[str, ...]] = {
    "sphere": ("diameter", "density", "x", "y", "z"),
    "granular": ("diameter", "density", "x", "y", "z"),
    "bpm/sphere": ("molecule", "diameter", "density", "x", "y", "z"),
    "atomic": ("x", "y", "z"),
    "charge": ("q", "x", "y", "z"),
    "dipole": ("q", "x", "y", "z", "mux", "muy", "muz"),
    "molecular": ("molecule", "x", "y", "z"),
    "bond": ("molecule", "x", "y", "z"),
    "angle": ("molecule", "x", "y", "z"),
    "full": ("molecule", "q", "x", "y", "z"),
    "ellipsoid": ("ellipsoidflag", "density", "x", "y", "z"),
    "line": ("molecule", "lineflag", "density", "x", "y", "z"),
    "tri": ("molecule", "triangleflag", "density", "x", "y", "z"),
    "body": ("bodyflag", "mass", "x", "y", "z"),
    "peri": ("volume", "density", "x", "y", "z"),
    "dpd": ("theta", "x", "y", "z"),
    "sph": ("rho", "esph", "cv", "x", "y", "z"),
    "electron": ("q", "espin", "eradius", "x", "y", "z"),
}
#: extra Velocities fields of the sub-styles that carry them (after ``id vx vy vz``)
_VELOCITY_FIELDS = {"sphere": ("wx", "wy", "wz"), "granular": ("wx", "wy", "wz"),
                    "bpm/sphere": ("wx", "wy", "wz"), "ellipsoid": ("lx", "ly", "lz"),
                    "electron": ("ervel",)}
_HEADER = re.compile(r"^\s*(\S+)\s+(\S+)\s+(xlo xhi|ylo yhi|zlo zhi)\s*$")
_TILT = re.compile(r"^\s*(\S+)\s+(\S+)\s+(\S+)\s+xy xz yz\s*$")
_COUNT = re.compile(r"^\s*([0-9]+)\s+(atoms|atom types)\s*$")
_SECTIONS = ("Atoms", "Velocities", "Masses", "Ellipsoids", "Lines", "Triangles", "Bodies",
             "Bonds", "Angles", "Dihedrals", "Impropers", "Pair Coeffs", "PairIJ Coeffs",
             "Bond Coeffs", "Angle Coeffs", "Dihedral Coeffs", "Improper Coeffs",
             "BondBond Coeffs", "BondAngle Coeffs", "MiddleBondTorsion Coeffs",
             "EndBondTorsion Coeffs", "AngleTorsion Coeffs", "AngleAngleTorsion Coeffs",
             "BondBond13 Coeffs", "AngleAngle Coeffs", "Bond Types", "Angle Types",
             "Dihedral Types", "Improper Types")


def looks_like_data_file(text: str) -> bool:
    """Whether the head of a file reads as a LAMMPS data file (an ``N atoms`` header line
    within its first lines, after the title)."""
    lines = text.splitlines()[1:60]
    return any(_COUNT.match(ln.split("#")[0]) and ln.split()[1] == "atoms" for ln in lines)


def _fields_of(style: str, path: PathLike, line: int | None) -> tuple[tuple[str, ...],
                                                                       tuple[str, ...]]:
    """(Atoms fields after ``id type``, Velocities fields after ``id``) of an atom style."""
    words = style.split()
    if not words:
        raise located(path, line, "the Atoms section does not say its atom style ('Atoms # "
                                  "sphere'); pass atom_style= (CLI: --atom-style)")
    if words[0] == "hybrid":
        subs = words[1:]
        if not subs:
            raise located(path, line, "'Atoms # hybrid' does not name its sub-styles; pass "
                                      "them as in the input script, e.g. atom_style='hybrid "
                                      "sphere dipole' (CLI: --atom-style)")
        atoms: list[str] = ["x", "y", "z"]
        vel: list[str] = ["vx", "vy", "vz"]
        for sub in subs:
            if sub not in ATOM_FIELDS:
                raise located(path, line, f"atom style {sub!r} of the hybrid style is not "
                                          f"known here; known: {', '.join(ATOM_FIELDS)}")
            atoms += [f for f in ATOM_FIELDS[sub] if f not in ("x", "y", "z")]
            vel += _VELOCITY_FIELDS.get(sub, ())
        return tuple(atoms), tuple(vel)
    if len(words) > 1 or words[0] not in ATOM_FIELDS:
        raise located(path, line, f"atom style {style!r} is not known here; known: "
                                  f"{', '.join(ATOM_FIELDS)} and hybrid")
    return ATOM_FIELDS[words[0]], ("vx", "vy", "vz", *_VELOCITY_FIELDS.get(words[0], ()))


def _section_name(text: str) -> tuple[str, str] | None:
    """(section, comment) of a section header line, or None for any other line."""
    head, _, comment = text.partition("#")
    head = " ".join(head.split())
    return (head, comment.strip()) if head in _SECTIONS else None


def _table(rows: list[tuple[int, list[str]]], nfields: int, path: PathLike, what: str
           ) -> np.ndarray:
    """The rows of one section as floats; ``nfields`` columns, optionally 3 image flags."""
    out = np.empty((len(rows), nfields))
    for k, (line, toks) in enumerate(rows):
        if len(toks) not in (nfields, nfields + 3):
            raise located(path, line, f"{what} line has {len(toks)} values, expected "
                                      f"{nfields} (or {nfields + 3} with image flags)")
        try:
            vals = [float(t) for t in toks[:nfields]]
        except ValueError:
            bad = next(t for t in toks[:nfields] if not _is_float(t))
            raise located(path, line, f"{what} value {bad!r} is not a number") from None
        if not all(np.isfinite(vals)):
            raise located(path, line, f"{what} line has a non-finite value")
        out[k] = vals
    return out


def _is_float(t: str) -> bool:
    try:
        float(t)
    except ValueError:
        return False
    return True


class _Header(NamedTuple):
    """The header of a data file: the atom count and the box, and where the sections begin."""

    n_atoms: int
    bounds: dict[str, tuple[float, float]]  # axis letter -> (lo, hi)
    tilt: tuple[float, float, float]  # xy, xz, yz
    end: int  # index in the file's lines of the first section keyword


#: (1-based line of the section keyword, its comment, its data rows as (line, tokens))
_Section = tuple[int, str, list[tuple[int, list[str]]]]


def _read_header(lines: list[str], path: PathLike) -> _Header:
    """The counts and box lines after the title, up to the first section keyword."""
    n_atoms = None
    bounds: dict[str, tuple[float, float]] = {}
    tilt = (0.0, 0.0, 0.0)
    k = 1
    while k < len(lines):
        text = lines[k].split("#")[0].strip()
        if _section_name(lines[k]):
            break
        k += 1
        if not text:
            continue
        if m := _COUNT.match(text):
            if m.group(2) == "atoms":
                n_atoms = int(m.group(1))
            continue
        if m := _HEADER.match(text):
            try:
                lo, hi = float(m.group(1)), float(m.group(2))
            except ValueError:
                raise located(path, k, f"box bounds {text!r} are not numbers") from None
            bounds[m.group(3)[0]] = (lo, hi)
            continue
        if m := _TILT.match(text):
            try:
                tilt = (float(m.group(1)), float(m.group(2)), float(m.group(3)))
            except ValueError:
                raise located(path, k, f"tilt factors {text!r} are not numbers") from None
            continue
        if re.search(r"\b(avec|bvec|cvec|abc origin)\b", text):
            raise located(path, k, "a general triclinic box (avec/bvec/cvec) is not read; "
                                   "write the file with write_data's default (restricted) box")
        # any other header keyword (bonds, extra/..., ellipsoids) does not concern the disks
    if n_atoms is None:
        raise located(path, None, "no 'N atoms' line in the header; not a LAMMPS data file?")
    if n_atoms <= 0:
        raise located(path, None, f"holds {n_atoms} atoms; the packing is empty")
    return _Header(n_atoms, bounds, tilt, k)


def _read_sections(lines: list[str], start: int, path: PathLike) -> dict[str, _Section]:
    """The sections from line index ``start`` on, by name, each with its numeric rows."""
    sections: dict[str, _Section] = {}
    current = None
    k = start
    while k < len(lines):
        raw = lines[k]
        k += 1
        sec = _section_name(raw)
        if sec is not None:
            current = sec[0]
            sections[current] = (k, sec[1], [])
            continue
        text = raw.split("#")[0].strip()
        if not text:
            continue
        if current is None or not (text[0].isdigit() or text[0] in "+-."):
            raise located(path, k, f"unexpected line {text[:40]!r} (a section keyword LAMMPS "
                                   "does not write?)")
        sections[current][2].append((k, text.split()))
    return sections


class _Atoms(NamedTuple):
    """The Atoms section read: ids, diameters and x y z, with the style that laid it out."""

    ids: np.ndarray  # int64
    diameters: np.ndarray
    xyz: np.ndarray  # (n, 3)
    style: str
    velocity_fields: tuple[str, ...]


def _read_atoms(sections: dict[str, _Section], n_atoms: int, atom_style: str | None,
                path: PathLike) -> _Atoms:
    """The Atoms section as arrays; its style from ``atom_style`` or the section's comment."""
    if "Atoms" not in sections:
        raise located(path, None, "has no Atoms section")
    at_line, comment, rows = sections["Atoms"]
    style = atom_style if atom_style is not None else comment
    fields, vfields = _fields_of(style, path, at_line)
    if "diameter" not in fields:
        raise located(path, at_line, f"atom style {style!r} carries no diameter: the disks' "
                                     "radii are not in the file (write it with atom_style "
                                     "sphere)")
    if len(rows) != n_atoms:
        raise located(path, at_line, f"Atoms section has {len(rows)} lines, the header says "
                                     f"{n_atoms} atoms (truncated file?)")
    table = _table(rows, 2 + len(fields), path, "Atoms")
    col = {name: 2 + i for i, name in enumerate(fields)}
    ids = table[:, 0].astype(np.int64)
    if len(np.unique(ids)) != len(ids):
        dup = int(ids[np.flatnonzero(np.diff(np.sort(ids)) == 0)[0]])
        raise located(path, at_line, f"atom id {dup} appears twice in the Atoms section")
    diam = table[:, col["diameter"]]
    if np.any(diam <= 0):
        i = int(np.flatnonzero(diam <= 0)[0])
        raise located(path, rows[i][0], f"atom {int(ids[i])} has diameter {diam[i]:g}; the "
                                        "disks need a positive diameter")
    xyz = table[:, [col["x"], col["y"], col["z"]]]
    return _Atoms(ids, diam, xyz, style, vfields)


def _box(header: _Header, path: PathLike) -> tuple[np.ndarray, np.ndarray]:
    """(lower corner x y z, the 3x3 box matrix whose columns are the lattice vectors)."""
    bounds = header.bounds
    for ax in "xyz":
        if ax not in bounds:
            raise located(path, None, f"no '{ax}lo {ax}hi' line in the header")
    lo = np.array([bounds["x"][0], bounds["y"][0], bounds["z"][0]])
    length = np.array([bounds[ax][1] - bounds[ax][0] for ax in "xyz"])
    xy, xz, yz = header.tilt
    m3 = np.array([[length[0], xy, xz], [0.0, length[1], yz], [0.0, 0.0, length[2]]])
    return lo, m3


def _title_metadata(title: str) -> dict[str, Any]:
    """The timestep and units that ``write_data`` writes in the title line, where present."""
    meta: dict[str, Any] = {}
    if m := re.search(r"timestep\s*=\s*([0-9]+)", title):
        meta["timestep"] = int(m.group(1))
    if m := re.search(r"units\s*=\s*(\w+)", title):
        meta["units"] = m.group(1)
    return meta


def _read_velocities(section: _Section, atoms: _Atoms, plane: str | None,
                     axes: tuple[int, int, int], path: PathLike) -> dict[str, np.ndarray]:
    """The Velocities section, in the Atoms section's order, as in-plane velocities and, for
    styles that carry them, the angular velocities about the plane's normal."""
    a, b, normal = axes
    n_atoms = len(atoms.ids)
    v_line, _c, vrows = section
    if len(vrows) != n_atoms:
        raise located(path, v_line, f"Velocities section has {len(vrows)} lines for "
                                    f"{n_atoms} atoms (truncated file?)")
    vt = _table(vrows, 1 + len(atoms.velocity_fields), path, "Velocities")
    vcol = {name: 1 + i for i, name in enumerate(atoms.velocity_fields)}
    order = {int(i): r for r, i in enumerate(atoms.ids)}
    try:
        where = np.array([order[int(i)] for i in vt[:, 0]])
    except KeyError as exc:
        raise located(path, v_line, f"Velocities lists atom {exc.args[0]}, which the "
                                    "Atoms section does not") from None
    vel = np.zeros((n_atoms, 3))
    vel[where] = vt[:, [vcol["vx"], vcol["vy"], vcol["vz"]]]
    out = {"velocities": vel[:, [a, b]]}
    if "wz" in vcol:
        omega = np.zeros((n_atoms, 3))
        omega[where] = vt[:, [vcol["wx"], vcol["wy"], vcol["wz"]]]
        # a right-handed in-plane pair (x, y) or (y, z) keeps the sign; (x, z) flips it
        out["angular_velocities"] = omega[:, normal] * (1.0 if plane in (None, "xy", "yz")
                                                        else -1.0)
    return out


def read_lammps_data(path: PathLike, cell: Any = None, *, plane: str | None = None,
                     sort_by_id: bool = False, atom_style: str | None = None,
                     **opts: Any) -> Snapshot:
    """Read a LAMMPS data file (layout in the module docstring) as a Snapshot.

    ``atom_style`` replaces the style the Atoms section's comment names (needed for
    ``hybrid``); ``cell`` replaces the file's box; ``plane`` picks the analysed plane.
    Lengths in the file's units (SI for ``units si``).
    """
    if opts:
        raise located(path, None, f"unknown option(s) for LAMMPS data files: {sorted(opts)}")
    check_file(path)
    lines = read_lines(path)
    a, b, normal = plane_axes(plane, str(path))
    if not lines:
        raise located(path, None, "is empty")
    header = _read_header(lines, path)
    sections = _read_sections(lines, header.end, path)
    atoms = _read_atoms(sections, header.n_atoms, atom_style, path)
    lo, m3 = _box(header, path)
    h = cell_argument(cell, plane=plane, path=path)
    if h is None:
        h = cell_from_3x3(m3, plane=plane, source=f"{path}: the box")
    if plane is None:
        check_constant(atoms.xyz[:, normal], atoms.xyz[:, [a, b]], str(path), "xyz"[normal])
    positions = atoms.xyz[:, [a, b]] - lo[[a, b]]
    meta: dict[str, Any] = {"ids": atoms.ids.tolist(),
                            "atom_style": " ".join(atoms.style.split()),
                            **_title_metadata(lines[0])}
    fields_kw: dict[str, Any] = {}
    if "Velocities" in sections:
        fields_kw = _read_velocities(sections["Velocities"], atoms, plane, (a, b, normal), path)
    snap = make_snapshot(path, h, positions, atoms.diameters / 2.0, metadata=meta, **fields_kw)
    if sort_by_id:
        from . import sort_snapshot_by_id

        snap = sort_snapshot_by_id(snap)
    return snap
