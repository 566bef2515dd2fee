"""Folders and files from someone else: links, traversal, special files, bombs, flipped bytes.

Each case plants what an attacker or a clumsy user could, then checks that voidfabric refuses in
one line and that nothing outside the folder was read, written or deleted.
"""

from __future__ import annotations

import bz2
import gzip
import io
import json
import os
import shutil
import threading
import time
import zipfile

import h5py
import numpy as np
import pytest

from voidfabric import Snapshot
from voidfabric._safefs import READ_LIMIT_ENV, publish_tree, read_limit
from voidfabric.cache import entry_path, read_entry, write_entry
from voidfabric.cli import main
from voidfabric.errors import DataError, RunStoreError, WriteError
from voidfabric.io import read_snapshot
from voidfabric.io.datafile import encode_data, read_data, write_data
from voidfabric.protocols.writers import SERIES_SCHEMA
from voidfabric.store import (
    CHECKPOINT_FILE,
    CHECKPOINT_VERSION,
    RunLock,
    RunWriter,
    load_run,
    read_snapshot_h5,
)


def _snap(n: int = 6, seed: int = 0) -> Snapshot:
    rng = np.random.default_rng(seed)
    cell = np.array([[1e-2, 2e-3], [0.0, 1e-2]])
    return Snapshot(cell, rng.uniform(0, 1e-2, (n, 2)), rng.uniform(4e-4, 6e-4, n))


def _row(k: int) -> dict:
    return {"t": 0.1 * k, "step": 10 * k, "phase": "shear", "gamma": 1e-3 * k, "tau": 5.0 * k,
            "sigma_xx": 1e5, "sigma_yy": 9e4, "p": 9.5e4, "Z": 4.0, "E_d": 0.3, "A_d": 0.01,
            "void_ratio": 0.2}


def _run(tmp_path, n_snaps: int = 2):
    w = RunWriter.create(tmp_path / "run", {"name": "x"}, SERIES_SCHEMA)
    w.append_records([_row(k) for k in range(4)])
    for k in range(n_snaps):
        w.add_snapshot(_snap(seed=k), step=10 * k, t=0.1 * k, gamma=0.0, reason="every",
                       record=k)
    w.set_status("running", "shearing")
    return w


def _outside(tmp_path):
    """A folder outside the run with files named as the store names its own."""
    out = tmp_path / "elsewhere"
    out.mkdir()
    for name in ("snap_00000.h5", "snap_00007.h5", "precious.h5", ".x.abcdefgh.tmp"):
        (out / name).write_bytes(b"not yours")
    return out


# -- 10: resume never deletes or writes outside the run folder ---------------------------------
def test_restore_through_a_linked_snapshots_folder_deletes_nothing_there(tmp_path):
    w = _run(tmp_path)
    w.write_checkpoint({"state": 1})
    w.close()
    outside = _outside(tmp_path)
    before = {p.name: p.read_bytes() for p in outside.iterdir()}
    snaps = w.path / "snapshots"
    for f in snaps.iterdir():
        f.unlink()
    snaps.rmdir()
    snaps.symlink_to(outside, target_is_directory=True)
    with pytest.raises(WriteError, match="symbolic link"):
        w2 = RunWriter.reopen(w.path)
        w2.restore(w2.read_checkpoint())
    assert {p.name: p.read_bytes() for p in outside.iterdir()} == before


def test_restore_deletes_only_its_own_files_and_never_a_link_target(tmp_path):
    w = _run(tmp_path, n_snaps=3)
    w.write_checkpoint({"state": 1})
    w.add_snapshot(_snap(seed=9), step=40, t=0.4, gamma=0.0, reason="every", record=3)
    w.close()
    snaps = w.path / "snapshots"
    victim = tmp_path / "victim.h5"
    victim.write_bytes(b"keep me")
    (snaps / "snap_00009.h5").symlink_to(victim)  # a link with a store-like name
    (snaps / "notes.h5").write_bytes(b"the user's")  # a file the store never names
    (w.path / ".series.h5.abcdefgh.tmp").write_bytes(b"a left-over temporary")
    w2 = RunWriter.reopen(w.path)
    w2.restore(w2.read_checkpoint())
    w2.close()
    names = {p.name for p in snaps.iterdir()}
    assert "snap_00003.h5" not in names  # after the checkpoint: gone
    assert {"snap_00000.h5", "snap_00001.h5", "snap_00002.h5", "notes.h5",
            "snap_00009.h5"} <= names
    assert victim.read_bytes() == b"keep me"
    assert not (w.path / ".series.h5.abcdefgh.tmp").exists()


