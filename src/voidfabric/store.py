"""The run store: one folder per run, crash-safe, one writer, readers that never disturb it.

Layout of a run folder::

    config.json        fully resolved configuration + seed, package / numpy / numba versions
    status.json        {"state": "running"|"finished"|"stopped"|"interrupted", "reason": ...,
                       progress...}
    events.json        list of events (reversals, initial liquefaction), as far as the run went
    preparation.json   e_max, e_min, preparation friction and its search history, equilibrium
    series.h5          dataset "series": one compound row per record (SI units; attribute
                       "units" a JSON object column -> unit)
    snapshots.h5       dataset "index" (label, step, t, gamma, reason, record, file) and one
                       external link per snapshot into snapshots/<label>.h5
    snapshots/*.h5     one file per snapshot (voidfabric.io.hdf5 layout)
    checkpoint.vfdata  last checkpoint (engine state, protocol state, records so far) in the
                       versioned data format of voidfabric.io.datafile (no pickle)
    writer.lock        the writer's lock (flock) with a JSON note: PID, host, start time

**Atomic files.** Every file is replaced atomically: written to a temporary file in the same
folder, fsync'ed, renamed over the old one (after a check that the disk has room), so a kill or
a full disk at any moment leaves either the old or the new version, never a mix.

**One writer.** :meth:`RunWriter.create` / :meth:`RunWriter.reopen` take an exclusive
``flock`` on ``writer.lock`` and keep it until :meth:`RunWriter.close`; a second writer gets
:class:`voidfabric.errors.RunLockedError` naming the holder. The kernel drops the lock of a
process that dies, however it dies, so a dead writer's lock is taken over by the next one, and
readers (:func:`load_run`) report a run whose status says "running" but whose lock nobody holds
as "interrupted" (``status["stale"] = True``).

**Readers never disturb the writer.** ``series.h5`` is never modified in place: the writer keeps
the records in memory and replaces the whole file with a new version (at most every 20 times
the cost of a write, and always before an event, snapshot, checkpoint or status change refers to
new records). A reader (h5py, pandas through h5py, HDFView, :func:`load_run`) therefore opens a
complete file that no one writes into: it takes no lock the writer needs and always sees a
prefix of the records the writer has produced, consistent with events.json and the snapshot
index (which :func:`load_run` reads first). This is SQLite's rollback model, not HDF5 SWMR: SWMR
leaves a killed run's file flagged as open for writing (unreadable without h5clear) and refuses
readers that do not ask for SWMR.

:func:`load_run` reads a folder and raises :class:`voidfabric.errors.RunStoreError` naming the
damaged file when anything is missing, unreadable or inconsistent; it never returns a silent
partial result, and never runs code from the folder (JSON, HDF5 values and the data format only).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import math
import os
import re
import stat
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._safefs import check_declared, check_no_link, open_dir, open_regular, unlink_own
from .errors import DataError, RunLockedError, RunStoreError, WriteError
from .io.datafile import (
    atomic_write_bytes,
    atomic_write_json,
    read_data,
    write_data,
    write_error,
)
from .io.hdf5 import read_snapshot_h5, write_h5_atomic, write_snapshot_h5
from .snapshot import Snapshot

__all__ = [
    "STATES",
    "Run",
    "RunLock",
    "RunWriter",
    "SnapshotInfo",
    "SnapshotRef",
    "atomic_write_bytes",
    "atomic_write_json",
    "load_run",
    "lock_holder",
    "read_snapshot_h5",
    "write_snapshot_h5",
]

STORE_FORMAT = 1

#: a series schema as the store takes it, one entry per column: (name, numpy type, meaning),
#: (name, numpy type, unit, meaning), or an object with ``name``, ``dtype``, ``unit`` and ``doc``
#: attributes; the run's schema is ``voidfabric.protocols.writers.SERIES_SCHEMA``
Columns = Sequence[Any]


def _columns(columns: Columns) -> list[tuple[str, str, str, str]]:
    """A schema as (name, numpy type, unit, meaning) tuples ("-": dimensionless, "": a label)."""
    out = []
    for c in columns:
        if hasattr(c, "name") and hasattr(c, "dtype"):
            out.append((str(c.name), str(c.dtype), str(getattr(c, "unit", "")),
                        str(getattr(c, "doc", ""))))
        elif len(c) == 4:
            out.append(tuple(str(v) for v in c))
        else:
            name, typ, doc = c
            out.append((str(name), str(typ), "", str(doc)))
    return out


def _dtype(columns: Columns) -> np.dtype:
    return np.dtype([(name, typ) for name, typ, _u, _d in _columns(columns)])


#: status states; "interrupted" also for a "running" run whose writer is gone
STATES = ("running", "finished", "stopped", "interrupted", "failed")

#: the checkpoint file of a run folder and its schema version (voidfabric.io.datafile)
CHECKPOINT_FILE = "checkpoint.vfdata"
CHECKPOINT_VERSION = 1
_CHECKPOINT_RESERVED = ("series", "events", "snap_index", "columns")

_INDEX_DTYPE = np.dtype([
    ("label", "S32"), ("step", "i8"), ("t", "f8"), ("gamma", "f8"), ("reason", "S24"),
    ("record", "i8"), ("file", "S64"),
])


#: names of the snapshot files a run writes, and of the temporary files of atomic writes
_SNAP_NAME = re.compile(r"snap_[0-9]{5,}\.h5")
_TEMP_NAME = re.compile(r"\..+\.[A-Za-z0-9_]{6,}\.tmp")


def _is_temp_name(name: str) -> bool:
    return bool(_TEMP_NAME.fullmatch(name))


def series_digest(arr: np.ndarray) -> str:
    """SHA-256 of a series table: every column's name, type and bytes in order (the same
    whatever the field offsets HDF5 gives the table back with)."""
    h = hashlib.sha256()
    for name in arr.dtype.names or ():
        col = np.ascontiguousarray(arr[name])
        h.update(name.encode())
        h.update(col.dtype.str.encode())
        h.update(len(col).to_bytes(8, "little"))
        h.update(col.tobytes())
    return h.hexdigest()


def _read_json(path: Path) -> Any:
    try:
        with open_regular(path, nofollow=True) as fh:
            return json.loads(fh.read())
    except DataError as exc:
        if not path.exists() and not path.is_symlink():
            raise RunStoreError(f"{path}: missing from the run folder") from None
        raise RunStoreError(str(exc)) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunStoreError(f"{path}: corrupt or truncated ({exc})".replace("\n", " ")
                            ) from None


# --------------------------------------------------------------------------------------------
# snapshots (the file format lives in voidfabric.io.hdf5)
# --------------------------------------------------------------------------------------------
@dataclass
class SnapshotInfo:
    """Where and why a snapshot was taken (step, time t in s, strain, record row)."""

    label: str
    step: int
    t: float
    gamma: float
    reason: str
    record: int


@dataclass
class SnapshotRef(SnapshotInfo):
    """A saved snapshot of a run: where and why it was taken; ``load()`` reads it."""

    path: Path

    def load(self) -> Snapshot:
        """Read the snapshot (positions, radii, cell, velocities, contacts, forces)."""
        try:
            return read_snapshot_h5(self.path)
        except RunStoreError:
            raise
        except DataError as exc:
            raise RunStoreError(str(exc)) from None


# --------------------------------------------------------------------------------------------
# the writer's lock
# --------------------------------------------------------------------------------------------
#: the lock file of a run folder (flock'ed by the writer; holds a JSON note of the holder)
LOCK_FILE = "writer.lock"


def _lock_note_text(note: dict[str, Any] | None) -> str:
    if not note:
        return "another process (no note of it)"
    since = note.get("since")
    when = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(since)) \
        if isinstance(since, (int, float)) else "an unknown time"
    return f"PID {note.get('pid', '?')} on {note.get('host', '?')} since {when}"


def _read_lock_note(fd: int) -> dict[str, Any] | None:
    try:
        data = os.pread(fd, 4096, 0)
        note = json.loads(data) if data.strip() else None
    except (OSError, ValueError):
        return None
    return note if isinstance(note, dict) else None


class RunLock:
    """The exclusive lock of one run folder's writer: ``flock`` on ``RUN/writer.lock``.

    The lock file stays open (and locked) for the writer's whole life and holds a JSON note of
    the holder (PID, host, start time, command). The kernel releases a ``flock`` when its
    holder dies in any way (SIGKILL included), so a lock left by a dead process is simply taken
    over, and the new holder rewrites the note. :func:`lock_holder` tells readers whether a
    live writer holds a folder's lock.
    """

    def __init__(self, folder: str | Path, name: str = LOCK_FILE) -> None:
        self.folder = Path(folder)
        self.name = name
        self.path = self.folder / name
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        """Whether this object holds the lock."""
        return self._fd is not None

    def acquire(self, *, wait: float = 1.0) -> None:
        """Take the lock, or raise RunLockedError naming its holder.

        ``wait`` (s): how long to keep trying while the lock is busy (a reader's probe of
        :func:`lock_holder` holds it, shared, for microseconds).
        """
        import fcntl
        import socket
        import sys

        if self._fd is not None:
            return
        fd = _open_lock_file(self.path, os.O_RDWR | os.O_CREAT)
        deadline = time.monotonic() + wait
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    note = _read_lock_note(fd)
                    os.close(fd)
                    raise RunLockedError(
                        f"{self.folder}: already being written by {_lock_note_text(note)} "
                        f"(lock {self.name}); wait for it to end or stop it first"
                    ) from None
                time.sleep(0.01)
            except OSError as exc:
                os.close(fd)
                raise write_error(self.path, exc) from None
        note = {"pid": os.getpid(), "host": socket.gethostname(), "since": time.time(),
                "command": " ".join(sys.argv)[:300]}
        try:
            data = json.dumps(note).encode()
            os.ftruncate(fd, 0)
            os.pwrite(fd, data, 0)
            os.fsync(fd)
        except OSError as exc:  # the lock is ours; only the note could not be written
            os.close(fd)
            raise write_error(self.path, exc) from None
        self._fd = fd
        self.note = note

    def release(self) -> None:
        """Empty the note and release the lock (idempotent)."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        try:
            os.ftruncate(fd, 0)
        except OSError:
            pass
        finally:
            os.close(fd)  # closing the only descriptor releases the flock

    def __del__(self) -> None:  # pragma: no cover - a writer dropped without close()
        self.release()


