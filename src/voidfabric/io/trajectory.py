"""Describe every frame of a trajectory (a multi-frame LAMMPS dump, or any snapshot file).

``describe_trajectory(path, out=None, ...)`` streams the frames (:func:`voidfabric.io.
iter_snapshots`), describes each (:func:`voidfabric.fabric.describe`) and returns a pandas
DataFrame with one row per frame, columns (units in the names where there are any):

=================  ===========================================================
``frame``          0-based frame index in the file
``timestep``       the dump's timestep (-1 where the file has none)
``time_s``         ``ITEM: TIME`` (s, with ``units si``; NaN where absent)
``n_particles``    particles
``void_ratio``     (cell area - disk area) / disk area
``E_d``            mean e_d
``A_d``            signed A_d (``abs_A_d`` its modulus)
``Theta_d``        principal direction of the orientation fabric (rad, NaN if undefined)
``e_L_mean``       mean local void ratio
``Z``              coordination number 2 N_c / N_p where the file has contacts, else NaN
=================  ===========================================================

The descriptor columns and their units are those of a run's fabric series
(:mod:`voidfabric.fabric.series`); ``DataFrame.attrs["units"]`` gives each column's unit
(``"-"`` dimensionless).

With ``out`` the rows are also written as they come, to ``.csv`` (one header line, then one
line per frame, flushed) or ``.h5``/``.hdf5`` (h5py: one table ``series``, a resizable compound
dataset that ``pandas.read_hdf(path, "series")`` reads, attribute ``units`` a JSON object
column -> unit; with ``per_particle=True`` also group
``frames/NNNNNNNN`` per frame with ``ids``, ``x_m``, ``y_m``, ``radius_m``, ``e_d``,
``theta_d_rad``, ``e_L``, ``cell_area_m2``, particles in the file's order unless
``sort_by_id``). The rows go to a hidden file beside ``out``, renamed onto ``out`` once every
frame is written: a run that fails (a bad frame, a full disk, an interrupt) leaves no partial
output, and an existing ``out`` stays as it was. ``resume=True`` writes into ``out`` itself, so
that an interrupted run can be continued: an existing ``out`` is continued (the frames already
written, checked against the file's timesteps, are skipped, a partly written last CSV line
dropped).

``workers > 1`` describes frames in that many processes (uncompressed dumps: the file is
indexed, atoms skipped, while chunks of ``chunk`` frames are handed out in order); the result
is the same, row for row, as with one worker. The default ``workers=None`` uses the CPUs
not already busy (:func:`auto_workers`: available CPUs minus the load average) for
a dump of more than ``2 chunk`` frames, one process otherwise. ``progress=True`` shows a
rich progress bar on the terminal.
"""

from __future__ import annotations

import contextlib
import math
import os
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from .._jit import limit_blas_threads
from .._safefs import staged_file
from ..errors import ConfigError, DataError
from ..fabric.descriptors import Description, describe_snapshot
from ..fabric.series import FABRIC_COLUMNS, FABRIC_UNITS, fabric_row
from ..parallel import idle_cpus
from ..snapshot import Snapshot
from ._common import PathLike, check_file, compression_of

__all__ = ["SERIES_COLUMNS", "SERIES_UNITS", "auto_workers", "describe_trajectory", "frame_row"]

SERIES_COLUMNS = ("frame", "timestep", "time_s", *FABRIC_COLUMNS)
SERIES_UNITS = {"frame": "-", "timestep": "-", "time_s": "s",
                **{c: unit for c, (unit, _) in FABRIC_UNITS.items()}}
#: integer columns (the rest are float64)
_INT_COLUMNS = ("frame", "timestep", "n_particles")
#: per-particle datasets (named with their units, as the per-particle CSV of ``describe``)
PARTICLE_FIELDS = {"ids": "-", "x_m": "m", "y_m": "m", "radius_m": "m", "e_d": "-",
                   "theta_d_rad": "rad", "e_L": "-", "cell_area_m2": "m^2"}


def frame_row(snap: Snapshot, d: Description, frame: int) -> dict[str, float]:
    """The series row of one described frame (see the module docstring)."""
    meta = snap.metadata
    t = meta.get("time")
    return {"frame": frame, "timestep": int(meta.get("timestep", -1)),
            "time_s": float(t) if t is not None else math.nan, **fabric_row(snap, d)}


