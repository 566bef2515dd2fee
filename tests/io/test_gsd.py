"""HOOMD-blue GSD files (fixture written with gsd.hoomd: tests/io/fixtures/make_gsd.py), against
the float32 arrays written; the optional package's absence is one line."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from voidfabric import Snapshot
from voidfabric.cli import main
from voidfabric.errors import DataError
from voidfabric.fabric import describe
from voidfabric.io import detect_format, iter_snapshots, read_snapshot
from voidfabric.io.lammps import PrecisionWarning

FIX = Path(__file__).parent / "fixtures"
GSD = FIX / "hoomd_sheared.gsd"
TRUTH = np.load(FIX / "gsd_truth.npz")


def _reference(k: int) -> Snapshot:
    lx, ly, _lz, xy, _xz, _yz = TRUTH["box"].astype(np.float32).astype(float)  # GSD: float32
    h = np.array([[lx, xy * ly], [0.0, ly]])
    pos = TRUTH[f"position_{k}"].astype(float)[:, :2]
    return Snapshot(h, pos, TRUTH[f"diameter_{k}"].astype(float) / 2)


def test_gsd_frames_equal_the_arrays_written():
    pytest.importorskip("gsd")
    assert detect_format(GSD) == "gsd"
    with pytest.warns(PrecisionWarning, match="float32.*about 1e-6"):
        frames = list(iter_snapshots(GSD))
    assert len(frames) == 3
    for k, s in enumerate(frames):
        ref = _reference(k)
        assert s.metadata["frame"] == k and s.metadata["timestep"] == 1000 * k
        assert s.metadata["types"] == ["A", "B"] and s.metadata["typeid"][:3] == [0, 1, 0]
        np.testing.assert_array_equal(s.cell, ref.cell)
        np.testing.assert_array_equal(s.radii, ref.radii)
        s_ref = np.linalg.solve(ref.cell, TRUTH[f"position_{k}"][:, :2].astype(float).T).T
        s_got = np.linalg.solve(s.cell, s.positions.T).T
        diff = (s_got - s_ref + 0.5) % 1.0 - 0.5
        assert np.abs(diff).max() < 1e-15
        np.testing.assert_array_equal(s.velocities, TRUTH[f"velocity_{k}"][:, :2])
        d, d_ref = describe(s), describe(ref)
        assert abs(d.E_d - d_ref.E_d) < 1e-13
    with pytest.warns(PrecisionWarning):
        last = read_snapshot(GSD, frame=-1)
    assert last.metadata["frame"] == 2


def test_gsd_on_the_command_line(tmp_path, capsys):
    pytest.importorskip("gsd")
    assert main(["describe", str(GSD), "--frame", "1"]) == 0
    out = capsys.readouterr()
    assert "N = 150" in out.out and "float32" in out.err
    series = tmp_path / "s.csv"
    assert main(["trajectory", str(GSD), "--out", str(series)]) == 0
    assert len(series.read_text().splitlines()) == 4
    assert main(["describe", str(GSD), "--frame", "3"]) == 2
    assert "out of range" in capsys.readouterr().err


def test_without_the_gsd_package_one_line(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "gsd", None)
    monkeypatch.setitem(sys.modules, "gsd.hoomd", None)
    with pytest.raises(DataError, match="needs the 'gsd' package: pip install gsd"):
        read_snapshot(GSD)
    assert main(["describe", str(GSD)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install gsd" in err[0]


def test_float32_positions_and_freud_boxes_are_warned():
    from voidfabric.errors import PrecisionWarning as P

    assert P is PrecisionWarning  # one warning class for every precision note
    rng = np.random.default_rng(0)
    pos = rng.uniform(0, 1, (30, 2))
    r = np.full(30, 0.04)
    with pytest.warns(PrecisionWarning, match="positions are float32.*about 1e-6"):
        d32 = describe(pos.astype(np.float32), r, np.eye(2))
    d64 = describe(pos.astype(np.float32).astype(float), r, np.eye(2))
    np.testing.assert_array_equal(d32.e_d, d64.e_d)  # the same numbers, only said
    with warnings.catch_warnings():
        warnings.simplefilter("error", PrecisionWarning)
        describe(pos, r, np.eye(2))  # float64: no warning