def _open_lock_file(path: Path, flags: int) -> int:
    """Open ``writer.lock`` without following a link, without blocking on a FIFO, and refuse
    anything but a regular file with one name (a hard link would let the note's truncation
    reach another file)."""
    flags |= os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
    try:
        fd = os.open(path, flags, 0o644)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise WriteError(f"{path}: is a symbolic link; voidfabric never follows a link out "
                             "of a run folder (remove it)") from None
        raise write_error(path, exc) from None
    try:
        st = os.fstat(fd)
    except OSError as exc:
        os.close(fd)
        raise write_error(path, exc) from None
    if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1:
        os.close(fd)
        why = "is not a regular file" if not stat.S_ISREG(st.st_mode) else \
            f"has {st.st_nlink} names (a hard link)"
        raise WriteError(f"{path}: {why}; voidfabric does not lock or write it (remove it)")
    return fd


def lock_holder(folder: str | Path, name: str = LOCK_FILE) -> dict[str, Any] | None:
    """The note of the live writer of ``folder`` (pid, host, since), or None when no process
    holds its lock (a finished run, or a writer that died). Takes no lock a writer could meet
    for longer than a non-blocking probe. ``name``: the lock file (a study's ``sweep.lock``)."""
    import fcntl

    path = Path(folder) / name
    try:
        fd = _open_lock_file(path, os.O_RDONLY)
    except (OSError, FileNotFoundError):
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _read_lock_note(fd) or {}
        except OSError:
            return None
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


