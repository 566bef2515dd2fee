"""Plain-text table snapshots (``.txt``, ``.dat``, ``.csv``).

Layout (SI units: m, m/s, rad/s)::

    # any comment
    # cell h11 h12 h21 h22          the cell matrix H row by row (its columns are the
    #                               lattice vectors); required unless cell= is given
    # columns x y r vx vy omega     optional; default "x y r"
    # particles 3                   optional; the row count is then checked
    # thickness 0.001               optional (m)
    # meta key value                optional; value parsed as JSON where possible
    0.10 0.20 0.05
    0.30 0.40 0.04
    0.70 0.80 0.05

* Directives are comment lines whose first word after ``#`` is ``cell``, ``columns``,
  ``particles``, ``thickness`` or ``meta`` (case-insensitive); other comment lines and blank
  lines are ignored. Values may be separated by blanks and/or commas.
* Known column names: ``x``, ``y`` (required), ``r`` or ``radius`` or ``d`` or ``diameter``
  (one required), ``vx``, ``vy``, ``omega``. Other declared columns are kept, as lists, in
  ``metadata["extra_columns"]``.
* In place of ``# columns``, the first non-comment line may name the columns
  (``x,y,r`` as in a CSV header).
* Rows keep their order: particle i is the i-th data row.
"""

from __future__ import annotations

import json
import re
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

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

__all__ = ["read_text", "write_text"]

_SPLIT = re.compile(r"[,\s]+")
_RADIUS = ("r", "radius")
_DIAMETER = ("d", "diameter")
_KNOWN = {"x", "y", "r", "radius", "d", "diameter", "vx", "vy", "omega"}


def split_row(line: str) -> list[str]:
    """Split a data row on blanks and commas."""
    return [t for t in _SPLIT.split(line.strip()) if t]


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _parse_columns(names: list[str], path: PathLike, line: int) -> list[str]:
    names = [n.lower() for n in names]
    if len(set(names)) != len(names):
        raise located(path, line, f"duplicate column names in {' '.join(names)}")
    missing = [c for c in ("x", "y") if c not in names]
    if not any(n in names for n in _RADIUS + _DIAMETER):
        missing.append("r (or radius, d, diameter)")
    if missing:
        raise located(path, line, f"columns {' '.join(names)} lack {', '.join(missing)}")
    return names


@dataclass
class _Layout:
    """What the directives and rows of a text table say, collected line by line."""

    cell: np.ndarray | None = None
    columns: list[str] = field(default_factory=lambda: ["x", "y", "r"])
    columns_line: int | None = None
    n_declared: int | None = None
    n_line: int | None = None
    thickness: float | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    rows: list[tuple[int, list[str]]] = field(default_factory=list)  # (line, tokens)


def _directive(layout: _Layout, key: str, rest: str, path: PathLike, k: int) -> None:
    """Apply one ``# key rest`` comment line (line ``k``) to ``layout``; other keys are
    comments and change nothing."""
    if layout.rows and key in ("cell", "columns", "particles"):
        raise located(path, k, f"'# {key}' must come before the data rows")
    if key == "cell":
        toks = split_row(rest)
        if len(toks) != 4:
            raise located(path, k, f"'# cell' needs 4 numbers h11 h12 h21 h22, "
                                   f"found {len(toks)}")
        vals = [to_float(t, path, k, "cell entry") for t in toks]
        layout.cell = check_cell(vals, path, k)
    elif key == "columns":
        layout.columns = _parse_columns(split_row(rest), path, k)
        layout.columns_line = k
    elif key == "particles":
        try:
            layout.n_declared = int(rest.strip())
        except ValueError:
            msg = f"'# particles' needs an integer, got {rest!r}"
            raise located(path, k, msg) from None
        layout.n_line = k
    elif key == "thickness":
        layout.thickness = to_float(rest.strip(), path, k, "thickness")
        if layout.thickness <= 0:
            raise located(path, k, f"thickness {layout.thickness:g} must be > 0")
    elif key == "meta":
        parts = rest.split(None, 1)
        if parts:
            value = parts[1] if len(parts) > 1 else ""
            try:
                layout.meta[parts[0]] = json.loads(value)
            except ValueError:
                layout.meta[parts[0]] = value


def _scan(lines: list[str], path: PathLike) -> _Layout:
    """Walk the lines once: directives, an optional CSV-style header row, the data rows."""
    layout = _Layout()
    for k, raw in enumerate(lines, start=1):
        s = raw.strip()
        if not s:
            continue
        if s.startswith("#"):
            words = s[1:].split(None, 1)
            if words:
                rest = words[1] if len(words) > 1 else ""
                _directive(layout, words[0].lower().rstrip(":"), rest, path, k)
            continue
        toks = split_row(s)
        if (not layout.rows and layout.columns_line is None
                and not any(_is_number(t) for t in toks)):
            layout.columns = _parse_columns(toks, path, k)  # a CSV-style header row
            layout.columns_line = k
            continue
        layout.rows.append((k, toks))
    return layout


