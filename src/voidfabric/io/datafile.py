"""voidfabric's versioned data files: numpy arrays plus JSON, a schema version, a checksum.

Checkpoints and the preparation cache are written in this format, so opening a run folder or a
cache that someone else wrote can never run code: nothing here unpickles, evaluates or imports.

A data file is a ZIP archive (stored, not compressed, with fixed member timestamps, so the same
payload always gives the same bytes) holding:

``header.json``
    ``{"format": "voidfabric-data", "format_version": 1, "kind": ..., "version": ...,
    "sha256": ..., "arrays": n}``: ``kind`` names the schema (``"checkpoint"``,
    ``"cache.prepared"``...), ``version`` its integer version.
``payload.json``
    the payload as JSON, each numpy array replaced by ``{"__array__": k}``.
``arrays/<k>.npy``
    the arrays in numpy's ``.npy`` format (read with ``allow_pickle=False``; object arrays are
    refused when writing).

``sha256`` is the SHA-256 of ``payload.json`` and every ``arrays/<k>.npy`` in order, each preceded
by its name (UTF-8) and its length in bytes (8 bytes, little-endian), so any changed, missing or
extra byte of the content is detected. The
header is checked first: an unknown format, kind or version is refused before the content is
parsed.

A payload is a dict with string keys whose values are numpy arrays, numbers (Python or numpy
scalars), bools, strings, None, and lists / tuples / dicts of those. Tuples come back as lists and
numpy float64 / integer / bool scalars as Python numbers (float64 values bit for bit); other
numpy scalars (float32, complex...) travel as 0-d arrays, so their dtype survives.

:func:`atomic_path` and :func:`atomic_write_bytes` are the package's one way to replace a file
atomically (temporary file in the same folder, fsync, rename, fsync of the folder); write failures
(permission, read-only file system, disk full) raise :class:`voidfabric.errors.WriteError` with
one line naming the path, and leave the previous version of the file untouched.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import io
import json
import math
import os
import shutil
import tempfile
import zipfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from .._safefs import check_declared, open_regular
from ..errors import DataError, WriteError

__all__ = ["FORMAT", "FORMAT_VERSION", "atomic_path", "atomic_write_bytes", "atomic_write_json",
           "check_free_space", "os_error_reason",
           "data_header", "read_data", "write_data", "write_error"]

FORMAT = "voidfabric-data"
FORMAT_VERSION = 1
_ARRAY_KEY = "__array__"
_DATE = (1980, 1, 1, 0, 0, 0)
#: free space kept in reserve beyond the size of a write (bytes)
FREE_SPACE_RESERVE = 256 * 1024


# --------------------------------------------------------------------------------------------
# atomic files and write failures
# --------------------------------------------------------------------------------------------
def os_error_reason(exc: OSError) -> str:
    """A short lower-case reason for an OSError ("permission denied", "no space left...")."""
    why = {errno.ENOSPC: "no space left on the device", errno.EDQUOT: "disk quota exceeded",
           errno.EACCES: "permission denied", errno.EPERM: "operation not permitted",
           errno.EROFS: "read-only file system", errno.EIO: "input/output error"
           }.get(exc.errno or 0)
    return why or exc.strerror or str(exc) or type(exc).__name__


def write_error(path: str | Path, exc: OSError) -> WriteError:
    """A one-line WriteError for an OSError raised while writing ``path``."""
    return WriteError(f"{path}: cannot write: {os_error_reason(exc)}")


def check_free_space(folder: str | Path, nbytes: int, *, target: str | Path | None = None
                     ) -> None:
    """Raise WriteError when ``folder``'s file system has less than ``nbytes`` (+ a reserve) free.

    ``target`` is the file named in the message (default the folder).
    """
    try:
        free = shutil.disk_usage(folder).free
    except OSError:  # no statvfs here: let the write itself report
        return
    need = int(nbytes) + FREE_SPACE_RESERVE
    if free < need:
        raise WriteError(f"{target or folder}: cannot write: not enough free space "
                         f"({need / 1e6:.2f} MB needed, {free / 1e6:.2f} MB free)")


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
def atomic_path(path: str | Path) -> Iterator[str]:
    """Yield a temporary path beside ``path``; on success fsync it and rename it to ``path``.

    Whatever the body writes to the temporary file replaces ``path`` in one step (the folder is
    fsynced too); on any exception the temporary file is removed and ``path`` is untouched. An
    OSError (permission, read-only, disk full) becomes a one-line WriteError naming ``path``.
    """
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
        os.chmod(tmp, _FILE_MODE)
    except OSError as exc:
        raise write_error(path, exc) from None
    try:
        yield tmp
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, WriteError):
            raise write_error(path, exc) from None
        raise
    _fsync_dir(path.parent)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically, after checking there is room for it."""
    path = Path(path)
    check_free_space(path.parent, len(data), target=path)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)


def json_default(obj: Any) -> Any:
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, bytes):
        return obj.decode()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON-able: {type(obj).__name__}")