# --------------------------------------------------------------------------------------------
# writer
# --------------------------------------------------------------------------------------------
def versions() -> dict[str, str]:
    """Versions of voidfabric and of the libraries that determine the numbers."""
    import platform

    import numba

    from ._version import __version__

    out = {"voidfabric": __version__, "numpy": np.__version__, "numba": numba.__version__,
           "python": platform.python_version()}
    try:
        import scipy

        out["scipy"] = scipy.__version__
    except ImportError:  # pragma: no cover
        pass
    return out


def rows_to_array(rows: Sequence[dict[str, Any]], columns: Columns) -> np.ndarray:
    """Records (dicts keyed by column) to a structured array of the ``columns``' types.

    Missing numeric values become NaN (floats) or -1 (integers); strings are ASCII-encoded.
    """
    cols = _columns(columns)
    arr = np.zeros(len(rows), dtype=_dtype(cols))
    for name, typ, _unit, _doc in cols:
        if typ.startswith("f"):
            arr[name] = [float(r.get(name, np.nan)) for r in rows]
        elif typ.startswith("S"):
            arr[name] = [str(r.get(name, "")).encode() for r in rows]
        else:
            default = 0 if name in ("liquefied", "step", "n_contacts") else -1
            arr[name] = [int(r.get(name, default)) for r in rows]
    return arr