def particle_arrays(snap: Snapshot, d: Description) -> dict[str, np.ndarray]:
    """Per-particle arrays of one frame, in the snapshot's particle order."""
    ids = snap.metadata.get("ids")
    ids = np.asarray(ids, dtype=np.int64) if ids is not None else np.arange(snap.n)
    return {"ids": ids, "x_m": snap.positions[:, 0], "y_m": snap.positions[:, 1],
            "radius_m": snap.radii, "e_d": d.e_d, "theta_d_rad": d.theta_d, "e_L": d.e_L,
            "cell_area_m2": d.cell_areas}


# ----------------------------------------------------------------------------- outputs
class _CsvOut:
    def __init__(self, path: Path, resume: bool) -> None:
        self.path = path
        self.done: list[int] = []
        if resume and path.exists():
            self.done = _csv_resume(path)
            self.fh = _open(path, "a")
        else:
            self.fh = _open(path, "w")
            self.fh.write(",".join(SERIES_COLUMNS) + "\n")
            self.fh.flush()

    def add(self, row: dict, particles: dict | None) -> None:
        cells = []
        for c in SERIES_COLUMNS:
            v = row[c]
            if isinstance(v, int | np.integer):
                cells.append(str(int(v)))
            else:
                cells.append(repr(float(v)) if math.isfinite(v) else "nan")
        self.fh.write(",".join(cells) + "\n")
        self.fh.flush()

    def close(self) -> None:
        self.fh.close()


def _open(path: Path, mode: str):
    try:
        return open(path, mode, encoding="utf-8")
    except OSError as exc:
        raise DataError(f"{path}: cannot write the series ({exc.strerror or exc})") from None


def _csv_resume(path: Path) -> list[int]:
    """Timesteps of the complete rows of an existing series CSV; drops a partial last line."""
    raw = path.read_bytes()
    if not raw.endswith(b"\n"):
        cut = raw.rfind(b"\n") + 1
        with open(path, "r+b") as fh:
            fh.truncate(cut)
        raw = raw[:cut]
    lines = raw.decode("utf-8").splitlines()
    if not lines or lines[0].split(",") != list(SERIES_COLUMNS):
        raise DataError(f"{path}: is not a series written by describe_trajectory (header "
                        f"{lines[0][:60] if lines else ''!r}); cannot resume")
    k = SERIES_COLUMNS.index("timestep")
    return [int(ln.split(",")[k]) for ln in lines[1:] if ln]


_H5_DTYPE = np.dtype([(c, "i8" if c in _INT_COLUMNS else "f8") for c in SERIES_COLUMNS])


class _H5Out:
    """The series as one resizable compound dataset ``series`` (a table PyTables and
    ``pandas.read_hdf(path, "series")`` read), attribute ``units`` a JSON object."""

    def __init__(self, path: Path, resume: bool, per_particle: bool) -> None:
        import json

        import h5py

        self.path = path
        self.per_particle = per_particle
        exists = resume and path.exists()
        try:
            self.f = h5py.File(path, "a" if exists else "w")
        except OSError as exc:
            raise DataError(f"{path}: cannot write the series ({exc})") from None
        if "series" in self.f and (not isinstance(self.f["series"], h5py.Dataset)
                                   or self.f["series"].dtype != _H5_DTYPE):
            self.f.close()
            raise DataError(f"{path}: its 'series' is not a series written by "
                            "describe_trajectory; cannot resume")
        if "series" not in self.f:
            ds = self.f.create_dataset("series", shape=(0,), maxshape=(None,), dtype=_H5_DTYPE,
                                       chunks=(256,))
            ds.attrs["units"] = json.dumps(SERIES_UNITS)
            ds.attrs["unit_system"] = "SI"
        self.ds = self.f["series"]
        m = self.ds.shape[0]
        self.done = [int(v) for v in self.ds["timestep"][:m]] if m else []
        if per_particle:
            fr = self.f.require_group("frames")
            for name in list(fr):
                if int(name) >= m:  # written before a kill, its row not yet
                    del fr[name]
        self.f.attrs["layout"] = "voidfabric trajectory series v3"

    def add(self, row: dict, particles: dict | None) -> None:
        k = self.ds.shape[0]
        if self.per_particle and particles is not None:
            grp = self.f.require_group("frames").create_group(f"{k:08d}")
            for name, arr in particles.items():
                grp.create_dataset(name, data=arr).attrs["units"] = PARTICLE_FIELDS[name]
            grp.attrs["timestep"] = row["timestep"]
        rec = np.zeros(1, dtype=_H5_DTYPE)
        for c in SERIES_COLUMNS:
            rec[c] = row[c]
        self.ds.resize((k + 1,))
        self.ds[k] = rec[0]
        self.f.flush()

    def close(self) -> None:
        self.f.close()


