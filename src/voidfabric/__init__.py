"""voidfabric: DEM of undrained cyclic simple shear and the particle-void fabric of 2D packings.

The public API is small and stable (the heavy modules are imported on first use, so
``import voidfabric`` stays fast):

* ``describe`` -- particle-void descriptors (e_d, theta_d, e_L, E_d, A_d, ...)
  of a periodic packing, from arrays or a ``Snapshot``;
* ``Snapshot`` -- one packing state (cell, positions, radii, ...);
* ``read_snapshot`` / ``write_snapshot`` -- snapshot files;
* ``iter_snapshots`` -- stream every frame of a trajectory (LAMMPS dumps);
* ``describe_trajectory`` -- descriptors of every frame, one row per frame;
* ``run`` / ``load_run`` -- run the cyclic simple shear test and read its records.
"""

import typing as _typing
from collections.abc import Callable as _Callable
from collections.abc import Iterator as _Iterator
from os import PathLike as _PathLike

from ._version import __version__
from .errors import (
    ConfigError,
    DataError,
    RunLockedError,
    RunStoreError,
    VoidfabricError,
    WriteError,
)
from .snapshot import Snapshot

if _typing.TYPE_CHECKING:  # for the signatures only: imported lazily below
    import pandas

    from .config import RunConfig
    from .fabric.descriptors import Description
    from .protocols.prepare import Prepared
    from .store import Run

__all__ = [
    "__version__",
    "ConfigError",
    "DataError",
    "RunLockedError",
    "RunStoreError",
    "Snapshot",
    "VoidfabricError",
    "WriteError",
    "describe",
    "describe_trajectory",
    "iter_snapshots",
    "load_run",
    "read_snapshot",
    "run",
    "write_snapshot",
]


def describe(positions: "_typing.Any", radii: "_typing.Any" = None, cell: "_typing.Any" = None,
             method: str = "fast", *, plane: str | None = None, check: bool = True,
             threads: int | None = None) -> "Description":
    """Particle-void descriptors of a periodic 2D packing.

    Parameters
    ----------
    positions : (N, 2) centres (m), (N, 3) centres with a constant third coordinate (any
        third coordinate with ``plane``), a ``Snapshot`` or an OVITO ``DataCollection``
        (then omit ``radii`` and ``cell``; :mod:`voidfabric.io.ovito`). Centres outside the
        cell are wrapped into it.
    radii : (N,) radii (m), > 0.
    cell : the cell (m): a 2x2 matrix H (columns = lattice vectors, det H > 0), a 3x3 matrix
        (Yade ``hSize``, freud ``to_matrix()``), 4 numbers h11 h12 h21 h22, LAMMPS bounds
        ``{"xlo":..., "xhi":..., "ylo":..., "yhi":..., "xy":...}``, or a freud ``Box``.
    method : "fast" (compiled kernel, default) or "qhull" (scipy reference route).
    plane : "xy", "xz" or "yz": the plane of (N, 3) positions and of a 3x3 cell to analyse.
    check : refuse implausible packings (overlaps beyond a bound, coincident centres).
    threads : threads of the fast tessellation (default None: one below 25,000 particles per
        thread, else the CPUs this process may use); the result is the same, bit for bit,
        for every count.

    Returns
    -------
    Description
        Per particle, in input order: ``e_d``, ``theta_d`` (rad, NaN where undefined),
        ``e_L``, ``cell_areas`` (m^2); for the packing: ``E_d``, ``A_d`` (signed), ``Theta_d``
        (rad), ``fabric_tensor``; ``gamma_fit()``, ``orientation_histogram()``.

    Raises
    ------
    DataError
        Malformed or implausible input (the message says what and where).
    """
    from .fabric import describe as _describe

    if all(hasattr(positions, a) for a in ("particles", "cell", "attributes")):
        from .io.ovito import snapshot_from_ovito  # imported only for OVITO's data

        positions, plane = snapshot_from_ovito(positions, plane=plane), None
    return _describe(positions, radii, cell, method, plane=plane, check=check, threads=threads)


def read_snapshot(path: "str | _PathLike[str]", format: str | None = None,
                  cell: "_typing.Any" = None, **opts: "_typing.Any") -> Snapshot:
    """Read one packing state from ``path``.

    ``format``: json, text, npz, hdf5, lammps, yade or vtk (None: from the extension and the
    content). ``cell``: a cell matrix H (m) that replaces the file's (needed for a Yade export
    without a cell header). Options: ``frame=`` (LAMMPS; 0 the first, -1 the last),
    ``plane=`` ("xy", "xz", "yz" for 3D coordinates), ``sort_by_id=True`` (particles in id
    order instead of file order). Raises ``DataError`` naming the file and line.
    """
    from .io import read_snapshot as _read

    return _read(path, format, cell, **opts)