def atomic_write_json(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically (numpy scalars and arrays as numbers/lists)."""
    text = json.dumps(obj, indent=2, default=json_default, allow_nan=True)
    atomic_write_bytes(path, (text + "\n").encode())


# --------------------------------------------------------------------------------------------
# encoding
# --------------------------------------------------------------------------------------------
def _encode(obj: Any, arrays: list[np.ndarray], where: str) -> Any:
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return float(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.float64):
        return float(obj)
    if isinstance(obj, np.generic):
        obj = np.asarray(obj)
    if isinstance(obj, np.ndarray):
        if obj.dtype.hasobject:
            raise TypeError(f"write_data: {where}: object arrays are not data (dtype {obj.dtype})")
        arrays.append(obj)
        return {_ARRAY_KEY: len(arrays) - 1}
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, str):
                raise TypeError(f"write_data: {where}: key {k!r} is not a string")
            if k == _ARRAY_KEY:
                raise TypeError(f"write_data: {where}: the key {_ARRAY_KEY!r} is reserved")
            out[k] = _encode(v, arrays, f"{where}.{k}")
        return out
    if isinstance(obj, (list, tuple)):
        return [_encode(v, arrays, f"{where}[{i}]") for i, v in enumerate(obj)]
    raise TypeError(f"write_data: {where}: {type(obj).__name__} is not plain data")


def _digest(members: Iterable[tuple[str, bytes]]) -> str:
    h = hashlib.sha256()
    for name, data in members:
        h.update(name.encode())
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)
    return h.hexdigest()


def encode_data(payload: dict[str, Any], *, kind: str, version: int) -> bytes:
    """The bytes of the data file :func:`write_data` writes."""
    if not isinstance(payload, dict):
        raise TypeError(f"write_data: the payload must be a dict, not {type(payload).__name__}")
    if not isinstance(kind, str) or not kind:
        raise TypeError(f"write_data: kind must be a non-empty string, not {kind!r}")
    arrays: list[np.ndarray] = []
    tree = _encode(payload, arrays, "payload")
    members = [("payload.json", json.dumps(tree, allow_nan=True).encode())]
    for k, arr in enumerate(arrays):
        buf = io.BytesIO()
        np.lib.format.write_array(buf, np.asanyarray(arr), allow_pickle=False)
        members.append((f"arrays/{k}.npy", buf.getvalue()))
    header = {"format": FORMAT, "format_version": FORMAT_VERSION, "kind": kind,
              "version": int(version), "arrays": len(arrays), "sha256": _digest(members)}
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_STORED) as z:
        for name, data in [("header.json", json.dumps(header, sort_keys=True).encode()),
                           *members]:
            info = zipfile.ZipInfo(name, date_time=_DATE)
            info.external_attr = 0o644 << 16
            z.writestr(info, data)
    return out.getvalue()


def write_data(path: str | Path, payload: dict[str, Any], *, kind: str, version: int) -> None:
    """Write ``payload`` (plain data, see the module docstring) to ``path`` atomically.

    ``kind`` names the schema and ``version`` its version; :func:`read_data` checks both.
    Raises TypeError for a payload that is not plain data (a bug of the caller) and WriteError
    when the file cannot be written (no space, no permission); the old file then stays.
    """
    atomic_write_bytes(path, encode_data(payload, kind=kind, version=version))


# --------------------------------------------------------------------------------------------
# decoding
# --------------------------------------------------------------------------------------------
def _decode(obj: Any, arrays: list[np.ndarray]) -> Any:
    if isinstance(obj, dict):
        if _ARRAY_KEY in obj:
            k = obj[_ARRAY_KEY]
            if len(obj) != 1 or not isinstance(k, int) or isinstance(k, bool) \
                    or not 0 <= k < len(arrays):
                raise ValueError(f"bad array reference {obj!r}")
            return arrays[k]
        return {k: _decode(v, arrays) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_decode(v, arrays) for v in obj]
    return obj


def _json_constant(name: str) -> float:
    return {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}[name]


class _Reader:
    """An open data file: the header checked, members readable with their sizes bounded."""

    def __init__(self, path: Path, z: zipfile.ZipFile, size: int) -> None:
        self.path = path
        self.z = z
        self.size = size

    def member(self, name: str) -> bytes:
        try:
            info = self.z.getinfo(name)
        except KeyError:
            raise DataError(f"{self.path}: damaged data file: member {name!r} missing") from None
        # members are stored, never compressed: a member's bytes lie in the file, so a
        # member larger than the file, or a compressed one (a bomb), is refused unread
        if info.compress_type != zipfile.ZIP_STORED or info.compress_size != info.file_size:
            raise DataError(f"{self.path}: damaged data file: member {name!r} is compressed "
                            "(voidfabric stores its members); refused unread")
        check_declared(self.path, f"data file member {name!r}", info.file_size,
                       available=self.size)
        data = self.z.read(info)
        if name.endswith(".npy"):
            _check_npy(self.path, name, data)
        return data

    def header(self) -> dict[str, Any]:
        try:
            head = json.loads(self.member("header.json"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            raise DataError(f"{self.path}: damaged data file: unreadable header") from None
        if not isinstance(head, dict) or head.get("format") != FORMAT:
            raise DataError(f"{self.path}: not a voidfabric data file")
        if head.get("format_version") != FORMAT_VERSION:
            raise DataError(f"{self.path}: data file format version "
                            f"{head.get('format_version')!r} is not supported (this voidfabric "
                            f"reads {FORMAT_VERSION})")
        return head


@contextlib.contextmanager
def _open(path: str | Path) -> Iterator[_Reader]:
    path = Path(path)
    try:
        with open_regular(path) as fh:
            if fh.read(4) != b"PK\x03\x04":
                raise DataError(f"{path}: not a voidfabric data file (damaged, truncated or "
                                f"another format)")
            fh.seek(0)
            size = os.fstat(fh.fileno()).st_size
            with zipfile.ZipFile(fh) as z:
                yield _Reader(path, z, size)
    except FileNotFoundError:
        raise DataError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise DataError(f"{path}: is a folder, not a data file") from None
    except PermissionError:
        raise DataError(f"{path}: cannot read: permission denied") from None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, NotImplementedError) as exc:
        raise DataError(f"{path}: damaged or truncated data file ({exc})") from None
    except OSError as exc:
        raise DataError(f"{path}: cannot read: {exc.strerror or exc}") from None


def _check_npy(path: Path, name: str, data: bytes) -> None:
    """Refuse an ``.npy`` member whose header declares more bytes than the member holds
    (numpy would allocate the declared array before reading it)."""
    buf = io.BytesIO(data)
    try:
        major, _minor = np.lib.format.read_magic(buf)
        if major == 1:
            shape, _order, dtype = np.lib.format.read_array_header_1_0(buf)
        else:
            shape, _order, dtype = np.lib.format.read_array_header_2_0(buf)
    except (ValueError, OSError, EOFError, SyntaxError, TypeError) as exc:
        raise DataError(f"{path}: damaged data file: member {name!r} ({exc})") from None
    if dtype.hasobject:
        raise DataError(f"{path}: damaged data file: member {name!r} holds objects, not data")
    need = math.prod(int(d) for d in shape) * dtype.itemsize
    if need != len(data) - buf.tell():
        raise DataError(f"{path}: damaged data file: member {name!r} declares {need} bytes of "
                        f"data and holds {len(data) - buf.tell()}")


def data_header(path: str | Path) -> dict[str, Any]:
    """The header of a data file (format, kind, version, sha256) without reading its content."""
    with _open(path) as r:
        return r.header()


def read_data(path: str | Path, *, kind: str, versions: int | Iterable[int]) -> dict[str, Any]:
    """Read a data file written by :func:`write_data`; return its payload.

    Raises DataError (one line naming ``path``) when the file is missing, truncated or damaged,
    is of another kind, has a version not in ``versions``, or fails its checksum. Never runs
    code from the file: JSON and ``.npy`` arrays only, with ``allow_pickle=False``.
    """
    accepted = {int(versions)} if isinstance(versions, int) else {int(v) for v in versions}
    with _open(path) as r:
        head = r.header()
        if head.get("kind") != kind:
            raise DataError(f"{path}: holds a {head.get('kind')!r} data file, not {kind!r}")
        version = head.get("version")
        if isinstance(version, bool) or not isinstance(version, int) or version not in accepted:
            raise DataError(f"{path}: {kind} version {version!r} is not supported (this "
                            f"voidfabric reads version {', '.join(map(str, sorted(accepted)))})")
        n = head.get("arrays")
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise DataError(f"{path}: damaged data file: bad array count {n!r}")
        expected = ["payload.json", *(f"arrays/{k}.npy" for k in range(n))]
        extra = sorted(set(r.z.namelist()) - set(expected) - {"header.json"})
        if extra:
            raise DataError(f"{path}: damaged data file: unexpected members {extra[:3]}")
        members = [(name, r.member(name)) for name in expected]
    if _digest(members) != head.get("sha256"):
        raise DataError(f"{path}: checksum mismatch: the file was changed or damaged")
    try:
        arrays = [np.lib.format.read_array(io.BytesIO(data), allow_pickle=False).copy()
                  for _name, data in members[1:]]  # copies: writable, own their memory
        tree = json.loads(members[0][1], parse_constant=_json_constant)
        payload = _decode(tree, arrays)
    except (ValueError, UnicodeDecodeError, OSError, EOFError) as exc:
        raise DataError(f"{path}: damaged data file ({exc})") from None
    except MemoryError:
        raise DataError(f"{path}: its arrays do not fit in memory") from None
    if not isinstance(payload, dict):
        raise DataError(f"{path}: damaged data file: the payload is not an object")
    return payload