# -- 11: writer.lock is never followed ------------------------------------------------------
@pytest.mark.parametrize("how", ["symlink", "hardlink"])
def test_a_planted_lock_file_is_never_truncated(tmp_path, how):
    w = _run(tmp_path)
    w.close()
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    lock = w.path / "writer.lock"
    lock.unlink()
    (lock.symlink_to if how == "symlink" else lock.hardlink_to)(victim)
    with pytest.raises(WriteError, match="symbolic link|hard link"):
        RunLock(w.path).acquire()
    with pytest.raises(WriteError):
        RunWriter.reopen(w.path)
    assert victim.read_text() == "precious"


# -- 12: outputs never written through links --------------------------------------------------
def test_publish_refuses_a_link_in_the_output_folder(tmp_path):
    stage, dest = tmp_path / "stage", tmp_path / "dest"
    (stage / "figures").mkdir(parents=True)
    (stage / "report.md").write_text("new")
    (stage / "figures" / "a.png").write_bytes(b"png")
    (dest / "figures").mkdir(parents=True)
    victim = tmp_path / "victim"
    victim.write_text("precious")
    (dest / "figures" / "a.png").symlink_to(victim)
    with pytest.raises(WriteError, match="symbolic link"):
        publish_tree(stage, dest)
    assert victim.read_text() == "precious" and not (dest / "report.md").exists()
    (dest / "figures" / "a.png").unlink()
    publish_tree(stage, dest)
    assert (dest / "report.md").read_text() == "new"


def test_report_never_writes_through_planted_links(tmp_path, capsys):
    from voidfabric.testing.synthetic import write_synthetic_run

    run = write_synthetic_run(tmp_path / "run", liquefy=False, n_post_half=2)
    victim = tmp_path / "victim.md"
    victim.write_text("precious")
    rep = run / "report"
    rep.mkdir()
    (rep / "report.md").symlink_to(victim)
    assert main(["report", str(run), "--no-pdf", "--dpi", "30", "--no-snapshots",
                 "--figures", "trajectory"]) == 2
    # the error is one line, after the progress lines of the work done before the publish
    err = [ln for ln in capsys.readouterr().err.splitlines()
           if not ln.startswith("voidfabric report: ")]
    assert len(err) == 1 and "symbolic link" in err[0]
    assert victim.read_text() == "precious"
    (rep / "report.md").unlink()
    shutil.rmtree(rep)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    rep.symlink_to(elsewhere, target_is_directory=True)  # the whole folder a link
    assert main(["report", str(run), "--no-pdf", "--dpi", "30", "--no-snapshots",
                 "--figures", "trajectory"]) == 2
    assert "symbolic link" in capsys.readouterr().err
    assert list(elsewhere.iterdir()) == []


# -- index paths stay inside the folder ------------------------------------------------------
@pytest.mark.parametrize("bad", ["../elsewhere/snap_00000.h5", "/etc/hostname",
                                 "snapshots/../../x.h5", "snapshots/link.h5"])
def test_index_paths_outside_the_folder_are_refused(tmp_path, bad):
    w = _run(tmp_path, n_snaps=1)
    w.close()
    outside = _outside(tmp_path)
    (w.path / "snapshots" / "link.h5").symlink_to(outside / "snap_00000.h5")
    with h5py.File(w.path / "snapshots.h5", "a") as f:
        idx = f["index"][()]
        idx["file"][0] = bad.encode()
        del f["index"]
        f["index"] = idx
    with pytest.raises(RunStoreError, match="refused|symbolic link"):
        load_run(w.path)


