"""The run store: layout, appendable series, snapshots, checkpoints, restore, damage errors."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pandas as pd
import pytest

from voidfabric import Snapshot
from voidfabric.errors import RunStoreError
from voidfabric.protocols.writers import SERIES_COLUMNS, SERIES_SCHEMA
from voidfabric.store import RunWriter, load_run, read_snapshot_h5, series_digest, write_snapshot_h5


def _snap(n: int = 6, seed: int = 0) -> Snapshot:
    rng = np.random.default_rng(seed)
    cell = np.array([[1e-2, 2e-3], [0.0, 1e-2]])
    return Snapshot(cell, rng.uniform(0, 1e-2, (n, 2)), rng.uniform(4e-4, 6e-4, n),
                    velocities=rng.normal(size=(n, 2)), angular_velocities=rng.normal(size=n),
                    contacts=np.array([[0, 1], [2, 3]]), contact_shifts=np.array([[0, 0],
                                                                                  [1, -1]]),
                    contact_forces=np.array([[1.0, 2.0], [-3.0, 0.5]]), thickness=6e-4,
                    metadata={"step": 3})


def _row(k: int) -> dict:
    return {"t": 0.1 * k, "step": 10 * k, "phase": "shear", "gamma": 1e-3 * k, "tau": 5.0 * k,
            "sigma_xx": 1e5, "sigma_yy": 9e4, "p": 9.5e4, "Z": 4.0, "Z_no_rattlers": 4.1,
            "E_d": 0.3, "A_d": 0.01, "cycle": 1, "post_cycle": -1, "half_cycle": 0,
            "direction": 1, "liquefied": 0, "reason": "spacing"}


def _make(tmp_path, n_rows=5):
    w = RunWriter.create(tmp_path / "run", {"name": "x", "test": {"csr": 0.2}}, SERIES_SCHEMA)
    w.append_records([_row(k) for k in range(n_rows)])
    w.add_snapshot(_snap(), step=20, t=0.2, gamma=2e-3, reason="reversal", record=2)
    w.add_event({"kind": "reversal", "step": 20, "record": 2})
    w.set_status("finished", "post_cycles")
    return w


def _reopen(w: RunWriter) -> RunWriter:
    w.close()
    return RunWriter.reopen(w.path)


def test_layout_and_load(tmp_path):
    w = _make(tmp_path)
    names = {p.name for p in w.path.iterdir()}
    assert {"config.json", "series.h5", "snapshots.h5", "events.json", "status.json",
            "snapshots"} <= names
    cfg = json.loads((w.path / "config.json").read_text())
    assert {"voidfabric", "numpy", "numba"} <= set(cfg["versions"])
    run = load_run(w.path)
    assert isinstance(run.series, pd.DataFrame) and len(run.series) == 5
    for col in ("t", "step", "phase", "gamma", "tau", "sigma_xx", "sigma_yy", "p", "Z",
                "Z_no_rattlers", "E_d", "A_d", "Theta_d", "void_ratio", "inertial_number",
                "unbalanced_force", "cycle", "post_cycle", "half_cycle", "direction",
                "liquefied"):
        assert col in run.series.columns, col
    assert run.series["phase"].iloc[0] == "shear"
    assert run.series["liquefied"].dtype == bool
    assert np.isnan(run.series["Theta_d"].iloc[0])  # missing float -> NaN
    assert run.status["state"] == "finished" and run.status["reason"] == "post_cycles"
    assert run.events == [{"kind": "reversal", "step": 20, "record": 2}]
    ref = run.snapshots[0]
    assert (ref.label, ref.step, ref.reason, ref.record) == ("snap_00000", 20, "reversal", 2)
    s = ref.load()
    orig = _snap()
    for name in ("cell", "positions", "radii", "velocities", "contacts", "contact_shifts",
                 "contact_forces"):
        np.testing.assert_array_equal(getattr(s, name), getattr(orig, name))
    assert s.thickness == orig.thickness
    assert s.metadata == {"step": 3, "time": 0.2}  # time: the t of the record


def test_series_readable_by_h5py_and_pandas(tmp_path):
    w = _make(tmp_path)
    with h5py.File(w.path / "series.h5", "r") as f:
        df = pd.DataFrame(f["series"][()])
    assert len(df) == 5 and df["tau"].iloc[3] == 15.0
    with h5py.File(w.path / "snapshots.h5", "r") as f:
        assert "positions" in f["snapshots/snap_00000"]  # external link resolves


def test_series_reads_with_pandas_read_hdf(tmp_path):
    """``pandas.read_hdf(series.h5, "series")`` works out of the box (PyTables is a dependency)
    and gives the same table as :func:`load_run`, row for row, column for column."""
    w = _make(tmp_path, n_rows=7)
    w.close()
    df = pd.read_hdf(w.path / "series.h5", "series")
    run = load_run(w.path)
    assert list(df.columns) == list(run.series.columns)
    assert len(df) == 7
    for name in ("t", "step", "gamma", "tau", "sigma_xx", "cycle", "liquefied"):
        np.testing.assert_array_equal(df[name].to_numpy(), run.series[name].to_numpy())
    assert list(df["phase"]) == list(run.series["phase"]) == ["shear"] * 7


def test_create_refuses_to_overwrite(tmp_path):
    _make(tmp_path)
    with pytest.raises(RunStoreError, match="not empty"):
        RunWriter.create(tmp_path / "run", {}, SERIES_COLUMNS)


def test_checkpoint_restore_truncates(tmp_path):
    w = _make(tmp_path, n_rows=3)
    w.write_checkpoint({"engine": {"x": np.arange(3)}, "shear": {"k": 1}})
    w.append_records([_row(k) for k in range(3, 7)])
    w.add_snapshot(_snap(seed=1), step=60, t=0.6, gamma=6e-3, reason="reversal", record=5)
    w.add_event({"kind": "reversal", "step": 60, "record": 5})
    assert len(load_run(w.path).series) == 7
    w2 = _reopen(w)
    ck = w2.read_checkpoint()
    np.testing.assert_array_equal(ck["engine"]["x"], np.arange(3))
    w2.restore(ck)
    run = load_run(w.path)
    assert len(run.series) == 3 and len(run.snapshots) == 1 and len(run.events) == 1
    assert not (w.path / "snapshots" / "snap_00001.h5").exists()


def test_restore_rebuilds_a_damaged_series(tmp_path):
    w = _make(tmp_path, n_rows=4)
    w.write_checkpoint({"engine": None, "shear": None})
    (w.path / "series.h5").write_bytes(b"garbage")
    with pytest.raises(RunStoreError, match="series.h5"):
        load_run(w.path)
    w2 = _reopen(w)
    w2.restore(w2.read_checkpoint())
    assert len(load_run(w.path).series) == 4


# ---- damaged folders: a clear error naming the file ------------------------------------
def test_missing_folder(tmp_path):
    with pytest.raises(RunStoreError, match="no such run folder"):
        load_run(tmp_path / "nothing")


@pytest.mark.parametrize("name", ["config.json", "status.json", "events.json", "series.h5",
                                  "snapshots.h5"])
def test_missing_file(tmp_path, name):
    w = _make(tmp_path)
    (w.path / name).unlink()
    with pytest.raises(RunStoreError, match=name.replace(".", r"\.")):
        load_run(w.path)


@pytest.mark.parametrize("name", ["config.json", "status.json", "events.json", "series.h5",
                                  "snapshots.h5"])
def test_truncated_file(tmp_path, name):
    w = _make(tmp_path)
    p = w.path / name
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(RunStoreError, match=name.replace(".", r"\.")) as info:
        load_run(w.path)
    assert "\n" not in str(info.value)


def test_truncated_snapshot_file(tmp_path):
    w = _make(tmp_path)
    p = w.path / "snapshots" / "snap_00000.h5"
    data = p.read_bytes()
    p.write_bytes(data[:100])
    with pytest.raises(RunStoreError, match="snap_00000.h5"):
        load_run(w.path)


def test_missing_snapshot_file(tmp_path):
    w = _make(tmp_path)
    (w.path / "snapshots" / "snap_00000.h5").unlink()
    with pytest.raises(RunStoreError, match="snap_00000.h5"):
        load_run(w.path)


def test_series_shorter_than_events(tmp_path):
    w = _make(tmp_path, n_rows=5)
    with h5py.File(w.path / "series.h5", "a") as f:
        head = f["series"][:2]
        del f["series"]
        f["series"] = head
        f["series"].attrs["sha256"] = series_digest(head)  # a consistent, shorter file
    with pytest.raises(RunStoreError, match="series.h5.*truncated"):
        load_run(w.path)


def test_bad_status(tmp_path):
    w = _make(tmp_path)
    (w.path / "status.json").write_text('{"state": "exploded"}')
    with pytest.raises(RunStoreError, match="status.json"):
        load_run(w.path)


def test_corrupt_checkpoint(tmp_path):
    w = _make(tmp_path)
    w.write_checkpoint({"engine": None})
    p = w.path / "checkpoint.vfdata"
    p.write_bytes(p.read_bytes()[:50])
    with pytest.raises(RunStoreError, match="checkpoint.vfdata"):
        _reopen(w).read_checkpoint()


def test_snapshot_file_roundtrip(tmp_path):
    s = _snap(20, seed=4)
    write_snapshot_h5(tmp_path / "s.h5", s)
    back = read_snapshot_h5(tmp_path / "s.h5")
    np.testing.assert_array_equal(back.positions, s.positions)
    assert not list(tmp_path.glob(".*.tmp"))


# ---- checkpoints are data ------------------------------------------------------
def test_checkpoint_is_data_and_exact(tmp_path):
    from voidfabric.dem import Material, Simulation

    w = _make(tmp_path, n_rows=3)
    g = (np.arange(3) + 0.5) * (1e-2 / 3)
    pos = np.array([[x, y] for x in g for y in g])
    rng = np.random.default_rng(1)
    snap = Snapshot(np.eye(2) * 1e-2, pos, rng.uniform(1.5e-3, 1.7e-3, 9),
                    velocities=rng.normal(0, 0.1, (9, 2)))
    sim = Simulation(snap, Material(young=1e8, poisson=0.3, density=2650.0, friction=0.5))
    sim.run(20)
    state = sim.get_state()
    w.write_checkpoint({"engine": state, "shear": {"cycle": 2, "gamma": 1e-3 / 3,
                                                   "extra": {"notes": ["a"]}}})
    series = w.read_series_array()
    w = _reopen(w)
    ck = w.read_checkpoint()
    assert ck["shear"] == {"cycle": 2, "gamma": 1e-3 / 3, "extra": {"notes": ["a"]}}
    assert set(ck["engine"]) == set(state)
    for k, v in state.items():
        if isinstance(v, np.ndarray):
            assert ck["engine"][k].dtype == v.dtype and ck["engine"][k].tobytes() == v.tobytes()
        else:
            assert ck["engine"][k] == v, k
    a, b = Simulation.from_state(state), Simulation.from_state(ck["engine"])
    a.run(30)
    b.run(30)
    sa, sb = a.get_state(), b.get_state()
    assert all(sa[k].tobytes() == sb[k].tobytes() for k in sa if isinstance(sa[k], np.ndarray))
    assert ck["series"].tobytes() == series.tobytes()
    with pytest.raises(TypeError, match="not plain data"):
        w.write_checkpoint({"engine": object()})
    with pytest.raises(ValueError, match="store's own key"):
        w.write_checkpoint({"series": []})


def test_a_planted_pickle_checkpoint_is_never_opened(tmp_path):
    """Only the data-file checkpoint is read: a pickle beside it (whose unpickling would
    create MARKER) is not a checkpoint and is never opened."""
    import pickle

    marker = tmp_path / "MARKER"

    class Planted:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    w = _make(tmp_path)
    (w.path / "checkpoint.pkl").write_bytes(pickle.dumps(Planted()))
    assert _reopen(w).read_checkpoint() is None
    assert not marker.exists()


def test_interleaved_records_are_refused(tmp_path):
    """Two writers appending to one folder (possible before the lock) leave steps that go
    back; load_run names the first such row instead of accepting the damage."""
    w = _make(tmp_path, n_rows=5)
    with h5py.File(w.path / "series.h5", "a") as f:
        rows = f["series"][()]
        del f["series"]
        f["series"] = both = np.concatenate([rows, rows[2:4]])
        f["series"].attrs["sha256"] = series_digest(both)
    with pytest.raises(RunStoreError, match="out of order: row 5 "):
        load_run(w.path)


def test_second_writer_is_refused_with_the_holder(tmp_path):
    from voidfabric.errors import RunLockedError
    from voidfabric.store import lock_holder

    w = _make(tmp_path)
    note = lock_holder(w.path)
    assert note["pid"] == __import__("os").getpid() and note["host"]
    for attempt in (lambda: RunWriter.reopen(w.path),
                    lambda: RunWriter.create(w.path, {}, SERIES_COLUMNS)):
        with pytest.raises(RunLockedError, match=r"PID \d+ on .+ since \d{4}-") as e:
            attempt()
        assert "\n" not in str(e.value)
    assert load_run(w.path).live
    w.close()
    assert lock_holder(w.path) is None and not load_run(w.path).live
    with RunWriter.reopen(w.path) as w2:  # the lock is free again
        assert lock_holder(w.path)["pid"] == note["pid"]
        assert not w2.closed
    assert w2.closed
    with pytest.raises(RunStoreError, match="writer was closed"):
        w2.add_event({"kind": "x"})


def test_dead_writer_lock_is_taken_over_and_running_reads_interrupted(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    from voidfabric.store import lock_holder

    path = tmp_path / "run"
    code = ("import sys, time; from voidfabric.store import RunWriter; "
            "from voidfabric.protocols.writers import SERIES_COLUMNS as C; "
            "w = RunWriter.create(sys.argv[1], {}, C); print('ready', flush=True); time.sleep(600)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(path)], stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        assert lock_holder(path)["pid"] == proc.pid
        run = load_run(path)
        assert run.live and run.status["state"] == "running"
        with pytest.raises(Exception, match=f"PID {proc.pid}"):
            RunWriter.reopen(path)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    time.sleep(0.05)
    run = load_run(path)  # status.json still says running; nobody holds the lock
    assert not run.live and run.status["state"] == "interrupted" and run.status["stale"]
    assert f"PID {proc.pid}" in run.status["reason"]
    with RunWriter.reopen(path) as w:
        assert lock_holder(path)["pid"] != proc.pid
        w.set_status("stopped", "test")
    assert load_run(path).status["state"] == "stopped"


def test_units(tmp_path):
    w = _make(tmp_path)
    run = load_run(w.path)
    units = run.series.attrs["units"]
    assert units["tau"] == "Pa" and units["t"] == "s" and units["Theta_d"] == "rad"
    assert units["gamma"] == "-" and units["H_xy"] == "m" and set(units) == set(run.series)
    with h5py.File(run.snapshots[0].path, "r") as f:
        assert f["positions"].attrs["units"] == "m" and f["velocities"].attrs["units"] == "m/s"
        assert f["contact_forces"].attrs["units"] == "N"
        assert f.attrs["t"] == 0.2 and "time" not in json.loads(f.attrs["metadata"])
        assert [k for k in f.attrs if k in ("t", "time")] == ["t"]  # one time attribute
