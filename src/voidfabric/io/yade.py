"""Yade text exports (``yade.export.text`` / ``textExt``: ``x y z r`` per sphere).

Layout (SI units)::

    #format x_y_z_r                     Yade's own first line (optional)
    # cell h11 h12 h21 h22              2D cell H row by row (columns are lattice vectors), or
    # hSize Matrix3(a,b,c, d,e,f, g,h,i)  Yade's O.cell.hSize, row by row, any punctuation;
    #                                   its upper-left 2x2 block is taken
    0.1 0.2 0 0.05
    0.3 0.4 0 0.04 ...                  further columns (textExt attrs) are ignored

The 2D packing is the x-y plane: z is read (and must be numeric) but dropped. A ``cell=``
argument replaces any header cell; without either, reading fails with a clear error. Yade's
periodic cell has its origin at (0, 0); positions outside are wrapped.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from ..snapshot import Snapshot
from ._common import PathLike, check_cell, located, make_snapshot, read_lines, to_float
from .text import split_row

__all__ = ["read_yade"]

_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_WORD = re.compile(r"\b[A-Za-z_][A-Za-z_0-9]*\b")
_NAMES = ("x", "y", "z", "r")


def read_yade(path: PathLike, cell: Any = None, *, plane: str | None = None,
              sort_by_id: bool = False, **opts: Any) -> Snapshot:
    """Read a Yade ``x y z r`` text export; ``cell`` (2x2 or h11 h12 h21 h22, m) as above."""
    if opts:
        raise located(path, None, f"unknown option(s) for the yade format: {sorted(opts)}")
    lines = read_lines(path)
    header = None
    rows: list[int] = []
    data: list[list[float]] = []
    for k, raw in enumerate(lines, start=1):
        s = raw.strip()
        if not s:
            continue
        if s.startswith("#"):
            words = s[1:].split(None, 1)
            key = words[0].lower().rstrip(":") if words else ""
            rest = words[1] if len(words) > 1 else ""
            if key == "cell":
                toks = split_row(rest)
                if len(toks) != 4:
                    raise located(path, k, f"'# cell' needs 4 numbers h11 h12 h21 h22, "
                                           f"found {len(toks)}")
                header = check_cell([to_float(t, path, k, "cell entry") for t in toks], path, k)
            elif key in ("hsize", "periodic"):
                nums = _NUMBER.findall(_WORD.sub(" ", rest))  # drop "Matrix3" and the like
                if len(nums) != 9:
                    raise located(path, k, f"'# hSize' needs the 9 entries of Yade's "
                                           f"O.cell.hSize, found {len(nums)}")
                m = np.array([to_float(t, path, k, "hSize entry") for t in nums]).reshape(3, 3)
                header = check_cell(m[:2, :2], path, k, origin="hSize (x-y block)")
            continue
        toks = split_row(s)
        if len(toks) < 4:
            raise located(path, k, f"{len(toks)} values, expected at least 4 (x y z r); "
                                   f"missing column {_NAMES[len(toks)]!r}")
        data.append([to_float(t, path, k, f"column {name!r}") for t, name in
                     zip(toks[:4], _NAMES, strict=True)])
        rows.append(k)
    if cell is not None:
        h = check_cell(cell, path, None, origin="the cell argument")
    elif header is not None:
        h = header
    else:
        raise located(path, None, "no periodic cell: a Yade text export does not store it; "
                                  "pass cell=[h11, h12, h21, h22] (CLI: --cell) or add a "
                                  "'# cell h11 h12 h21 h22' line")
    if not data:
        raise located(path, len(lines) or 1, "no data rows (the packing has no particles)")
    arr = np.array(data)
    radii = arr[:, 3]
    if np.any(radii <= 0):
        i = int(np.argmax(radii <= 0))
        raise located(path, rows[i], f"radius {radii[i]:g} must be > 0")
    return make_snapshot(path, h, arr[:, :2], radii, metadata={"format": "yade"})
