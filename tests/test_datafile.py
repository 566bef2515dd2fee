"""The versioned data format (voidfabric.io.datafile): round trip, refusals, atomic writes."""

from __future__ import annotations

import errno
import io
import json
import pickle
import zipfile

import numpy as np
import pytest
import tinycase

from voidfabric.errors import DataError, WriteError
from voidfabric.io import datafile
from voidfabric.io.datafile import data_header, read_data, write_data


def _payload() -> dict:
    rng = np.random.default_rng(7)
    rec = np.zeros(3, dtype=[("t", "f8"), ("phase", "S12"), ("n", "i8")])
    rec["t"] = rng.normal(size=3)
    rec["phase"] = [b"shear", b"consolidated", b""]
    rec["n"] = [1, -2, 3]
    return {
        "x": rng.normal(size=(5, 2)),
        "ints": np.arange(4, dtype=np.int32),
        "records": rec,
        "scalars": {"f": 0.1 + 0.2, "neg0": -0.0, "nan": float("nan"), "inf": float("inf"),
                    "big": 2**62 + 1, "np_f": np.float64(1) / 3, "np_i": np.int64(-5),
                    "np_b": np.bool_(True), "f32": np.float32(1.1), "b": False, "none": None,
                    "s": "ünïcode"},
        "nested": [1, [2.5, "a"], {"k": np.ones(2)}, (3, 4)],
        "empty": np.zeros((0, 2)),
    }


def test_round_trip_is_exact(tmp_path):
    p = tmp_path / "d.vfdata"
    original = _payload()
    write_data(p, original, kind="test", version=3)
    back = read_data(p, kind="test", versions=[1, 3])
    np.testing.assert_array_equal(back["x"], original["x"])
    assert back["x"].tobytes() == original["x"].tobytes()
    back["x"][0, 0] = 1.0  # arrays come back writable
    assert back["ints"].dtype == np.int32
    assert back["records"].dtype == original["records"].dtype
    assert back["records"].tobytes() == original["records"].tobytes()
    sc = back["scalars"]
    assert sc["f"] == 0.1 + 0.2 and type(sc["f"]) is float
    assert str(sc["neg0"]) == "-0.0" and np.isnan(sc["nan"]) and sc["inf"] == np.inf
    assert sc["big"] == 2**62 + 1 and type(sc["big"]) is int
    assert sc["np_f"] == 1 / 3 and sc["np_i"] == -5 and sc["np_b"] is True
    assert sc["f32"].dtype == np.float32 and sc["f32"] == np.float32(1.1)  # 0-d array
    assert sc["b"] is False and sc["none"] is None and sc["s"] == "ünïcode"
    assert back["nested"][:2] == [1, [2.5, "a"]] and back["nested"][3] == [3, 4]
    np.testing.assert_array_equal(back["nested"][2]["k"], np.ones(2))
    assert back["empty"].shape == (0, 2)
    assert list(back) == list(original)  # key order kept
    head = data_header(p)
    assert (head["kind"], head["version"], head["format"]) == ("test", 3, "voidfabric-data")


def test_same_payload_same_bytes(tmp_path):
    write_data(tmp_path / "a", _payload(), kind="k", version=1)
    write_data(tmp_path / "b", _payload(), kind="k", version=1)
    assert (tmp_path / "a").read_bytes() == (tmp_path / "b").read_bytes()


def test_not_plain_data_is_refused(tmp_path):
    for bad in ({"o": np.array([object()])}, {"c": object()}, {1: 2},
                {"__array__": 0}, {"s": {1, 2}}):
        with pytest.raises(TypeError):
            write_data(tmp_path / "x", bad, kind="k", version=1)
    assert not (tmp_path / "x").exists()


def _one_line(exc: BaseException) -> str:
    msg = str(exc)
    assert "\n" not in msg
    return msg


def test_kind_and_version_are_checked(tmp_path):
    p = tmp_path / "d.vfdata"
    write_data(p, {"a": 1}, kind="checkpoint", version=2)
    with pytest.raises(DataError, match="'checkpoint'.*not 'cache.prepared'") as e:
        read_data(p, kind="cache.prepared", versions=2)
    assert _one_line(e.value).startswith(str(p))
    with pytest.raises(DataError, match="checkpoint version 2 is not supported") as e:
        read_data(p, kind="checkpoint", versions=[1])
    _one_line(e.value)


def _rewrite(p, change):
    """Rewrite the archive with valid zip CRCs but ``change(name, bytes)`` applied."""
    with zipfile.ZipFile(p) as z:
        members = [(i.filename, z.read(i)) for i in z.infolist()]
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, data in members:
            data = change(name, data)
            if data is not None:
                z.writestr(name, data)
    p.write_bytes(buf.getvalue())


