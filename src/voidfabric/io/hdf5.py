"""The run store's HDF5 snapshot files (``.h5``, ``.hdf5``), readable as any other format.

Layout (one snapshot per file, SI units; written by :func:`voidfabric.store.write_snapshot_h5`):
datasets ``cell`` (2, 2), ``positions`` (N, 2), ``radii`` (N,), and optionally
``velocities``, ``angular_velocities``, ``contacts``, ``contact_shifts``, ``contact_forces``;
attributes ``thickness`` (m), ``metadata`` (a JSON object) and ``source``. A run's snapshots
(``RUN/snapshots/snap_*.h5``) are such files, so ``voidfabric describe`` reads them directly.
"""

from __future__ import annotations

from typing import Any

from ..errors import DataError
from ..snapshot import Snapshot
from ._common import PathLike, cell_argument, check_file, located

__all__ = ["read_hdf5", "write_hdf5", "HDF5_SIGNATURE"]

#: the first eight bytes of every HDF5 file
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def read_hdf5(path: PathLike, cell: Any = None, **opts: Any) -> Snapshot:
    """Read a run-store snapshot file; ``cell``, when given, replaces the file's cell."""
    if opts:
        raise located(path, None, f"unknown option(s) for the hdf5 format: {sorted(opts)}")
    check_file(path)
    from ..store import read_snapshot_h5

    try:
        snap = read_snapshot_h5(path)
    except DataError as exc:  # RunStoreError: keep its one line, name the file once
        msg = str(exc)
        prefix = f"{path}: "
        raise located(path, None, msg[len(prefix):] if msg.startswith(prefix) else msg
                      ) from None
    h = cell_argument(cell)
    if h is not None:
        snap = Snapshot(h, snap.positions, snap.radii, velocities=snap.velocities,
                        angular_velocities=snap.angular_velocities, contacts=snap.contacts,
                        contact_shifts=snap.contact_shifts, contact_forces=snap.contact_forces,
                        thickness=snap.thickness, metadata=snap.metadata, source=str(path))
    return snap


def write_hdf5(snapshot: Snapshot, path: PathLike) -> None:
    """Write ``snapshot`` in the run store's HDF5 layout (atomically)."""
    from ..store import write_snapshot_h5

    write_snapshot_h5(path, snapshot)