class RunWriter:
    """Writes a run folder (see the module docstring). One writer per folder at a time.

    :meth:`create` and :meth:`reopen` take the folder's exclusive lock (:class:`RunLock`);
    a second writer gets RunLockedError. :meth:`close` releases it; use the writer as a
    context manager or close it in ``finally``.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.snap_dir = self.path / "snapshots"
        self._snap_index: list[tuple] = []
        self.events: list[dict[str, Any]] = []
        self.status: dict[str, Any] = {}
        self.lock = RunLock(self.path)
        self.columns: list[tuple[str, str, str, str]] = []  # (name, type, unit, meaning)
        self._series = np.zeros(0, dtype=[("t", "f8")])  # records on disk (series.h5)
        self._pending: list[np.ndarray] = []  # appended, not yet in series.h5
        self._n_pending = 0
        self._write_cost = 0.0  # seconds the last series.h5 write took
        self._written_at = -math.inf  # time.monotonic() at its end

    @property
    def n_records(self) -> int:
        """Records appended so far (on disk or about to be)."""
        return len(self._series) + self._n_pending

    def close(self) -> None:
        """Write the records still in memory and release the folder's lock (idempotent).

        The lock is released even when that last write fails (the error is raised after).
        """
        if not self.lock.held:
            return
        try:
            self.sync()
        finally:
            self.lock.release()

    @property
    def closed(self) -> bool:
        """Whether the writer no longer holds the folder's lock."""
        return not self.lock.held

    def __enter__(self) -> RunWriter:
        return self

    def _check_open(self) -> None:
        if not self.lock.held:
            raise RunStoreError(f"{self.path}: this writer was closed; reopen the folder")

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # ---- creation / reopening -----------------------------------------------------------
    @classmethod
    def create(cls, path: str | Path, config: dict[str, Any], columns: Columns) -> RunWriter:
        """Make a new run folder (it must not exist or be empty), lock it, write config.json;
        ``columns``: the series schema (see :data:`Columns`)."""
        p = Path(path)
        if p.exists() and (not p.is_dir() or any(p.iterdir())):
            if (p / LOCK_FILE).exists() and lock_holder(p) is not None:
                RunLock(p).acquire(wait=0.0)  # raises RunLockedError naming the holder
            raise RunStoreError(f"{p}: already exists and is not empty; refusing to overwrite")
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise write_error(p, exc) from None
        w = cls(p)
        w.columns = _columns(columns)
        w.lock.acquire()
        try:
            if any(f.name != LOCK_FILE for f in p.iterdir()):  # another create got there first
                raise RunStoreError(f"{p}: already exists and is not empty; refusing to "
                                    f"overwrite")
            w._make_snap_dir()
            cfg = dict(config)
            cfg["versions"] = versions()
            cfg["store_format"] = STORE_FORMAT
            atomic_write_json(p / "config.json", cfg)
            w._write_series(np.zeros(0, dtype=_dtype(w.columns)))
            w._write_index()
            atomic_write_json(p / "events.json", [])
            w.set_status("running", "started")
        except BaseException:
            w.close()
            raise
        return w

    @classmethod
    def reopen(cls, path: str | Path) -> RunWriter:
        """Lock an existing folder for resuming (use :meth:`restore` next)."""
        p = Path(path)
        if not (p / "config.json").is_file():
            raise RunStoreError(f"{p / 'config.json'}: missing; {p} is not a run folder")
        w = cls(p)
        w.lock.acquire()
        try:
            w._make_snap_dir()
        except BaseException:
            w.close()
            raise
        with contextlib.suppress(RunStoreError):  # a damaged series is rebuilt by restore()
            w.columns = _read_columns(p / "series.h5")
        return w

    def _make_snap_dir(self) -> None:
        """Make ``snapshots/`` (or check the one there): a real folder, never a link."""
        check_no_link(self.snap_dir, "out of a run folder")
        try:
            self.snap_dir.mkdir(exist_ok=True)
        except OSError as exc:
            raise write_error(self.snap_dir, exc) from None
        os.close(open_dir(self.snap_dir))

    def read_config(self) -> dict[str, Any]:
        """The stored config.json (RunStoreError if damaged)."""
        cfg = _read_json(self.path / "config.json")
        if not isinstance(cfg, dict):
            raise RunStoreError(f"{self.path / 'config.json'}: not a JSON object")
        return cfg

    # ---- series ------------------------------------------------------------------------------
    def _write_series(self, arr: np.ndarray) -> None:
        """Replace series.h5 atomically with exactly ``arr`` (readers keep the old version)."""
        t0 = time.monotonic()

        def fill(f: Any) -> None:
            ds = f.create_dataset("series", data=arr)
            ds.attrs["sha256"] = series_digest(arr)
            ds.attrs["units"] = json.dumps({name: unit for name, _t, unit, _d in self.columns})
            ds.attrs["unit_system"] = "SI"
            for name, _typ, _unit, doc in self.columns:
                ds.attrs[f"doc_{name}"] = doc

        write_h5_atomic(self.path / "series.h5", fill)
        self._series = arr
        self._pending, self._n_pending = [], 0
        self._written_at = time.monotonic()
        self._write_cost = self._written_at - t0

    def append_records(self, rows: Sequence[dict[str, Any]] | np.ndarray) -> None:
        """Append records; series.h5 is replaced by a version holding them (now or soon).

        A write is deferred while the last one ended less than 20 times its own duration ago
        (so rewriting the file costs at most ~5 % of the run's time); :meth:`sync` forces it,
        and events, snapshots, checkpoints, status changes and :meth:`close` call it.
        """
        arr = rows if isinstance(rows, np.ndarray) else rows_to_array(rows, self.columns)
        if len(arr) == 0:
            return
        dtype = _dtype(self.columns)
        if arr.dtype != dtype:
            arr = arr.astype(dtype)
        self._pending.append(arr)
        self._n_pending += len(arr)
        if time.monotonic() - self._written_at >= 20.0 * self._write_cost:
            self.sync()

    def sync(self) -> None:
        """Write the records still in memory to series.h5 (atomically); no-op when none."""
        if self._n_pending:
            self._check_open()
            self._write_series(np.concatenate([self._series, *self._pending]))

    def read_series_array(self) -> np.ndarray:
        """The whole series (records appended so far) as a structured array."""
        if self._n_pending:
            return np.concatenate([self._series, *self._pending])
        return self._series.copy()

    # ---- snapshots ---------------------------------------------------------------------------
    def _write_index(self) -> None:
        import h5py

        idx = np.array(self._snap_index, dtype=_INDEX_DTYPE)

        def fill(f: Any) -> None:
            f.create_dataset("index", data=idx)
            g = f.create_group("snapshots")
            for row in self._snap_index:
                g[row[0].decode()] = h5py.ExternalLink(row[6].decode(), "/")

        write_h5_atomic(self.path / "snapshots.h5", fill)

    @property
    def n_snapshots(self) -> int:
        """Number of snapshots saved so far."""
        return len(self._snap_index)

    def add_snapshot(self, snap: Snapshot, *, step: int, t: float, gamma: float, reason: str,
                     record: int) -> str:
        """Save a snapshot (own file, then the index); return its label."""
        self._check_open()
        self.sync()
        k = len(self._snap_index)
        label = f"snap_{k:05d}"
        rel = f"snapshots/{label}.h5"
        write_snapshot_h5(self.path / rel, snap,
                          {"step": step, "t": t, "gamma": gamma, "reason": reason,
                           "record": record, "label": label})
        self._snap_index.append((label.encode(), int(step), float(t), float(gamma),
                                 reason.encode()[:24], int(record), rel.encode()))
        self._write_index()
        return label

    # ---- events / status / preparation -------------------------------------------------------
    def add_event(self, event: dict[str, Any]) -> None:
        """Append an event and rewrite events.json atomically."""
        self._check_open()
        self.sync()
        self.events.append(dict(event))
        atomic_write_json(self.path / "events.json", self.events)

    def set_status(self, state: str, reason: str, **extra: Any) -> None:
        """Rewrite status.json (state in running / finished / stopped / interrupted)."""
        if state not in STATES:
            raise ValueError(f"set_status: state {state!r} is not one of {STATES}")
        self._check_open()
        self.sync()
        import socket

        self.status = {"state": state, "reason": reason, "updated": time.time(),
                       "pid": os.getpid(), "host": socket.gethostname(), **extra}
        atomic_write_json(self.path / "status.json", self.status)

    def write_preparation(self, info: dict[str, Any]) -> None:
        """Write preparation.json (e_max, e_min, friction search, equilibrium)."""
        self._check_open()
        atomic_write_json(self.path / "preparation.json", info)

    # ---- checkpoints -------------------------------------------------------------------------
    def write_checkpoint(self, payload: dict[str, Any]) -> None:
        """Save a checkpoint atomically; it also carries the records, events and snapshot index.

        ``payload`` must be plain data (see :mod:`voidfabric.io.datafile`); the file is
        ``checkpoint.vfdata`` (kind "checkpoint", version :data:`CHECKPOINT_VERSION`).
        """
        self._check_open()
        data = dict(payload)
        for reserved in _CHECKPOINT_RESERVED:
            if reserved in data:
                raise ValueError(f"write_checkpoint: {reserved!r} is the store's own key")
        self.sync()
        data["series"] = self._series
        data["columns"] = [list(c) for c in self.columns]
        data["events"] = list(self.events)
        data["snap_index"] = np.array(self._snap_index, dtype=_INDEX_DTYPE)
        write_data(self.path / CHECKPOINT_FILE, data, kind="checkpoint",
                   version=CHECKPOINT_VERSION)

    def read_checkpoint(self) -> dict[str, Any] | None:
        """The last checkpoint (:data:`CHECKPOINT_FILE`, a data file: nothing in it can run
        code), or None when there is none (RunStoreError when damaged)."""
        path = self.path / CHECKPOINT_FILE
        if not path.exists():
            return None
        try:
            data = read_data(path, kind="checkpoint", versions=CHECKPOINT_VERSION)
        except DataError as exc:
            raise RunStoreError(str(exc)) from None
        try:
            series = np.asarray(data["series"])
            if not series.dtype.names or series.dtype.hasobject or series.ndim != 1:
                raise ValueError("the series is not a table of records")
            columns = data.get("columns")
            if columns is not None:
                cols = _columns([tuple(c) for c in columns])
                if _dtype(cols) != series.dtype:
                    raise ValueError("the series does not match its columns")
                data["columns"] = cols
            index = np.asarray(data["snap_index"])
            if index.dtype != _INDEX_DTYPE:
                raise ValueError("snapshot index columns differ")
            data["snap_index"] = [tuple(row) for row in index.tolist()]
            for row in data["snap_index"]:
                snapshot_file(self.path, row[6].decode("utf-8", "replace"), path)
            if not isinstance(data["events"], list):
                raise ValueError("events is not a list")
        except (KeyError, ValueError, TypeError) as exc:
            raise RunStoreError(f"{path}: not a usable checkpoint ({exc})") from None
        data["series"] = series
        return data

    def restore(self, checkpoint: dict[str, Any] | None) -> None:
        """Bring the folder back to the checkpoint: records, events and snapshots after it go.

        With ``checkpoint=None`` the folder is reset to an empty run (config.json kept).
        """
        if checkpoint is None:
            if not self.columns:
                raise RunStoreError(f"{self.path / 'series.h5'}: unreadable and no checkpoint "
                                    f"holds the series' columns; start the run again")
            series = np.zeros(0, dtype=_dtype(self.columns))
            events: list[dict[str, Any]] = []
            index: list[tuple] = []
        else:
            series = checkpoint["series"]
            if checkpoint.get("columns"):
                self.columns = _columns(checkpoint["columns"])
            elif not self.columns:
                self.columns = [(n, series.dtype[n].str.lstrip("<>|="), "", "")
                                for n in series.dtype.names]
            events = list(checkpoint["events"])
            index = list(checkpoint["snap_index"])
        self._check_open()
        # shrink in the order that keeps readers consistent (they read events and the index
        # before the series): events and index first, then the snapshot files, the series last
        self.events = events
        atomic_write_json(self.path / "events.json", self.events)
        self._snap_index = index
        self._write_index()
        keep = {row[6].decode() for row in index}
        # only the files this store names and makes, regular files directly in the folders
        # (never a link or what it points to), and never through a linked snapshots/
        check_no_link(self.snap_dir, "out of a run folder")
        unlink_own(self.snap_dir, lambda name: (_is_temp_name(name) or bool(
            _SNAP_NAME.fullmatch(name)) and f"snapshots/{name}" not in keep))
        unlink_own(self.path, _is_temp_name)
        self._pending, self._n_pending = [], 0
        self._write_series(series)


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------
class _H5:
    """An HDF5 file of the store open read-only: a regular file inside the folder (a link is
    not followed), through its file object, without HDF5's file lock (the writer never
    modifies a file in place, so there is nothing to lock against; this also works on file
    systems without locks). ``size`` is the file's size in bytes."""

    def __init__(self, path: Path) -> None:
        import h5py

        try:
            self.fh = open_regular(path, nofollow=True)
        except DataError as exc:
            raise RunStoreError(str(exc)) from None
        self.size = os.fstat(self.fh.fileno()).st_size
        try:
            self.f = h5py.File(self.fh, "r", locking=False)
        except BaseException:
            self.fh.close()
            raise

    def __enter__(self) -> Any:
        return self.f

    def __exit__(self, *exc: Any) -> None:
        try:
            self.f.close()
        finally:
            self.fh.close()


