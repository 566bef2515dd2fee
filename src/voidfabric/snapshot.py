"""One packing state: a periodic parallelogram cell and the disks in it.

Conventions (SI units throughout):

* ``cell`` is the 2x2 matrix H whose *columns* are the lattice vectors (m).
  It must be right-handed (det H > 0).
* ``positions`` are absolute centre coordinates (N, 2) in m; fractional
  coordinates are ``s = H^-1 x``. Positions outside the cell are wrapped into
  it on construction (never rejected).
* ``radii`` (N,) in m, all > 0.
* Optional per-particle ``velocities`` (N, 2) in m/s and
  ``angular_velocities`` (N,) in rad/s; optional contacts: ``contacts`` (M, 2)
  particle index pairs (i, j), ``contact_shifts`` (M, 2) integer image shifts
  n such that the branch vector is ``x_j + H n - x_i``, and ``contact_forces``
  (M, 2) the force on i from j in N.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from . import cell as cell_geometry
from .errors import DataError

__all__ = ["Snapshot"]


def _as_array(name: str, value: Any, shape: tuple, source: str, dtype: type = float) -> np.ndarray:
    try:
        arr = np.array(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{source}: {name} is not numeric ({exc})") from None
    mismatch = any(s is not None and a != s for a, s in zip(arr.shape, shape, strict=False))
    if arr.ndim != len(shape) or mismatch:
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise DataError(f"{source}: {name} has shape {arr.shape}, expected {want}")
    if dtype is float and not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        where = tuple(int(b) for b in bad)
        raise DataError(f"{source}: {name} has a non-finite value at index {where}")
    return arr


@dataclass
class Snapshot:
    """A validated periodic 2D packing state (see the module docstring)."""

    cell: np.ndarray
    positions: np.ndarray
    radii: np.ndarray
    velocities: np.ndarray | None = None
    angular_velocities: np.ndarray | None = None
    contacts: np.ndarray | None = None
    contact_shifts: np.ndarray | None = None
    contact_forces: np.ndarray | None = None
    thickness: float | None = None
    metadata: dict = field(default_factory=dict)
    source: str = "snapshot"
    wrap: bool = True

    def __post_init__(self) -> None:
        src = self.source
        self.cell = _as_array("cell", self.cell, (2, 2), src)
        try:
            cell_geometry.checked_cell(self.cell)
        except DataError as exc:
            raise DataError(f"{src}: {exc}") from None
        det = float(np.linalg.det(self.cell))
        if det < 0:
            raise DataError(
                f"{src}: cell matrix {self.cell.tolist()} is left-handed (det H = {det:.6g} < 0);"
                " swap its columns"
            )
        self.positions = _as_array("positions", self.positions, (None, 2), src)
        n = self.positions.shape[0]
        if n == 0:
            raise DataError(f"{src}: the packing has no particles")
        self.radii = _as_array("radii", self.radii, (n,), src)
        if np.any(self.radii <= 0):
            i = int(np.argmax(self.radii <= 0))
            raise DataError(f"{src}: radius of particle {i} is {self.radii[i]:g}, must be > 0")
        if self.velocities is not None:
            self.velocities = _as_array("velocities", self.velocities, (n, 2), src)
        if self.angular_velocities is not None:
            self.angular_velocities = _as_array(
                "angular_velocities", self.angular_velocities, (n,), src
            )
        if self.contacts is not None:
            self.contacts = _as_array("contacts", self.contacts, (None, 2), src, dtype=np.int64)
            m = self.contacts.shape[0]
            if m and (self.contacts.min() < 0 or self.contacts.max() >= n):
                raise DataError(f"{src}: contacts refer to particles outside 0..{n - 1}")
            if self.contact_shifts is None:
                self.contact_shifts = np.zeros((m, 2), dtype=np.int64)
            self.contact_shifts = _as_array(
                "contact_shifts", self.contact_shifts, (m, 2), src, dtype=np.int64
            )
            if self.contact_forces is not None:
                self.contact_forces = _as_array("contact_forces", self.contact_forces, (m, 2), src)
        elif self.contact_forces is not None or self.contact_shifts is not None:
            raise DataError(f"{src}: contact forces or shifts given without contacts")
        if self.thickness is not None:
            self.thickness = float(self.thickness)
            if not np.isfinite(self.thickness) or self.thickness <= 0:
                raise DataError(f"{src}: thickness {self.thickness!r} must be > 0")
        if self.wrap:
            self.positions = cell_geometry.wrap(self.positions, self.cell)[0]

    @property
    def n(self) -> int:
        """Number of particles."""
        return int(self.positions.shape[0])

    @property
    def area(self) -> float:
        """Cell area det H (m^2)."""
        return cell_geometry.area(self.cell)

    @property
    def solid_area(self) -> float:
        """Total disk area (m^2)."""
        return cell_geometry.solid_area(self.radii)

    @property
    def void_ratio(self) -> float:
        """2D void ratio e = (cell area - disk area) / disk area (-)."""
        return cell_geometry.void_ratio(self.cell, self.radii)

    def copy(self, **changes: Any) -> Snapshot:
        """Return a deep copy, optionally with fields replaced."""
        out = replace(self, **changes)
        for name in ("cell", "positions", "radii", "velocities", "angular_velocities",
                     "contacts", "contact_shifts", "contact_forces"):
            v = getattr(out, name)
            if v is not None and v is getattr(self, name):
                setattr(out, name, v.copy())
        out.metadata = dict(self.metadata)
        return out

    def __repr__(self) -> str:
        return (f"Snapshot(n={self.n}, cell={self.cell.tolist()}, "
                f"void_ratio={self.void_ratio:.4f}, source={self.source!r})")