def test_checksum_catches_a_changed_value(tmp_path):
    p = tmp_path / "d.vfdata"
    write_data(p, {"a": np.arange(3.0), "b": 1.5}, kind="k", version=1)

    def change_array(name, data):
        if name == "arrays/0.npy":
            arr = np.lib.format.read_array(io.BytesIO(data))
            arr[1] = 7.0
            out = io.BytesIO()
            np.lib.format.write_array(out, arr)
            return out.getvalue()
        return data

    _rewrite(p, change_array)
    with pytest.raises(DataError, match="checksum mismatch"):
        read_data(p, kind="k", versions=1)
    write_data(p, {"a": np.arange(3.0), "b": 1.5}, kind="k", version=1)
    _rewrite(p, lambda n, d: d.replace(b"1.5", b"2.5") if n == "payload.json" else d)
    with pytest.raises(DataError, match="checksum mismatch"):
        read_data(p, kind="k", versions=1)
    write_data(p, {"a": np.arange(3.0)}, kind="k", version=1)
    _rewrite(p, lambda n, d: None if n == "arrays/0.npy" else d)
    with pytest.raises(DataError, match="missing"):
        read_data(p, kind="k", versions=1)


def test_truncated_and_foreign_files(tmp_path):
    p = tmp_path / "d.vfdata"
    write_data(p, {"a": np.arange(1000.0)}, kind="k", version=1)
    data = p.read_bytes()
    for cut in (0, 3, 10, len(data) // 2, len(data) - 1):
        p.write_bytes(data[:cut])
        with pytest.raises(DataError, match=str(p)) as e:
            read_data(p, kind="k", versions=1)
        _one_line(e.value)
    p.write_bytes(b"PK\x03\x04" + b"\0" * 100)
    with pytest.raises(DataError):
        read_data(p, kind="k", versions=1)
    with pytest.raises(DataError, match="no such file"):
        read_data(tmp_path / "nope", kind="k", versions=1)
    np.savez(tmp_path / "plain.npz", a=np.ones(2))  # a zip, but not ours
    with pytest.raises(DataError, match="missing"):
        read_data(tmp_path / "plain.npz", kind="k", versions=1)


class _Planted:
    """Unpickling this writes a marker file: the test that nothing unpickles."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_pickled_payloads_never_run(tmp_path):
    marker = tmp_path / "MARKER"
    evil = pickle.dumps(_Planted(marker))
    assert not marker.exists()
    p = tmp_path / "d.vfdata"
    p.write_bytes(evil)  # a bare pickle
    with pytest.raises(DataError):
        read_data(p, kind="k", versions=1)
    # an object array inside an otherwise valid archive (the .npy pickles it)
    write_data(p, {"a": np.arange(2.0)}, kind="k", version=1)
    obj = io.BytesIO()
    np.lib.format.write_array(obj, np.array([_Planted(marker)], dtype=object), allow_pickle=True)
    members = {}
    with zipfile.ZipFile(p) as z:
        for n in z.namelist():
            members[n] = z.read(n)
    head = json.loads(members["header.json"])
    # the checksum as the format states it is the one written: the crafted file below passes it
    kept = ((n, d) for n, d in members.items() if n != "header.json")
    assert tinycase.datafile_sha256(kept) == head["sha256"]
    members["arrays/0.npy"] = obj.getvalue()
    head["sha256"] = tinycase.datafile_sha256([("payload.json", members["payload.json"]),
                                 ("arrays/0.npy", members["arrays/0.npy"])])
    members["header.json"] = json.dumps(head).encode()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for n, d in members.items():
            z.writestr(n, d)
    p.write_bytes(buf.getvalue())
    with pytest.raises(DataError, match="damaged"):
        read_data(p, kind="k", versions=1)
    assert not marker.exists()


def test_write_failures_keep_the_old_file(tmp_path, monkeypatch):
    p = tmp_path / "d.vfdata"
    write_data(p, {"v": 1}, kind="k", version=1)
    real_replace = datafile.os.replace

    for code, text in ((errno.ENOSPC, "no space left"), (errno.EACCES, "permission denied"),
                       (errno.EROFS, "read-only")):
        def failing(*a, code=code, **kw):
            raise OSError(code, "injected")

        monkeypatch.setattr(datafile.os, "replace", failing)
        with pytest.raises(WriteError, match=f"{p}: cannot write: {text}") as e:
            write_data(p, {"v": 2}, kind="k", version=1)
        _one_line(e.value)
        monkeypatch.setattr(datafile.os, "replace", real_replace)
        assert read_data(p, kind="k", versions=1) == {"v": 1}
        assert [f.name for f in tmp_path.iterdir()] == ["d.vfdata"]  # no temporary left


def test_free_space_is_checked_first(tmp_path, monkeypatch):
    import shutil
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**6, 10**6 - 1000, 1000))
    p = tmp_path / "d.vfdata"
    with pytest.raises(WriteError, match="not enough free space"):
        write_data(p, {"a": np.zeros(10_000)}, kind="k", version=1)
    assert not list(tmp_path.iterdir())