def _h5_open(path: Path) -> _H5:
    return _H5(path)


def _read_dataset(path: Path, ds: Any, size: int) -> Any:
    """``ds[()]`` after checking the size its shape declares against what the file holds."""
    compressed = bool(ds.compression) or bool(getattr(ds, "_filters", None))
    nbytes = int(np.prod(ds.shape, dtype=np.int64)) * int(ds.dtype.itemsize) if ds.shape else \
        int(ds.dtype.itemsize)
    try:
        check_declared(path, f"dataset {ds.name!r}", nbytes, available=size,
                       compressed=compressed)
    except DataError as exc:
        raise RunStoreError(str(exc)) from None
    return ds[()]


def _read_series(path: Path) -> tuple[np.ndarray, dict[str, str]]:
    """The series array of ``path`` and its units (column -> unit)."""
    if not path.exists() and not path.is_symlink():
        raise RunStoreError(f"{path}: missing from the run folder")
    try:
        h5 = _h5_open(path)
        with h5 as f:
            if "series" not in f:
                raise RunStoreError(f"{path}: has no 'series' dataset")
            ds = f["series"]
            arr = _read_dataset(path, ds, h5.size)
            units_attr = ds.attrs.get("units")
            digest = ds.attrs.get("sha256")
    except RunStoreError:
        raise
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise RunStoreError(f"{path}: corrupt or truncated ({exc})") from None
    except MemoryError:
        raise RunStoreError(f"{path}: the series does not fit in memory") from None
    if not isinstance(arr, np.ndarray) or not arr.dtype.names or arr.ndim != 1:
        raise RunStoreError(f"{path}: 'series' is not a table of records")
    if isinstance(digest, bytes):
        digest = digest.decode("ascii", "replace")
    # the store writes the checksum with every version; a series without one (written by an
    # earlier voidfabric, or by hand) is read as it is
    if digest is not None and series_digest(arr) != str(digest):
        raise RunStoreError(f"{path}: checksum mismatch: the series was changed or damaged")
    # h5py tags string fields with metadata, which the data format cannot keep: drop it
    arr = arr.view(np.dtype({"names": list(arr.dtype.names),
                             "formats": [arr.dtype[n].str for n in arr.dtype.names],
                             "offsets": [arr.dtype.fields[n][1] for n in arr.dtype.names],
                             "itemsize": arr.dtype.itemsize}))
    missing = [n for n in ("t", "step", "gamma", "tau", "sigma_yy") if n not in arr.dtype.names]
    if missing:
        raise RunStoreError(f"{path}: series lacks columns {missing}")
    units = {n: "" for n in arr.dtype.names}
    try:
        stored = json.loads(units_attr) if isinstance(units_attr, (str, bytes)) else None
    except ValueError:
        stored = None
    if isinstance(stored, dict):
        units.update({k: v for k, v in stored.items() if isinstance(v, str) and k in units})
    return arr, units