def _output(out: PathLike | None, resume: bool, per_particle: bool,
            into: Path | None = None):
    """The sink writing the series to ``out`` (its format from its extension), or to the file
    ``into`` in that format (a staged file renamed onto ``out`` at the end)."""
    if out is None:
        if per_particle:
            raise ConfigError("per_particle=True needs an .h5 output (out=...)")
        return None
    ext = Path(out).suffix.lower()
    p = Path(out) if into is None else into
    if ext == ".csv":
        if per_particle:
            raise ConfigError(f"{out}: per-particle arrays go to HDF5; use an .h5 output")
        return _CsvOut(p, resume)
    if ext in (".h5", ".hdf5"):
        return _H5Out(p, resume, per_particle)
    raise ConfigError(f"{out}: unknown series output {ext or '(none)'!r}; use .csv or .h5")


# ----------------------------------------------------------------------------- frames
def _describe_one(snap: Snapshot, frame: int, method: str, check: bool, per_particle: bool,
                  reuse: dict | None = None) -> tuple[dict, dict | None]:
    """Row (and per-particle arrays) of one frame; ``reuse``: scratch kept from frame to
    frame (the tessellation's arrays: nothing of it is kept in the row or the arrays)."""
    try:
        d = describe_snapshot(snap, method=method, check=check, reuse=reuse)
    except DataError as exc:
        ts = snap.metadata.get("timestep")
        raise DataError(f"frame {frame}" + (f" (timestep {ts})" if ts is not None else "")
                        + f": {exc}") from None
    return frame_row(snap, d, frame), (particle_arrays(snap, d) if per_particle else None)


_worker_blas_limited = False  # a frame worker: all its BLAS libraries loaded and limited


def _chunk_worker(args: tuple) -> list[tuple[dict, dict | None]]:
    """Describe ``count`` frames from ``entry`` on: one task of a frame worker process. The
    workers are the parallelism, so their BLAS stays on one thread (left alone, a large
    frame's coordinate products start BLAS threads that spin on the other workers' cores):
    numpy's from the start, scipy's once the first frame has loaded it."""
    global _worker_blas_limited
    (path, entry, count, cell, plane, sort_by_id, method, check, per_particle) = args
    from .lammps import DumpReader

    limit_blas_threads()

    out = []
    reuse: dict = {}
    with DumpReader(path, cell=cell, plane=plane, sort_by_id=sort_by_id,
                    offset=entry["offset"], line=entry["line"], frame=entry["frame"],
                    units=entry["units"], warn_precision=False, velocities=False) as rd:
        for k in range(count):
            snap = rd.read()
            if snap is None:  # pragma: no cover - the index said it is there
                break
            out.append(_describe_one(snap, entry["frame"] + k, method, check, per_particle,
                                     reuse))
            if not _worker_blas_limited:
                limit_blas_threads(again=True)
                _worker_blas_limited = True
    return out


def _serial(path: PathLike, fmt: str | None, cell: Any, plane: str | None, sort_by_id: bool,
            done: list[int], out: PathLike | None) -> Iterator[tuple[int, Snapshot]]:
    from . import detect_format, iter_snapshots

    skip = len(done)
    if detect_format(path, fmt) == "lammps":
        from .lammps import DumpReader

        with DumpReader(path, cell=cell, plane=plane, sort_by_id=sort_by_id,
                        velocities=False) as rd:
            seen = []
            for _ in range(skip):  # skipped, not parsed: only their timesteps are checked
                h = rd.skip()
                if h is None:
                    break
                seen.append(h["timestep"])
            _check_resume(path, out, done, seen)
            k = skip
            while True:
                snap = rd.read()
                if snap is None:
                    return
                yield k, snap
                k += 1
    else:
        opts: dict[str, Any] = {"sort_by_id": sort_by_id}
        if plane is not None:
            opts["plane"] = plane
        for k, snap in enumerate(iter_snapshots(path, fmt, cell=cell, **opts)):
            if k >= skip:
                yield k, snap


def _progress_bar(enabled: bool, total: int | None, label: str):
    if not enabled:
        return None
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    prog = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("{task.fields[rate]}"), TimeElapsedColumn(),
                    TimeRemainingColumn(), transient=False)
    prog.start()
    prog.add_task(label, total=total, rate="")
    return prog


