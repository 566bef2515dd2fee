"""Helpers shared by the snapshot readers: file access, located errors, validation.

Every reader error is a :class:`voidfabric.errors.DataError` with a one-line message of the
form ``"<file>:<line>: <what is wrong>"`` (``"<file>: ..."`` where no line applies, e.g. a
missing file or a binary NPZ archive).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DataError
from ..snapshot import Snapshot

PathLike = str | os.PathLike


def located(path: PathLike, line: int | None, message: str) -> DataError:
    """Return a DataError whose message is ``"path:line: message"`` (one line)."""
    message = " ".join(str(message).split())  # one line, whatever the cause said
    where = f"{path}:{line}" if line is not None else f"{path}"
    return DataError(f"{where}: {message}")


def check_file(path: PathLike) -> Path:
    """Return ``path`` as a Path; raise DataError if it is missing or not a regular file."""
    p = Path(path)
    if not p.exists():
        raise DataError(f"{path}: no such file")
    if p.is_dir():
        raise DataError(f"{path}: is a directory, not a snapshot file")
    return p


def read_lines(path: PathLike) -> list[str]:
    """Read a text file as a list of lines (without newlines); undecodable bytes are an error."""
    p = check_file(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise DataError(f"{path}: cannot be read ({exc.strerror})") from None
    lines = raw.split(b"\n")
    out = []
    for k, b in enumerate(lines, start=1):
        try:
            out.append(b.decode("utf-8").rstrip("\r"))
        except UnicodeDecodeError:
            msg = "is not text (undecodable bytes); is this a binary file?"
            raise located(path, k, msg) from None
    if out and out[-1] == "":
        out.pop()
    return out


def iter_lines(path: PathLike) -> Iterator[tuple[int, str]]:
    """Yield ``(line_number, line)`` of a text file lazily (1-based numbers, no newline)."""
    p = check_file(path)
    with p.open("rb") as fh:
        for k, b in enumerate(fh, start=1):
            try:
                yield k, b.decode("utf-8").rstrip("\r\n")
            except UnicodeDecodeError:
                raise located(path, k, "is not text (undecodable bytes)") from None


def to_float(token: str, path: PathLike, line: int, what: str) -> float:
    """Parse one finite float; raise a located DataError naming ``what`` otherwise."""
    try:
        value = float(token)
    except ValueError:
        raise located(path, line, f"{what} {token!r} is not a number") from None
    if not np.isfinite(value):
        raise located(path, line, f"{what} is {token!r}; values must be finite")
    return value




def fast_table(rows: list[list[str]], columns: list[int]) -> np.ndarray | None:
    """Convert the given columns of equally long token rows to a finite float array at once.

    Returns None when any value is not a finite number; the caller then walks the rows one by
    one to report the first bad value with its line.
    """
    try:
        arr = np.array([[row[c] for c in columns] for row in rows], dtype=float)
    except (ValueError, IndexError):
        return None
    if arr.shape != (len(rows), len(columns)) or not np.all(np.isfinite(arr)):
        return None
    return arr


def check_cell(cell: Any, path: PathLike, line: int | None, origin: str = "cell") -> np.ndarray:
    """Validate a 2x2 cell matrix (finite, right-handed, non-singular); return it as an array."""
    try:
        h = np.array(cell, dtype=float)
    except (TypeError, ValueError):
        raise located(path, line, f"{origin} is not a 2x2 array of numbers") from None
    if h.shape == (4,):
        h = h.reshape(2, 2)
    if h.shape != (2, 2):
        raise located(path, line, f"{origin} has shape {h.shape}, expected (2, 2)")
    if not np.all(np.isfinite(h)):
        raise located(path, line, f"{origin} {h.tolist()} has a non-finite entry")
    det = float(np.linalg.det(h))
    scale = float(np.abs(h).max())
    if scale == 0.0 or abs(det) <= 1e-12 * scale * scale:
        raise located(path, line, f"{origin} {h.tolist()} is singular (det H = {det:.6g})")
    if det < 0:
        raise located(path, line, f"{origin} {h.tolist()} is left-handed (det H = {det:.6g} < 0)")
    return h


def cell_argument(cell: Any) -> np.ndarray | None:
    """Normalise a user's ``cell=`` argument: None, 4 numbers (h11 h12 h21 h22) or 2x2."""
    if cell is None:
        return None
    return check_cell(cell, "cell argument", None, origin="the cell argument")


def make_snapshot(path: PathLike, cell: np.ndarray, positions: np.ndarray, radii: np.ndarray,
                  **fields: Any) -> Snapshot:
    """Build a Snapshot named after ``path``.

    Positions already inside the cell (fractional coordinates in [0, 1), up to 1e-12 for
    rounding) are kept bit for bit, so that write -> read round trips are exact; others are
    wrapped by Snapshot.
    """
    cell = np.asarray(cell, dtype=float)
    positions = np.asarray(positions, dtype=float).reshape(-1, 2)
    wrap = True
    if positions.size and np.all(np.isfinite(positions)) and np.all(np.isfinite(cell)):
        try:
            s = np.linalg.solve(cell, positions.T).T
            eps = 1e-12  # inside up to rounding (recomputing s from wrapped x may round)
            wrap = not bool(np.all((s >= -eps) & (s < 1.0 + eps)))
        except np.linalg.LinAlgError:
            wrap = True
    meta = dict(fields.pop("metadata", None) or {})
    return Snapshot(cell, positions, np.asarray(radii, dtype=float), metadata=meta,
                    source=str(path), wrap=wrap, **fields)