def _read_columns(path: Path) -> list[tuple[str, str, str, str]]:
    """The schema of an existing series.h5: (name, type, unit, meaning) per column."""
    arr, units = _read_series(path)
    try:
        with _h5_open(path) as f:
            attrs = dict(f["series"].attrs)
    except (OSError, KeyError, ValueError, RuntimeError) as exc:
        raise RunStoreError(f"{path}: corrupt or truncated ({exc})") from None

    def text(v: Any) -> str:
        return v.decode() if isinstance(v, bytes) else str(v)

    return [(n, arr.dtype[n].str.lstrip("<>|="), units.get(n, ""),
             text(attrs.get(f"doc_{n}", ""))) for n in arr.dtype.names]


def series_frame(arr: np.ndarray, units: dict[str, str] | None = None) -> Any:
    """A structured series array as a pandas DataFrame (strings decoded, liquefied as bool);
    ``df.attrs["units"]`` maps each column to its unit (SI)."""
    import pandas as pd

    df = pd.DataFrame({name: arr[name] for name in arr.dtype.names})
    df.attrs["units"] = dict(units) if units is not None else {n: "" for n in arr.dtype.names}
    for name in arr.dtype.names:
        if arr.dtype[name].kind == "S":
            df[name] = df[name].str.decode("ascii")
    if "liquefied" in df:
        df["liquefied"] = df["liquefied"].astype(bool)
    return df