def auto_workers() -> int:
    """Processes for ``workers=None``: the CPUs not already busy
    (:func:`voidfabric.parallel.idle_cpus`), so it scales with the machine and starts one
    process on a busy one."""
    return idle_cpus()


def describe_trajectory(path: PathLike, out: PathLike | None = None, *,
                        format: str | None = None, cell: Any = None, plane: str | None = None,
                        sort_by_id: bool = False, method: str = "fast", check: bool = True,
                        per_particle: bool = False, workers: int | None = None,
                        resume: bool = False, progress: bool = False, chunk: int = 16,
                        on_frame: Callable[[dict], None] | None = None) -> Any:
    """Describe every frame of ``path``; return the series as a pandas DataFrame.

    Parameters
    ----------
    path : a trajectory (LAMMPS dump, plain or compressed) or any snapshot file (one frame).
    out : optional ``.csv`` or ``.h5`` file the rows are streamed to (see the module doc).
    format, cell, plane, sort_by_id : as for :func:`voidfabric.io.read_snapshot`.
    method, check : as for :func:`voidfabric.fabric.describe`.
    per_particle : also store per-particle arrays (ids, positions, e_d, theta_d, e_L, cell
        area) per frame (``.h5`` output only).
    workers : processes describing frames (uncompressed LAMMPS dumps; 1 = this process);
        None (default): :func:`auto_workers` (the idle CPUs) for a dump of more
        than ``2 chunk`` frames, else 1. The rows are the same, in frame order, whatever the
        count.
    resume : write into ``out`` itself and continue it where it exists (an interrupted run),
        instead of writing a fresh ``out`` that appears only when complete.
    progress : show a progress bar (rich).
    chunk : frames per task with several workers.
    on_frame : called with each row as it is produced (in frame order).

    Raises
    ------
    DataError
        An unreadable or malformed frame (the message names the frame and its timestep),
        an output that cannot be written, or a ``resume`` whose output does not match.
    ConfigError
        Inconsistent options (``per_particle`` without an ``.h5`` output, ``workers < 1``).
    """
    from . import detect_format

    auto = workers is None
    if not auto and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"workers={workers!r} must be an integer >= 1 (or None: automatic)")
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ConfigError(f"chunk={chunk!r} must be an integer >= 1")
    check_file(path)
    fmt = detect_format(path, format)
    can_split = fmt == "lammps" and compression_of(path) is None
    if auto:
        workers = auto_workers() if can_split else 1
    with contextlib.ExitStack() as stack:
        into = None
        if out is not None and not resume:
            _check_output(out, per_particle)
            into = stack.enter_context(staged_file(out, "the series"))
        return _describe_into(path, out, into, fmt, cell, plane, sort_by_id, method, check,
                              per_particle, workers, auto, can_split, resume, progress, chunk,
                              on_frame)


def _check_output(out: PathLike, per_particle: bool) -> None:
    """The option errors of :func:`_output`, raised before any file is made."""
    ext = Path(out).suffix.lower()
    if ext == ".csv" and per_particle:
        raise ConfigError(f"{out}: per-particle arrays go to HDF5; use an .h5 output")
    if ext not in (".csv", ".h5", ".hdf5"):
        raise ConfigError(f"{out}: unknown series output {ext or '(none)'!r}; use .csv or .h5")


def _describe_into(path, out, into, fmt, cell, plane, sort_by_id, method, check, per_particle,
                   workers, auto, can_split, resume, progress, chunk, on_frame) -> Any:
    import pandas as pd

    sink = _output(out, resume, per_particle, into)
    rows: list[dict] = []
    done = list(sink.done) if sink is not None else []
    bar: dict[str, Any] = {"prog": None}

    def emit(row: dict, parts: dict | None) -> None:
        _emit(row, parts, sink, rows, on_frame, bar["prog"])

    try:
        described = False
        if workers > 1 and can_split:
            described = _parallel(path, workers, chunk, auto, done, out,
                                  (cell, plane, sort_by_id, method, check, per_particle),
                                  emit, bar, progress)
        if not described:
            bar["prog"] = _progress_bar(progress, None, str(Path(path).name))
            reuse: dict = {}
            for k, snap in _serial(path, fmt, cell, plane, sort_by_id, done, out):
                emit(*_describe_one(snap, k, method, check, per_particle, reuse))
    finally:
        if bar["prog"] is not None:
            bar["prog"].stop()
        if sink is not None:
            sink.close()
    frame = pd.DataFrame(rows, columns=list(SERIES_COLUMNS))
    if out is not None and done:  # the whole series: what was there and what was added
        frame = load_series(out)
    frame.attrs["units"] = dict(SERIES_UNITS)
    frame.attrs["source"] = str(path)
    return frame


