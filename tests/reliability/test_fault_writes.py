"""Write failures: read-only and permission-denied folders, a full disk, injected
ENOSPC / EACCES in the store's write path. Each is one line naming the path and a non-zero exit,
and what is already on disk stays consistent and resumable.

Before the fix these were tracebacks, and writing a snapshot onto a full disk crashed the
process (SIGSEGV inside h5py). The full-disk cases use a small tmpfs (mounted here when the
machine allows it, else skipped).
"""

from __future__ import annotations

import errno
import subprocess
import sys
import textwrap
import uuid

import numpy as np
import pytest

from voidfabric import Snapshot
from voidfabric.errors import WriteError
from voidfabric.io import datafile
from voidfabric.protocols.writers import SERIES_SCHEMA
from voidfabric.store import RunWriter, load_run
from voidfabric.testing.synthetic import write_synthetic_run


def _snap(n: int, seed: int = 0) -> Snapshot:
    rng = np.random.default_rng(seed)
    return Snapshot(np.eye(2), rng.uniform(0, 1, (n, 2)), np.full(n, 1e-4),
                    velocities=rng.normal(size=(n, 2)))


def _row(k: int) -> dict:
    return {"t": 0.1 * k, "step": k, "gamma": 1e-3 * k, "tau": float(k), "sigma_yy": 1e5}


def _writer(path):
    w = RunWriter.create(path, {"name": "w"}, SERIES_SCHEMA)
    w.append_records([_row(k) for k in range(3)])
    w.add_snapshot(_snap(5), step=1, t=0.1, gamma=0.0, reason="reversal", record=1)
    w.write_checkpoint({"engine": {"k": 3}})
    return w


def _errors(capsys) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if "error" in line]


def _one_line(exc: BaseException, *parts: str) -> None:
    msg = str(exc)
    assert "\n" not in msg, msg
    for part in parts:
        assert part in msg, (part, msg)


@pytest.mark.parametrize("code,text", [(errno.ENOSPC, "no space left"),
                                       (errno.EACCES, "permission denied"),
                                       (errno.EROFS, "read-only")])
def test_injected_errors_in_every_write_keep_the_folder_resumable(tmp_path, monkeypatch,
                                                                   code, text):
    real = datafile.os.replace

    def failing(*a, **kw):
        raise OSError(code, "injected")

    ops = {
        "series.h5": lambda w: (w.append_records([_row(3)]), w.sync()),
        "snapshots/snap_00001.h5": lambda w: w.add_snapshot(_snap(5, 1), step=3, t=0.3,
                                                            gamma=0.0, reason="x", record=2),
        "events.json": lambda w: w.add_event({"kind": "reversal", "record": 1}),
        "status.json": lambda w: w.set_status("running", "checkpoint"),
        "checkpoint.vfdata": lambda w: w.write_checkpoint({"engine": {"k": 4}}),
        "preparation.json": lambda w: w.write_preparation({"e_max": 0.3}),
    }
    for k, (name, op) in enumerate(ops.items()):
        w = _writer(tmp_path / f"run{k}")
        before = {p.name: p.read_bytes() for p in w.path.iterdir() if p.is_file()}
        monkeypatch.setattr(datafile.os, "replace", failing)
        with pytest.raises(WriteError) as e:
            op(w)
        monkeypatch.setattr(datafile.os, "replace", real)
        _one_line(e.value, str(w.path / name), "cannot write", text)
        # what is on disk is the old, consistent folder, and no temporary file is left
        run = load_run(w.path)
        assert len(run.series) == 3 and len(run.snapshots) == 1
        for p in w.path.iterdir():
            if p.is_file() and p.name != "writer.lock":
                assert p.read_bytes() == before.get(p.name), p.name
        assert not list(w.path.rglob(".*.tmp"))
        # and it resumes from its checkpoint
        w.close()
        with RunWriter.reopen(w.path) as w2:
            ck = w2.read_checkpoint()
            assert ck["engine"] == {"k": 3} and len(ck["series"]) == 3
            w2.restore(ck)
            w2.append_records([_row(3)])
        assert len(load_run(w.path).series) == 4


def test_failed_temporary_file_is_one_line(tmp_path, monkeypatch):
    w = _writer(tmp_path / "run")

    def refuse(*a, **kw):
        raise OSError(errno.ENOSPC, "injected")

    monkeypatch.setattr(datafile.tempfile, "mkstemp", refuse)
    with pytest.raises(WriteError, match="checkpoint.vfdata: cannot write: no space left"):
        w.write_checkpoint({"engine": {"k": 9}})
    monkeypatch.undo()
    w.close()
    assert RunWriter.reopen(w.path).read_checkpoint()["engine"] == {"k": 3}