@dataclass
class Run:
    """A run folder, loaded (see :func:`load_run`)."""

    path: Path
    config: dict[str, Any]
    series: Any  # pandas.DataFrame
    snapshots: list[SnapshotRef]
    events: list[dict[str, Any]]
    status: dict[str, Any]
    preparation: dict[str, Any] = field(default_factory=dict)
    #: the note of the writer holding the folder's lock when it was loaded (None: no writer)
    writer: dict[str, Any] | None = None

    @property
    def live(self) -> bool:
        """Whether a writer was working on the folder when it was loaded."""
        return self.writer is not None

    @property
    def reversals(self) -> list[dict[str, Any]]:
        """The reversal events."""
        return [e for e in self.events if e.get("kind") == "reversal"]

    @property
    def liquefaction(self) -> dict[str, Any] | None:
        """The initial-liquefaction event, or None."""
        for e in self.events:
            if e.get("kind") == "initial_liquefaction":
                return e
        return None

    def snapshot(self, label_or_index: str | int) -> Snapshot:
        """Load one snapshot by label or position in :attr:`snapshots`."""
        if isinstance(label_or_index, int):
            return self.snapshots[label_or_index].load()
        for ref in self.snapshots:
            if ref.label == label_or_index:
                return ref.load()
        raise KeyError(label_or_index)

    def __repr__(self) -> str:
        return (f"Run({str(self.path)!r}, records={len(self.series)}, "
                f"snapshots={len(self.snapshots)}, events={len(self.events)}, "
                f"status={self.status.get('state')!r})")


def snapshot_file(folder: Path, rel: str, where: object) -> Path:
    """The path of a snapshot file named ``rel`` in an index: only ``snapshots/<name>.h5``
    inside ``folder`` (no absolute path, no ``..``, no link), else RunStoreError."""
    parts = rel.split("/")
    if (len(parts) != 2 or parts[0] != "snapshots" or not parts[1].endswith(".h5")
            or parts[1] in (".", "..") or "\\" in rel or "\0" in rel):
        raise RunStoreError(f"{where}: snapshot path {rel[:80]!r} is not a file of the run's "
                            "snapshots/ folder; refused")
    for p in (folder / parts[0], folder / rel):
        if p.is_symlink():
            raise RunStoreError(f"{p}: is a symbolic link; voidfabric never follows a link out "
                                "of a run folder")
    return folder / rel