def _parallel(path: PathLike, workers: int, chunk: int, auto: bool, done: list[int],
              out: PathLike | None, opts: tuple, emit: Callable, bar: dict,
              progress: bool) -> bool:
    """Describe the frames of an uncompressed dump in ``workers`` processes: order-keeping
    chunks of ``chunk`` frames, handed out while the file is still being indexed (atoms
    skipped, not parsed), with a bounded look-ahead. Returns False, having described
    nothing, where ``auto`` finds too few frames to gain from it (the caller goes serial)."""
    import itertools
    import multiprocessing as mp
    from collections import deque
    from concurrent.futures import ProcessPoolExecutor

    from .lammps import DumpReader

    skip = len(done)
    cell, plane, sort_by_id, method, check, per_particle = opts
    with DumpReader(path) as rd:
        entries = rd.scan_iter()
        # a short file is read again by the caller, which warns again about a cut end: the
        # warnings of this first look are kept back until this pass goes on
        with warnings.catch_warnings(record=True) as held:
            warnings.simplefilter("always")
            head = list(itertools.islice(entries, max(skip, 2 * chunk) + 1))
        if not head:
            raise DataError(f"{path}: no frames")
        _check_resume(path, out, done, [e["timestep"] for e in head])
        if auto and len(head) <= 2 * chunk:
            return False  # a short file: one process is quicker than starting others
        for w in held:
            warnings.warn(w.message, stacklevel=2)
        bar["prog"] = _progress_bar(progress, None, str(Path(path).name))
        if bar["prog"] is not None:
            bar["prog"].update(bar["prog"].task_ids[0], completed=skip)
        ctx = mp.get_context("fork" if os.name == "posix" else "spawn")
        pending: deque = deque()
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)

        def submit(batch: list[dict]) -> None:
            pending.append(pool.submit(_chunk_worker, (str(path), batch[0], len(batch), cell,
                                                       plane, sort_by_id, method, check,
                                                       per_particle)))

        def drain(limit: int) -> None:
            while len(pending) > limit or (pending and pending[0].done()):
                for row, parts in pending.popleft().result():
                    emit(row, parts)

        try:
            batch: list[dict] = []
            for e in itertools.chain(head[skip:], entries):
                batch.append(e)
                if len(batch) == chunk:
                    submit(batch)
                    batch = []
                    drain(4 * workers)  # a bounded look-ahead
            if batch:
                submit(batch)
            drain(0)
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
    return True


def _emit(row: dict, parts: dict | None, sink, rows: list, on_frame, prog) -> None:
    if sink is not None:
        sink.add(row, parts)
    rows.append(row)
    if on_frame is not None:
        on_frame(row)
    if prog is not None:
        task = prog.task_ids[0]
        prog.advance(task)
        t = prog.tasks[0]
        if t.elapsed:
            prog.update(task, rate=f"{t.completed / t.elapsed:.1f} frames/s")


def _check_resume(path, out, done: list[int], timesteps: list[int]) -> None:
    if len(done) > len(timesteps) or done != timesteps[:len(done)]:
        raise DataError(f"{out}: its {len(done)} rows do not match the first frames of {path} "
                        "(another trajectory?); remove it or write to another file")


def load_series(path: PathLike) -> Any:
    """Read a series written by :func:`describe_trajectory` (``.csv`` or ``.h5``) as a pandas
    DataFrame with the units in ``DataFrame.attrs["units"]``."""
    import pandas as pd

    p = Path(path)
    check_file(p)
    if p.suffix.lower() == ".csv":
        frame = pd.read_csv(p)
    else:
        import h5py

        with h5py.File(p, "r") as f:
            if "series" not in f or not isinstance(f["series"], h5py.Dataset):
                raise DataError(f"{path}: has no 'series' table (not a trajectory series)")
            arr = f["series"][()]
            frame = pd.DataFrame({c: arr[c] for c in SERIES_COLUMNS if c in arr.dtype.names})
    frame.attrs["units"] = dict(SERIES_UNITS)
    return frame