def test_checkpoint_index_paths_outside_the_folder_are_refused(tmp_path):
    w = _run(tmp_path, n_snaps=1)
    w.write_checkpoint({"state": 1})
    assert w.read_checkpoint()["state"] == 1
    # a checkpoint crafted by someone else: valid as a data file, its index names a path out
    path = w.path / CHECKPOINT_FILE
    data = read_data(path, kind="checkpoint", versions=CHECKPOINT_VERSION)
    data["snap_index"]["file"][0] = b"../../etc/x.h5"
    write_data(path, data, kind="checkpoint", version=CHECKPOINT_VERSION)
    with pytest.raises(RunStoreError, match="refused"):
        w.read_checkpoint()
    w.close()


# -- 13: only regular files, bounded reads ---------------------------------------------------
def test_devices_and_fifos_are_refused_at_once(tmp_path):
    if os.path.exists("/dev/zero"):
        for fmt in ("text", "json", "lammps", None):
            with pytest.raises(DataError, match="device"):
                read_snapshot("/dev/zero", format=fmt)
    fifo = tmp_path / "pipe.txt"
    os.mkfifo(fifo)
    done = threading.Event()

    def read() -> None:
        with pytest.raises(DataError, match="FIFO"):
            read_snapshot(fifo, format="text")
        done.set()

    t = threading.Thread(target=read, daemon=True)
    t.start()
    t.join(10)
    assert done.is_set(), "reading a FIFO blocked"


@pytest.mark.parametrize("codec", [gzip.compress, bz2.compress])
def test_a_decompression_bomb_is_refused_before_it_fills_memory(tmp_path, monkeypatch, codec):
    monkeypatch.setenv(READ_LIMIT_ENV, "8M")
    p = tmp_path / "bomb.txt"
    p.write_bytes(codec(b"# columns x y r\n" + b"0" * (64 << 20)))
    t0 = time.monotonic()
    with pytest.raises(DataError, match="read limit|decompression bomb"):
        read_snapshot(p, format="text", cell=[1, 0, 0, 1])
    assert time.monotonic() - t0 < 20
    assert main(["describe", str(p), "--format", "text"]) == 2


def test_the_read_limit_is_the_users_to_raise(monkeypatch, tmp_path):
    monkeypatch.setenv(READ_LIMIT_ENV, "1K")
    assert read_limit() == 1024
    p = tmp_path / "s.json"
    p.write_text(json.dumps({"cell": [[1, 0], [0, 1]], "positions": [[0.5, 0.5]] * 100,
                             "radii": [0.01] * 100}))
    with pytest.raises(DataError, match=f"read limit.*{READ_LIMIT_ENV}"):
        read_snapshot(p)
    monkeypatch.setenv(READ_LIMIT_ENV, "1M")
    assert len(read_snapshot(p).radii) == 100


