"""The run store: one folder per run, crash-safe, readable with h5py or pandas.

Layout of a run folder::

    config.json        fully resolved configuration + seed, package / numpy / numba versions
    status.json        {"state": "running"|"finished"|"stopped", "reason": ..., progress...}
    events.json        list of events (reversals, initial liquefaction), as far as the run went
    preparation.json   e_max, e_min, preparation friction and its search history, equilibrium
    series.h5          dataset "series": one compound row per record (SI units), appendable
    snapshots.h5       dataset "index" (label, step, t, gamma, reason, record, file) and one
                       external link per snapshot into snapshots/<label>.h5
    snapshots/*.h5     one file per snapshot (cell, positions, radii, velocities, contacts...)
    checkpoint.pkl     last checkpoint (engine state, protocol state, records so far)

Every JSON file, every snapshot file, the snapshot index and the checkpoint are written
atomically: written to a temporary file in the same folder, flushed and fsync'ed, then renamed
over the old one, so a kill at any moment leaves either the old or the new version. ``series.h5``
is appended in place (open, append, flush, close per batch); a kill in the middle of an append can
damage it, which is why every checkpoint also carries the records written so far and ``resume``
rebuilds ``series.h5`` from the checkpoint before continuing.

:func:`load_run` reads a folder and raises :class:`voidfabric.errors.RunStoreError` naming the
damaged file when anything is missing, unreadable or inconsistent; it never returns a silent
partial result.
"""

from __future__ import annotations

import contextlib
import json
import os
import pickle
import tempfile
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import RunStoreError
from .snapshot import Snapshot

__all__ = [
    "Run",
    "RunWriter",
    "SnapshotRef",
    "atomic_write_bytes",
    "atomic_write_json",
    "load_run",
    "read_snapshot_h5",
    "write_snapshot_h5",
]

STORE_FORMAT = 1

_INDEX_DTYPE = np.dtype([
    ("label", "S32"), ("step", "i8"), ("t", "f8"), ("gamma", "f8"), ("reason", "S24"),
    ("record", "i8"), ("file", "S64"),
])


# --------------------------------------------------------------------------------------------
# atomic files
# --------------------------------------------------------------------------------------------
def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def _atomic_path(path: str | Path) -> Iterator[str]:
    """Yield a temporary path beside ``path``; on success fsync it and rename it to ``path``.

    Whatever the body writes to the temporary file replaces ``path`` in one step (the folder is
    fsynced too); on any exception the temporary file is removed and ``path`` is untouched.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, _FILE_MODE)
    try:
        yield tmp
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    _fsync_dir(path.parent)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, fsync, rename)."""
    with _atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, bytes):
        return obj.decode()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON-able: {type(obj).__name__}")