def iter_snapshots(path: "str | _PathLike[str]", format: str | None = None,
                   cell: "_typing.Any" = None, **opts: "_typing.Any") -> _Iterator[Snapshot]:
    """Yield every frame of ``path`` as a ``Snapshot``, streaming (several for a LAMMPS dump,
    one for the other formats). Options as for ``read_snapshot`` except ``frame=``; each
    snapshot's ``metadata`` carries ``timestep``, ``time`` (where the dump has it), ``frame``
    and ``ids``."""
    from .io import iter_snapshots as _iter

    return _iter(path, format, cell, **opts)


def describe_trajectory(path: "str | _PathLike[str]", out: "str | _PathLike[str] | None" = None,
                        *, format: str | None = None, cell: "_typing.Any" = None,
                        plane: str | None = None, sort_by_id: bool = False,
                        method: str = "fast", check: bool = True, per_particle: bool = False,
                        workers: int | None = None, resume: bool = False,
                        progress: bool = False, chunk: int = 16,
                        on_frame: "_Callable[[dict], None] | None" = None
                        ) -> "pandas.DataFrame":
    """Describe every frame of ``path``; return the series, one row per frame, as a pandas
    DataFrame (E_d, A_d, Theta_d in rad, mean e_L, ...).

    ``out``: an optional ``.csv`` or ``.h5`` file the rows are streamed to (``per_particle``:
    also the per-particle arrays, ``.h5`` only; ``resume``: continue an interrupted ``out``).
    ``format``, ``cell``, ``plane``, ``sort_by_id`` as for ``read_snapshot``; ``method``,
    ``check`` as for ``describe``. ``workers``: processes describing frames (None: the idle
    CPUs); the rows are the same whatever the count. ``progress``: a progress bar;
    ``chunk``: frames per task; ``on_frame``: called with each row in frame order.
    """
    from .io.trajectory import describe_trajectory as _dt

    return _dt(path, out, format=format, cell=cell, plane=plane, sort_by_id=sort_by_id,
               method=method, check=check, per_particle=per_particle, workers=workers,
               resume=resume, progress=progress, chunk=chunk, on_frame=on_frame)


def write_snapshot(snapshot: Snapshot, path: "str | _PathLike[str]",
                   format: str | None = None) -> None:
    """Write ``snapshot`` to ``path`` as json, text, npz or hdf5 (None: from the extension).
    Floats are stored exactly: reading the file back gives equal arrays."""
    from .io import write_snapshot as _write

    return _write(snapshot, path, format)


def run(config: "RunConfig | str | _PathLike[str] | dict | None" = None,
        out: "str | _PathLike[str] | None" = None, *, resume: bool = False,
        progress: "bool | _Callable[[dict[str, _typing.Any]], None]" = False,
        prepared: "Prepared | None" = None, **overrides: "_typing.Any") -> "Run":
    """Run (or, with ``resume=True``, continue) an undrained cyclic simple shear test.

    Parameters
    ----------
    config : a ``RunConfig``, a TOML file, a nested dict, or None: the default case (Dr62 at
        CSR 0.25, 4,000 disks), or the preset named by ``sample="Dr46"|"Dr62"|"Dr74"`` or
        ``quick=True``.
    out : the run folder (default: a new folder under ``runs/`` named after the case; an
        existing non-empty folder is refused). With ``resume=True``, the folder to continue.
    resume : continue the run in ``out`` from its last checkpoint (bit for bit the records of
        an uninterrupted run); ``config`` and ``overrides`` must then be empty.
    progress : True for the terminal display, or a callable receiving each progress event
        (:class:`voidfabric.protocols.progress.ProgressEvent`).
    prepared : shear this consolidated sample instead of preparing one.
    **overrides : configuration values, by short name (``csr=0.28``, ``particles=1000``,
        ``seed=2``, ``post_cycles=5``) or dotted (``**{"test.max_cycles": 100}``).

    Returns
    -------
    Run
        The run folder, opened: ``series`` (pandas, SI units), ``events``, ``snapshots``,
        ``status``, ``config``.

    Raises
    ------
    ConfigError, RunStoreError
        Bad input (one line naming the field or folder).
    """
    from .protocols import run_test

    return run_test(config, out, resume=resume, progress=progress, prepared=prepared,
                    **overrides)


def load_run(path: "str | _PathLike[str]", *, check_snapshots: bool = True) -> "Run":
    """Open a run folder: ``config``, ``series`` (a pandas DataFrame, SI units in
    ``series.attrs["units"]``), ``snapshots``, ``events``, ``status``.

    Read-only and lock-free: a run can be read while it writes, and the result is a consistent
    prefix of it. ``check_snapshots`` opens every snapshot file's header to verify it. Raises
    ``RunStoreError`` naming the file when the folder is missing, damaged or inconsistent.
    """
    from .store import load_run as _load

    return _load(path, check_snapshots=check_snapshots)