def test_a_series_declaring_10_gb_is_refused_without_allocating(tmp_path, monkeypatch):
    w = _run(tmp_path)
    w.close()
    with h5py.File(w.path / "series.h5", "a") as f:
        dtype = f["series"].dtype
        attrs = dict(f["series"].attrs)
        del f["series"]
        ds = f.create_dataset("series", shape=(10**10 // dtype.itemsize,), dtype=dtype,
                              chunks=(1024,))  # nothing written: a small file
        for k, v in attrs.items():
            ds.attrs[k] = v
    assert (w.path / "series.h5").stat().st_size < 1 << 20
    with pytest.raises(RunStoreError, match="declares 9.3 GiB, more than the read limit"):
        load_run(w.path)
    monkeypatch.setenv(READ_LIMIT_ENV, "64G")  # within the limit, still more than the file
    with pytest.raises(RunStoreError, match="declares 9.3 GiB but the file holds only"):
        load_run(w.path)


def _deflated_bomb(tmp_path, kind: str) -> bytes:
    """A valid-looking data file whose one array member inflates to 3 GiB."""
    good = encode_data({"a": np.zeros(4)}, kind=kind, version=1)
    zin = zipfile.ZipFile(io.BytesIO(good))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as z:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename.endswith(".npy"):
                header = np.lib.format.header_data_from_array_1_0(np.zeros(3 << 27))
                buf = io.BytesIO()
                np.lib.format.write_array_header_1_0(buf, header)
                z.writestr(zipfile.ZipInfo(info.filename), buf.getvalue() + b"\0" * (1 << 20),
                           compress_type=zipfile.ZIP_DEFLATED)
            else:
                z.writestr(info, data)
    return out.getvalue()


def test_a_deflated_member_in_a_checkpoint_is_refused_unread(tmp_path):
    p = tmp_path / "checkpoint.vfdata"
    p.write_bytes(_deflated_bomb(tmp_path, "checkpoint"))
    with pytest.raises(DataError, match="compressed"):
        read_data(p, kind="checkpoint", versions=1)


def test_a_crafted_npy_header_never_allocates(tmp_path):
    """A member declaring 32 GB in 32 bytes, with a valid checksum over the crafted bytes."""
    from voidfabric.io.datafile import _digest

    header = np.lib.format.header_data_from_array_1_0(np.zeros(4))
    header["shape"] = (4 << 30,)
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, header)
    members = [("payload.json", json.dumps({"a": {"__array__": 0}}).encode()),
               ("arrays/0.npy", buf.getvalue() + b"\0" * 32)]
    head = {"format": "voidfabric-data", "format_version": 1, "kind": "checkpoint",
            "version": 1, "arrays": 1, "sha256": _digest(members)}
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as z:
        z.writestr("header.json", json.dumps(head))
        for name, data in members:
            z.writestr(name, data)
    p = tmp_path / "c.vfdata"
    p.write_bytes(out.getvalue())
    with pytest.raises(DataError, match="declares 34359738368 bytes of data and holds 32"):
        read_data(p, kind="checkpoint", versions=1)


def test_a_bombed_cache_entry_is_recomputed(tmp_path, monkeypatch):
    monkeypatch.setenv("VOIDFABRIC_CACHE", str(tmp_path / "cache"))
    assert write_entry("prepared", "k1", {"a": np.arange(3.0)}) is not None
    entry_path("prepared", "k1").write_bytes(_deflated_bomb(tmp_path, "cache.prepared"))
    assert read_entry("prepared", "k1") is None  # a miss: recomputed and overwritten
    assert write_entry("prepared", "k1", {"a": np.arange(3.0)}) is not None
    np.testing.assert_array_equal(read_entry("prepared", "k1")["a"], np.arange(3.0))


def test_a_bombed_npz_is_refused(tmp_path):
    out = io.BytesIO()
    header = np.lib.format.header_data_from_array_1_0(np.zeros((3 << 26, 2)))
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, header)
    with zipfile.ZipFile(out, "w") as z:
        z.writestr("positions.npy", buf.getvalue() + b"\0" * 1000,
                   compress_type=zipfile.ZIP_DEFLATED)
    p = tmp_path / "b.npz"
    p.write_bytes(out.getvalue())
    with pytest.raises(DataError, match="declares"):
        read_snapshot(p)


# -- 14: checksums of the series and the snapshots --------------------------------------------
def _flip(path, n: int = 16) -> None:
    """Flip n bytes inside the largest dataset's stored bytes."""
    with h5py.File(path, "r") as f:
        name = max(f, key=lambda k: f[k].id.get_storage_size())
        offset = f[name].id.get_offset()
        size = f[name].id.get_storage_size()
    assert offset is not None and size >= n
    data = bytearray(path.read_bytes())
    for k in range(n):
        data[offset + (k * size) // n] ^= 0xFF
    path.write_bytes(bytes(data))


def test_flipped_bytes_in_the_series_name_the_file(tmp_path):
    w = _run(tmp_path)
    w.close()
    _flip(w.path / "series.h5")
    with pytest.raises(RunStoreError, match=r"series\.h5: checksum mismatch"):
        load_run(w.path)


def test_flipped_bytes_in_a_snapshot_name_the_file(tmp_path):
    w = _run(tmp_path, n_snaps=1)
    w.close()
    path = w.path / "snapshots" / "snap_00000.h5"
    _flip(path)
    run = load_run(w.path)
    with pytest.raises(RunStoreError, match=r"snap_00000\.h5: checksum mismatch"):
        run.snapshots[0].load()
    with pytest.raises(DataError, match="checksum mismatch"):
        read_snapshot_h5(path)
