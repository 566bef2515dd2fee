"""write_snapshot -> read_snapshot gives equal snapshots, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from voidfabric import DataError, Snapshot, read_snapshot, write_snapshot

FIELDS = ("cell", "positions", "radii", "velocities", "angular_velocities", "contacts",
          "contact_shifts", "contact_forces")


def _full_snapshot(seed: int = 3, n: int = 12) -> Snapshot:
    rng = np.random.default_rng(seed)
    cell = np.array([[2e-3, 7e-4], [0.0, 1.5e-3]])
    m = 5
    return Snapshot(
        cell, rng.uniform(0, 1, (n, 2)) @ cell.T, rng.uniform(5e-5, 1.5e-4, n),
        velocities=rng.normal(0, 1e-2, (n, 2)), angular_velocities=rng.normal(0, 1, n),
        contacts=rng.integers(0, n, (m, 2)), contact_shifts=rng.integers(-1, 2, (m, 2)),
        contact_forces=rng.normal(0, 1, (m, 2)), thickness=1e-3,
        metadata={"gamma": 0.125, "label": "after cycle 3", "cycle": 3},
    )


def _assert_same(a: Snapshot, b: Snapshot, fields=FIELDS) -> None:
    for name in fields:
        x, y = getattr(a, name), getattr(b, name)
        if x is None:
            assert y is None, name
        else:
            assert y is not None, name
            np.testing.assert_array_equal(x, y, err_msg=name)
            assert np.asarray(x).dtype.kind == np.asarray(y).dtype.kind, name
    assert a.thickness == b.thickness


@pytest.mark.parametrize("name", ["s.json", "s.npz", "s.h5", "s.hdf5"])
def test_roundtrip_full(tmp_path, name):
    snap = _full_snapshot()
    write_snapshot(snap, tmp_path / name)
    back = read_snapshot(tmp_path / name)
    _assert_same(snap, back)
    assert back.metadata == snap.metadata
    assert back.source == str(tmp_path / name)


@pytest.mark.parametrize("name", ["s.txt", "s.dat", "s.csv"])
def test_roundtrip_text(tmp_path, name):
    snap = _full_snapshot()
    with pytest.warns(UserWarning, match="contacts dropped"):
        write_snapshot(snap, tmp_path / name)
    back = read_snapshot(tmp_path / name)
    _assert_same(snap, back, ("cell", "positions", "radii", "velocities",
                              "angular_velocities"))
    assert back.contacts is None
    assert back.metadata == snap.metadata


def test_csv_uses_commas(tmp_path):
    snap = Snapshot(np.eye(2), [[0.5, 0.5]], [0.1])
    write_snapshot(snap, tmp_path / "s.csv")
    assert (tmp_path / "s.csv").read_text().splitlines()[-1] == "0.5,0.5,0.1"


def test_explicit_format_and_write_errors(tmp_path):
    snap = _full_snapshot()
    write_snapshot(snap, tmp_path / "noext", format="npz")
    _assert_same(snap, read_snapshot(tmp_path / "noext", format="npz"))
    assert read_snapshot(tmp_path / "noext").n == snap.n  # sniffed as a zip archive
    with pytest.raises(DataError, match="read-only"):
        write_snapshot(snap, tmp_path / "s.dump", format="lammps")
    with pytest.raises(DataError, match="cannot tell the format to write"):
        write_snapshot(snap, tmp_path / "s.xyz")
    with pytest.raises(DataError, match="cannot write"):
        write_snapshot(snap, tmp_path / "no" / "such" / "dir.json")


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    n=st.integers(1, 20),
    tilt=st.floats(-3.0, 3.0),
    scale=st.floats(1e-6, 1e3),
    seed=st.integers(0, 2**32 - 1),
    fmt=st.sampled_from(["json", "npz", "txt", "h5"]),
)
def test_roundtrip_property(tmp_path, n, tilt, scale, seed, fmt):
    rng = np.random.default_rng(seed)
    cell = scale * np.array([[1.0, tilt], [0.0, rng.uniform(0.2, 3.0)]])
    pos = rng.uniform(-2, 3, (n, 2)) * scale  # outside the cell too: wrapped on construction
    snap = Snapshot(cell, pos, rng.uniform(0.01, 0.1, n) * scale)
    path = tmp_path / f"p.{fmt}"
    write_snapshot(snap, path)
    _assert_same(snap, read_snapshot(path), ("cell", "positions", "radii"))


def test_hdf5_sniffed_without_extension_and_cell_override(tmp_path):
    snap = _full_snapshot()
    write_snapshot(snap, tmp_path / "s.h5")
    (tmp_path / "s.h5").rename(tmp_path / "snapshot.bin")
    back = read_snapshot(tmp_path / "snapshot.bin")
    _assert_same(snap, back)
    big = np.array([[4e-3, 0.0], [0.0, 4e-3]])
    moved = read_snapshot(tmp_path / "snapshot.bin", format="hdf5", cell=big)
    np.testing.assert_array_equal(moved.cell, big)
    np.testing.assert_array_equal(moved.radii, snap.radii)


def test_run_store_snapshot_reads_as_hdf5(tmp_path):
    from voidfabric.store import write_snapshot_h5

    snap = _full_snapshot()
    write_snapshot_h5(tmp_path / "snap_00000.h5", snap, {"step": 7})
    _assert_same(snap, read_snapshot(tmp_path / "snap_00000.h5"))


def test_truncated_hdf5_is_one_line_error(tmp_path):
    snap = _full_snapshot()
    write_snapshot(snap, tmp_path / "s.h5")
    data = (tmp_path / "s.h5").read_bytes()
    (tmp_path / "cut.h5").write_bytes(data[: len(data) // 3])
    with pytest.raises(DataError, match=r"cut\.h5: corrupt or truncated") as info:
        read_snapshot(tmp_path / "cut.h5")
    assert "\n" not in str(info.value)
    assert str(info.value).count("cut.h5") == 1