def _read_index(path: Path, folder: Path) -> list[SnapshotRef]:
    if not path.exists() and not path.is_symlink():
        raise RunStoreError(f"{path}: missing from the run folder")
    try:
        h5 = _h5_open(path)
        with h5 as f:
            idx = _read_dataset(path, f["index"], h5.size)
    except RunStoreError:
        raise
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise RunStoreError(f"{path}: corrupt or truncated ({exc})") from None
    if not isinstance(idx, np.ndarray) or idx.dtype.names is None \
            or not set(_INDEX_DTYPE.names) <= set(idx.dtype.names):
        raise RunStoreError(f"{path}: 'index' is not a snapshot index")
    refs = []
    for row in idx:
        file = snapshot_file(folder, row["file"].decode("utf-8", "replace"), path)
        if not file.is_file():
            raise RunStoreError(f"{file}: snapshot file listed in {path.name} is missing")
        refs.append(SnapshotRef(label=row["label"].decode(), step=int(row["step"]),
                                t=float(row["t"]), gamma=float(row["gamma"]),
                                reason=row["reason"].decode(), record=int(row["record"]),
                                path=file))
    return refs


def _check_snapshot_file(ref: SnapshotRef) -> None:
    try:
        with _h5_open(ref.path) as f:
            for req in ("cell", "positions", "radii"):
                if req not in f:
                    raise RunStoreError(f"{ref.path}: snapshot has no '{req}' dataset")
    except RunStoreError:
        raise
    except (OSError, ValueError) as exc:
        raise RunStoreError(f"{ref.path}: corrupt or truncated snapshot ({exc})") from None


def _checked_status(p: Path, status: Any) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """status.json as readers should see it, and the live writer's note (None: none)."""
    if not isinstance(status, dict) or status.get("state") not in STATES:
        raise RunStoreError(f"{p / 'status.json'}: no valid 'state'")
    writer = lock_holder(p)
    if status["state"] == "running" and writer is None:
        who = f"PID {status.get('pid', '?')} on {status.get('host', '?')}"
        status = {**status, "state": "interrupted", "stale": True, "recorded_state": "running",
                  "reason": f"its writer ({who}) is gone (last status: "
                            f"{status.get('reason', '')}); 'voidfabric resume' continues it"}
    return status, writer


def load_run(path: str | Path, *, check_snapshots: bool = True) -> Run:
    """Open a run folder: config, series (DataFrame), snapshots, events, status.

    Read-only and lock-free: a live run can be read while it writes, and the result is a
    consistent prefix of it. A run whose status.json says "running" while no process holds its
    lock is reported as ``status["state"] == "interrupted"`` with ``status["stale"] = True``;
    ``run.live`` says whether a writer held the lock. ``run.series.attrs["units"]`` gives the
    unit of each column.

    Raises RunStoreError naming the file when the folder is missing, damaged or inconsistent
    (``check_snapshots`` opens every snapshot file's header to verify it).
    """
    p = Path(path)
    if not p.is_dir():
        raise RunStoreError(f"{p}: no such run folder")
    config = _read_json(p / "config.json")
    if not isinstance(config, dict):
        raise RunStoreError(f"{p / 'config.json'}: not a JSON object")
    status, writer = _checked_status(p, _read_json(p / "status.json"))
    # events and the snapshot index before the series: the writer writes the series first, so
    # this order sees a series at least as long as everything that refers to it
    events = _read_json(p / "events.json")
    if not isinstance(events, list) or not all(isinstance(e, dict) for e in events):
        raise RunStoreError(f"{p / 'events.json'}: not a JSON list of objects")
    snapshots = _read_index(p / "snapshots.h5", p)
    arr, units = _read_series(p / "series.h5")
    if check_snapshots:
        for ref in snapshots:
            _check_snapshot_file(ref)
    n = len(arr)
    back = np.flatnonzero(np.diff(arr["step"]) < 0)
    if len(back):  # two writers interleaved, or records appended after a lost rollback
        k = int(back[0]) + 1
        raise RunStoreError(f"{p / 'series.h5'}: records out of order: row {k} (step "
                            f"{int(arr['step'][k])}) comes after step {int(arr['step'][k - 1])}")
    for ev in events:
        rec = ev.get("record", -1)
        if isinstance(rec, int) and rec >= n:
            raise RunStoreError(
                f"{p / 'series.h5'}: truncated: holds {n} records but events.json refers to "
                f"record {rec}"
            )
    for ref in snapshots:
        if ref.record >= n:
            raise RunStoreError(
                f"{p / 'series.h5'}: truncated: holds {n} records but snapshot {ref.label} "
                f"refers to record {ref.record}"
            )
    prep: Any = {}
    if (p / "preparation.json").exists():
        prep = _read_json(p / "preparation.json")
        if not isinstance(prep, dict):
            raise RunStoreError(f"{p / 'preparation.json'}: not a JSON object")
    return Run(path=p, config=config, series=series_frame(arr, units), snapshots=snapshots,
               events=events, status=status, preparation=prep, writer=writer)


def iter_snapshots(run: Run) -> Iterable[tuple[SnapshotRef, Snapshot]]:
    """Yield (ref, snapshot) for every saved snapshot of ``run``."""
    for ref in run.snapshots:
        yield ref, ref.load()