def atomic_write_json(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    text = json.dumps(obj, indent=2, default=_json_default, allow_nan=True)
    atomic_write_bytes(path, (text + "\n").encode())


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise RunStoreError(f"{path}: missing from the run folder") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunStoreError(f"{path}: corrupt or truncated ({exc})") from None


# --------------------------------------------------------------------------------------------
# snapshots in HDF5
# --------------------------------------------------------------------------------------------
_SNAP_ARRAYS = ("cell", "positions", "radii", "velocities", "angular_velocities", "contacts",
                "contact_shifts", "contact_forces")


def write_snapshot_h5(path: str | Path, snap: Snapshot, attrs: dict[str, Any] | None = None
                      ) -> None:
    """Write one snapshot to its own HDF5 file, atomically (arrays SI; metadata as JSON)."""
    import h5py

    with _atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            for name in _SNAP_ARRAYS:
                v = getattr(snap, name)
                if v is not None:
                    big = v.ndim and v.shape[0] > 256
                    f.create_dataset(name, data=v, compression="gzip" if big else None,
                                     compression_opts=4 if big else None, shuffle=bool(big))
            if snap.thickness is not None:
                f.attrs["thickness"] = snap.thickness
            f.attrs["metadata"] = json.dumps(snap.metadata, default=_json_default)
            f.attrs["source"] = snap.source
            for k, v in (attrs or {}).items():
                f.attrs[k] = v


def read_snapshot_h5(path: str | Path, group: str = "/") -> Snapshot:
    """Read a snapshot written by :func:`write_snapshot_h5` (RunStoreError if damaged)."""
    import h5py

    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            g = f[group]
            kw = {name: g[name][()] for name in _SNAP_ARRAYS if name in g}
            thickness = g.attrs.get("thickness")
            meta = json.loads(g.attrs.get("metadata", "{}"))
    except FileNotFoundError:
        raise RunStoreError(f"{path}: snapshot file missing") from None
    except (OSError, KeyError, ValueError) as exc:
        raise RunStoreError(f"{path}: corrupt or truncated snapshot ({exc})") from None
    for req in ("cell", "positions", "radii"):
        if req not in kw:
            raise RunStoreError(f"{path}: snapshot has no '{req}' dataset")
    return Snapshot(thickness=None if thickness is None else float(thickness), metadata=meta,
                    source=str(path), wrap=False, **kw)


@dataclass
class SnapshotRef:
    """A saved snapshot of a run: where and why it was taken; ``load()`` reads it."""

    label: str
    step: int
    t: float
    gamma: float
    reason: str
    record: int
    path: Path

    def load(self) -> Snapshot:
        """Read the snapshot (positions, radii, cell, velocities, contacts, forces)."""
        return read_snapshot_h5(self.path)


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


#: a series schema as the store takes it: (name, numpy type, meaning with unit) per column; the
#: run's schema is ``voidfabric.protocols.writers.SERIES_COLUMNS``
Columns = Sequence[tuple[str, str, str]]


def _dtype(columns: Columns) -> np.dtype:
    return np.dtype([(name, typ) for name, typ, _ in columns])


def rows_to_array(rows: Sequence[dict[str, Any]], columns: Columns) -> np.ndarray:
    """Records (dicts keyed by column) to a structured array of the ``columns``' types.

    Missing numeric values become NaN (floats) or -1 (integers); strings are ASCII-encoded.
    """
    arr = np.zeros(len(rows), dtype=_dtype(columns))
    for name, typ, _ in columns:
        if typ.startswith("f"):
            arr[name] = [float(r.get(name, np.nan)) for r in rows]
        elif typ.startswith("S"):
            arr[name] = [str(r.get(name, "")).encode() for r in rows]
        else:
            default = 0 if name in ("liquefied", "step", "n_contacts") else -1
            arr[name] = [int(r.get(name, default)) for r in rows]
    return arr


class RunWriter:
    """Writes a run folder (see the module docstring). One writer per folder at a time."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.snap_dir = self.path / "snapshots"
        self._snap_index: list[tuple] = []
        self.events: list[dict[str, Any]] = []
        self.n_records = 0
        self.status: dict[str, Any] = {}
        self.columns: list[tuple[str, str, str]] = []

    def close(self) -> None:
        """Release the folder (nothing held open between writes)."""

    # ---- creation / reopening -----------------------------------------------------------
    @classmethod
    def create(cls, path: str | Path, config: dict[str, Any], columns: Columns) -> RunWriter:
        """Make a new run folder (it must not exist or be empty) and write config.json;
        ``columns``: the series schema (name, type, meaning)."""
        p = Path(path)
        if p.exists() and (not p.is_dir() or any(p.iterdir())):
            raise RunStoreError(f"{p}: already exists and is not empty; refusing to overwrite")
        p.mkdir(parents=True, exist_ok=True)
        w = cls(p)
        w.columns = [tuple(c) for c in columns]
        w.snap_dir.mkdir(exist_ok=True)
        cfg = dict(config)
        cfg["versions"] = versions()
        cfg["store_format"] = STORE_FORMAT
        atomic_write_json(p / "config.json", cfg)
        w._write_series(np.zeros(0, dtype=_dtype(w.columns)))
        w._write_index()
        atomic_write_json(p / "events.json", [])
        w.set_status("running", "started")
        return w

    @classmethod
    def reopen(cls, path: str | Path) -> RunWriter:
        """Reopen an existing folder for resuming (use :meth:`restore` next)."""
        p = Path(path)
        if not (p / "config.json").is_file():
            raise RunStoreError(f"{p / 'config.json'}: missing; {p} is not a run folder")
        w = cls(p)
        w.snap_dir.mkdir(exist_ok=True)
        with contextlib.suppress(RunStoreError):  # a damaged series is rebuilt by restore()
            w.columns = _read_columns(p / "series.h5")
        return w

    def read_config(self) -> dict[str, Any]:
        """The stored config.json (RunStoreError if damaged)."""
        cfg = _read_json(self.path / "config.json")
        if not isinstance(cfg, dict):
            raise RunStoreError(f"{self.path / 'config.json'}: not a JSON object")
        return cfg

    # ---- series ------------------------------------------------------------------------------
    def _write_series(self, arr: np.ndarray) -> None:
        """Rewrite series.h5 atomically with exactly ``arr``."""
        import h5py

        path = self.path / "series.h5"
        with _atomic_path(path) as tmp:
            with h5py.File(tmp, "w") as f:
                ds = f.create_dataset("series", data=arr, maxshape=(None,), chunks=(256,))
                ds.attrs["units"] = "SI"
                for name, _typ, doc in self.columns:
                    ds.attrs[f"doc_{name}"] = doc
        self.n_records = len(arr)

    def append_records(self, rows: Sequence[dict[str, Any]] | np.ndarray) -> None:
        """Append records to series.h5 (open, resize, write, flush, close)."""
        import h5py

        arr = rows if isinstance(rows, np.ndarray) else rows_to_array(rows, self.columns)
        if len(arr) == 0:
            return
        with h5py.File(self.path / "series.h5", "a") as f:
            ds = f["series"]
            n = ds.shape[0]
            ds.resize((n + len(arr),))
            ds[n:] = arr
            f.flush()
        self.n_records += len(arr)

    def read_series_array(self) -> np.ndarray:
        """The whole series as a structured array."""
        return _read_series(self.path / "series.h5")

    # ---- snapshots ---------------------------------------------------------------------------
    def _write_index(self) -> None:
        import h5py

        path = self.path / "snapshots.h5"
        with _atomic_path(path) as tmp:
            idx = np.array(self._snap_index, dtype=_INDEX_DTYPE)
            with h5py.File(tmp, "w") as f:
                f.create_dataset("index", data=idx, maxshape=(None,))
                g = f.create_group("snapshots")
                for row in self._snap_index:
                    g[row[0].decode()] = h5py.ExternalLink(row[6].decode(), "/")

    @property
    def n_snapshots(self) -> int:
        """Number of snapshots saved so far."""
        return len(self._snap_index)

    def add_snapshot(self, snap: Snapshot, *, step: int, t: float, gamma: float, reason: str,
                     record: int) -> str:
        """Save a snapshot (own file, then the index); return its label."""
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
        self.events.append(dict(event))
        atomic_write_json(self.path / "events.json", self.events)

    def set_status(self, state: str, reason: str, **extra: Any) -> None:
        """Rewrite status.json (state in running / finished / stopped)."""
        self.status = {"state": state, "reason": reason, "updated": time.time(),
                       "pid": os.getpid(), **extra}
        atomic_write_json(self.path / "status.json", self.status)

    def write_preparation(self, info: dict[str, Any]) -> None:
        """Write preparation.json (e_max, e_min, friction search, equilibrium)."""
        atomic_write_json(self.path / "preparation.json", info)

    # ---- checkpoints -------------------------------------------------------------------------
    def write_checkpoint(self, payload: dict[str, Any]) -> None:
        """Save a checkpoint atomically; it also carries the records, events and snapshot index."""
        data = dict(payload)
        data["format"] = STORE_FORMAT
        data["series"] = self.read_series_array()
        if len(data["series"]) != self.n_records:
            raise RunStoreError(
                f"{self.path / 'series.h5'}: holds {len(data['series'])} records, expected "
                f"{self.n_records}"
            )
        data["events"] = list(self.events)
        data["snap_index"] = list(self._snap_index)
        atomic_write_bytes(self.path / "checkpoint.pkl",
                           pickle.dumps(data, protocol=pickle.HIGHEST_PROTOCOL))

    def read_checkpoint(self) -> dict[str, Any] | None:
        """The last checkpoint, or None when there is none (RunStoreError when damaged)."""
        path = self.path / "checkpoint.pkl"
        if not path.exists():
            return None
        try:
            with open(path, "rb") as fh:
                data = pickle.load(fh)
        except Exception as exc:  # noqa: BLE001 - any unpickling failure means damage
            raise RunStoreError(f"{path}: corrupt or truncated checkpoint ({exc})") from None
        if not isinstance(data, dict) or data.get("format") != STORE_FORMAT:
            raise RunStoreError(f"{path}: not a voidfabric checkpoint of format {STORE_FORMAT}")
        return data

    def restore(self, checkpoint: dict[str, Any] | None) -> None:
        """Bring the folder back to the checkpoint: records, events and snapshots after it go.

        With ``checkpoint=None`` the folder is reset to an empty run (config.json kept).
        """
        if checkpoint is None:
            series = np.zeros(0, dtype=_dtype(self.columns))
            events: list[dict[str, Any]] = []
            index: list[tuple] = []
        else:
            series = checkpoint["series"]
            if not self.columns:
                self.columns = [(n, series.dtype[n].str.lstrip("<>|="), "")
                                for n in series.dtype.names]
            events = list(checkpoint["events"])
            index = list(checkpoint["snap_index"])
        self._write_series(series)
        self.events = events
        atomic_write_json(self.path / "events.json", self.events)
        keep = {row[6].decode() for row in index}
        self._snap_index = index
        for f in self.snap_dir.glob("*.h5"):
            if f"snapshots/{f.name}" not in keep:
                f.unlink()
        for f in self.snap_dir.glob(".*.tmp"):
            f.unlink()
        for f in self.path.glob(".*.tmp"):
            f.unlink()
        self._write_index()


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------
def _read_series(path: Path) -> np.ndarray:
    import h5py

    if not path.exists():
        raise RunStoreError(f"{path}: missing from the run folder")
    try:
        with h5py.File(path, "r") as f:
            if "series" not in f:
                raise RunStoreError(f"{path}: has no 'series' dataset")
            arr = f["series"][()]
    except RunStoreError:
        raise
    except (OSError, KeyError, ValueError) as exc:
        raise RunStoreError(f"{path}: corrupt or truncated ({exc})") from None
    missing = [n for n in ("t", "step", "gamma", "tau", "sigma_yy") if n not in (arr.dtype.names
                                                                                   or ())]
    if missing:
        raise RunStoreError(f"{path}: series lacks columns {missing}")
    return arr


def _read_columns(path: Path) -> list[tuple[str, str, str]]:
    """The schema of an existing series.h5: (name, type, meaning) per column."""
    import h5py

    arr = _read_series(path)
    with h5py.File(path, "r") as f:
        attrs = dict(f["series"].attrs)
    return [(n, arr.dtype[n].str.lstrip("<>|="), str(attrs.get(f"doc_{n}", "")))
            for n in arr.dtype.names]


def series_frame(arr: np.ndarray) -> Any:
    """A structured series array as a pandas DataFrame (strings decoded, liquefied as bool)."""
    import pandas as pd

    df = pd.DataFrame({name: arr[name] for name in arr.dtype.names})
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


def _read_index(path: Path, folder: Path) -> list[SnapshotRef]:
    import h5py

    if not path.exists():
        raise RunStoreError(f"{path}: missing from the run folder")
    try:
        with h5py.File(path, "r") as f:
            idx = f["index"][()]
    except (OSError, KeyError, ValueError) as exc:
        raise RunStoreError(f"{path}: corrupt or truncated ({exc})") from None
    refs = []
    for row in idx:
        file = folder / row["file"].decode()
        if not file.is_file():
            raise RunStoreError(f"{file}: snapshot file listed in {path.name} is missing")
        refs.append(SnapshotRef(label=row["label"].decode(), step=int(row["step"]),
                                t=float(row["t"]), gamma=float(row["gamma"]),
                                reason=row["reason"].decode(), record=int(row["record"]),
                                path=file))
    return refs


def _check_snapshot_file(ref: SnapshotRef) -> None:
    import h5py

    try:
        with h5py.File(ref.path, "r") as f:
            for req in ("cell", "positions", "radii"):
                if req not in f:
                    raise RunStoreError(f"{ref.path}: snapshot has no '{req}' dataset")
    except RunStoreError:
        raise
    except (OSError, ValueError) as exc:
        raise RunStoreError(f"{ref.path}: corrupt or truncated snapshot ({exc})") from None


def load_run(path: str | Path, *, check_snapshots: bool = True) -> Run:
    """Open a run folder: config, series (DataFrame), snapshots, events, status.

    Raises RunStoreError naming the file when the folder is missing, damaged or inconsistent
    (``check_snapshots`` opens every snapshot file's header to verify it).
    """
    p = Path(path)
    if not p.is_dir():
        raise RunStoreError(f"{p}: no such run folder")
    config = _read_json(p / "config.json")
    if not isinstance(config, dict):
        raise RunStoreError(f"{p / 'config.json'}: not a JSON object")
    status = _read_json(p / "status.json")
    if not isinstance(status, dict) or status.get("state") not in ("running", "finished",
                                                                     "stopped", "interrupted",
                                                                     "failed"):
        raise RunStoreError(f"{p / 'status.json'}: no valid 'state'")
    events = _read_json(p / "events.json")
    if not isinstance(events, list):
        raise RunStoreError(f"{p / 'events.json'}: not a JSON list")
    arr = _read_series(p / "series.h5")
    snapshots = _read_index(p / "snapshots.h5", p)
    if check_snapshots:
        for ref in snapshots:
            _check_snapshot_file(ref)
    n = len(arr)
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
    prep = {}
    if (p / "preparation.json").exists():
        prep = _read_json(p / "preparation.json")
    return Run(path=p, config=config, series=series_frame(arr), snapshots=snapshots,
               events=events, status=status, preparation=prep)


def iter_snapshots(run: Run) -> Iterable[tuple[SnapshotRef, Snapshot]]:
    """Yield (ref, snapshot) for every saved snapshot of ``run``."""
    for ref in run.snapshots:
        yield ref, ref.load()