def _values(rows: list[tuple[int, list[str]]], columns: list[str], path: PathLike
            ) -> np.ndarray:
    """The data rows as a float array, one column per declared name; the first row of the
    wrong width or the first value that is not a finite number is reported with its line."""
    ncol = len(columns)
    for k, toks in rows:
        if len(toks) < ncol:
            raise located(path, k, f"{len(toks)} values, expected {ncol} "
                                   f"({' '.join(columns)}); missing column {columns[len(toks)]!r}")
        if len(toks) > ncol:
            raise located(path, k, f"{len(toks)} values, expected {ncol} ({' '.join(columns)});"
                                   " declare extra columns with '# columns ...'")
    data = fast_table([toks for _, toks in rows], list(range(ncol)))
    if data is None:  # find and report the first bad value
        data = np.empty((len(rows), ncol))
        for i, (k, toks) in enumerate(rows):
            for j, t in enumerate(toks):
                data[i, j] = to_float(t, path, k, f"column {columns[j]!r}")
    return data


def _radii(col: dict[str, np.ndarray], rows: list[tuple[int, list[str]]], path: PathLike
           ) -> np.ndarray:
    """The radii (m) from an ``r``/``radius`` column or half a ``d``/``diameter`` column;
    every one must be positive."""
    rname = next((n for n in _RADIUS if n in col), None)
    radii = col[rname] if rname else 0.5 * col[next(n for n in _DIAMETER if n in col)]
    bad = np.flatnonzero(radii <= 0)
    if bad.size:
        i = int(bad[0])
        raise located(path, rows[i][0], f"radius {radii[i]:g} must be > 0")
    return radii


def read_text(path: PathLike, cell: Any = None, **opts: Any) -> Snapshot:
    """Read a plain-text table snapshot (layout in the module docstring).

    ``cell`` (2x2 or h11 h12 h21 h22, m), when given, replaces the file's ``# cell`` line.
    """
    if opts:
        raise located(path, None, f"unknown option(s) for the text format: {sorted(opts)}")
    lines = read_lines(path)
    layout = _scan(lines, path)
    rows, columns = layout.rows, layout.columns
    if cell is not None:
        h = cell_argument(cell, path=path)
    elif layout.cell is not None:
        h = layout.cell
    else:
        raise located(path, None, "no cell: add a '# cell h11 h12 h21 h22' line before the "
                                  "data, or pass cell=")
    if not rows:
        raise located(path, len(lines) or 1, "no data rows (the packing has no particles)")
    data = _values(rows, columns, path)
    if layout.n_declared is not None and layout.n_declared != len(rows):
        last = rows[-1][0]
        raise located(path, last, f"{len(rows)} data rows but '# particles "
                                  f"{layout.n_declared}' (line {layout.n_line}); truncated file?")
    col = {name: data[:, j] for j, name in enumerate(columns)}
    radii = _radii(col, rows, path)
    positions = np.column_stack([col["x"], col["y"]])
    velocities = None
    if "vx" in col or "vy" in col:
        velocities = np.column_stack([col.get("vx", np.zeros(len(rows))),
                                      col.get("vy", np.zeros(len(rows)))])
    meta = layout.meta
    extra = {n: col[n].tolist() for n in columns if n not in _KNOWN}
    if extra:
        meta["extra_columns"] = extra
    return make_snapshot(path, h, positions, radii, velocities=velocities,
                         angular_velocities=col.get("omega"), thickness=layout.thickness,
                         metadata=meta)


def _fmt(v: float) -> str:
    return repr(float(v))


def write_text(snapshot: Snapshot, path: PathLike, delimiter: str | None = None) -> None:
    """Write ``snapshot`` as a text table; ``.csv`` files use commas, others blanks.

    Floats are written with ``repr`` so that reading the file back gives the same numbers
    bit for bit. Contacts are not part of this format and are dropped (with a warning).
    """
    sep = delimiter if delimiter is not None else ("," if str(path).lower().endswith(".csv")
                                                   else " ")
    if snapshot.contacts is not None and len(snapshot.contacts):
        warnings.warn(f"{path}: the text format holds no contacts; {len(snapshot.contacts)} "
                      "contacts dropped (use json or npz to keep them)", stacklevel=3)
    h = snapshot.cell
    cols = ["x", "y", "r"]
    arrays = [snapshot.positions[:, 0], snapshot.positions[:, 1], snapshot.radii]
    if snapshot.velocities is not None:
        cols += ["vx", "vy"]
        arrays += [snapshot.velocities[:, 0], snapshot.velocities[:, 1]]
    if snapshot.angular_velocities is not None:
        cols.append("omega")
        arrays.append(snapshot.angular_velocities)
    out = ["# voidfabric snapshot, text table (SI units)",
           "# cell " + " ".join(_fmt(v) for v in (h[0, 0], h[0, 1], h[1, 0], h[1, 1])),
           f"# particles {snapshot.n}"]
    if snapshot.thickness is not None:
        out.append(f"# thickness {_fmt(snapshot.thickness)}")
    for key, value in snapshot.metadata.items():
        if key in ("format", "extra_columns") or not re.fullmatch(r"\S+", str(key)):
            continue
        try:
            out.append(f"# meta {key} {json.dumps(value, allow_nan=False)}")
        except (TypeError, ValueError):
            continue
    out.append("# columns " + " ".join(cols))
    table = np.column_stack(arrays)
    out.extend(sep.join(_fmt(v) for v in row) for row in table)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(out) + "\n")