def test_full_disk_never_crashes_the_snapshot_write(mount):
    """Even with the free-space check switched off, HDF5 on a full disk is one WriteError (the
    file is built in memory): no SIGSEGV, the old file intact. In a child process, because
    the failure before the fix was a crash."""
    where = mount("1m")
    code = textwrap.dedent(f"""
        import numpy as np
        from voidfabric import Snapshot
        from voidfabric.errors import WriteError
        from voidfabric.io import datafile, hdf5
        rng = np.random.default_rng(0)
        old = Snapshot(np.eye(2), rng.uniform(0, 1, (5, 2)), np.full(5, 1e-3))
        hdf5.write_snapshot_h5({str(where)!r} + "/s.h5", old)
        open({str(where)!r} + "/filler", "wb").write(b"0" * (1024 * 1024 - 150_000))
        datafile.check_free_space = lambda *a, **k: None
        n = 20000
        big = Snapshot(np.eye(2), rng.uniform(0, 1, (n, 2)), np.full(n, 1e-3),
                       velocities=rng.normal(size=(n, 2)))
        try:
            hdf5.write_snapshot_h5({str(where)!r} + "/s.h5", big)
        except WriteError as exc:
            print("WriteError", exc)
        import gc; gc.collect()
        print("n", hdf5.read_snapshot_h5({str(where)!r} + "/s.h5").n)
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])
    assert "no space left on the device" in r.stdout and "n 5" in r.stdout, r.stdout


def test_full_disk_run_folder_refuses_and_resumes(mount):
    where = mount("1m")
    w = _writer(where / "run")
    filler = where / "filler"
    free = datafile.shutil.disk_usage(where).free
    filler.write_bytes(b"0" * (free - 200_000))
    with pytest.raises(WriteError, match="not enough free space") as e:
        w.add_snapshot(_snap(20000), step=2, t=0.2, gamma=0.0, reason="x", record=2)
    _one_line(e.value, "snap_00001.h5")
    with pytest.raises(WriteError):
        w.write_checkpoint({"engine": {"k": 5, "big": np.zeros(40_000)}})
    w.close()
    assert len(load_run(where / "run").series) == 3
    filler.unlink()
    with RunWriter.reopen(where / "run") as w2:
        ck = w2.read_checkpoint()
        assert ck["engine"] == {"k": 3}
        w2.restore(ck)
        w2.add_snapshot(_snap(20000), step=2, t=0.2, gamma=0.0, reason="x", record=2)
    assert len(load_run(where / "run").snapshots) == 2


def test_read_only_and_denied_out_are_one_line_exit_2(mount, tmp_path, monkeypatch, capsys,
                                                        tiny_toml):
    from voidfabric.cli import main

    ro = mount("1m", ro=True)
    for args in (["run", "--config", str(tiny_toml), "--out", str(ro / "run"),
                  "--no-progress"],):
        assert main(args) == 2
        err = _errors(capsys)
        assert len(err) == 1 and str(ro / "run") in err[0] and "read-only" in err[0], err
    run = write_synthetic_run(tmp_path / "synth", seed=1, snapshots_every=150,
                              snapshot_side=5)
    for args in (["report", str(run), "--out", str(ro / "rep"), "--no-pdf", "--dpi", "30",
                  "--no-snapshots", "--figures", "stress_strain"],
                 ["export-vtk", str(run), "--out", str(ro / "vtk")]):
        assert main(args) == 2, args
        err = _errors(capsys)
        assert len(err) == 1 and str(ro) in err[0] and "read-only" in err[0].lower(), (args, err)
    # permission denied (root passes permission bits, so the refusal is injected)
    import pathlib

    real_mkdir = pathlib.Path.mkdir

    def denied(self, *a, **kw):
        if "denied" in self.name:
            raise PermissionError(errno.EACCES, "Permission denied", str(self))
        return real_mkdir(self, *a, **kw)

    monkeypatch.setattr(pathlib.Path, "mkdir", denied)
    out = tmp_path / f"denied-{uuid.uuid4().hex[:6]}"
    assert main(["run", "--config", str(tiny_toml), "--out", str(out), "--no-progress"]) == 2
    err = _errors(capsys)
    assert len(err) == 1 and str(out) in err[0] and "permission denied" in err[0], err
