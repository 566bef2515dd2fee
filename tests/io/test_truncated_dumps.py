"""A dump cut mid-frame (still being written, or killed), plain and gzip (written by LAMMPS and
cut by tests/io/fixtures/make_lammps_data.py): every complete frame is read, the cut end is
one warning, and `voidfabric trajectory` writes the complete frames."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from voidfabric import Snapshot
from voidfabric.cli import main
from voidfabric.fabric import describe
from voidfabric.io import iter_snapshots, read_snapshot
from voidfabric.io.lammps import TruncationWarning

FIX = Path(__file__).parent / "fixtures"
COMPLETE = 9  # frames before the cut


def _independent_frames() -> list[Snapshot]:
    """The complete frames of the plain file, parsed here with str.split (orthogonal box)."""
    lines = (FIX / "lammps_cut.lammpstrj").read_text().splitlines()
    out, k = [], 0
    while len(out) < COMPLETE:
        assert lines[k] == "ITEM: TIMESTEP"
        n = int(lines[k + 3])
        (xlo_b, xhi_b, xy), (ylo, yhi, _xz) = (
            [*map(float, lines[k + 5 + a].split()), 0.0][:3] for a in range(2))
        xlo, xhi = xlo_b - min(0.0, xy), xhi_b - max(0.0, xy)  # the bounding box, 2D tilt
        cols = lines[k + 8].split()[2:]
        rows = np.array([list(map(float, ln.split())) for ln in lines[k + 9:k + 9 + n]])
        x, y, r = (rows[:, cols.index(c)] for c in ("x", "y", "radius"))
        h = np.array([[xhi - xlo, xy], [0.0, yhi - ylo]])
        out.append(Snapshot(h, np.column_stack([x - xlo, y - ylo]), r))
        k += 9 + n
    return out


@pytest.mark.parametrize("name", ["lammps_cut.lammpstrj", "lammps_cut.lammpstrj.gz"])
def test_every_complete_frame_is_read_and_the_cut_is_one_warning(name):
    ref = _independent_frames()
    with pytest.warns(TruncationWarning, match=r"truncated: frame 9 is incomplete") as rec:
        frames = list(iter_snapshots(FIX / name))
    assert len([w for w in rec if w.category is TruncationWarning]) == 1
    assert len(frames) == COMPLETE
    for snap, want in zip(frames, ref, strict=True):
        np.testing.assert_array_equal(snap.radii, want.radii)
        assert abs(describe(snap).E_d - describe(want).E_d) < 1e-13
    with pytest.warns(TruncationWarning):
        last = read_snapshot(FIX / name, frame=-1)
    assert last.metadata["frame"] == COMPLETE - 1


@pytest.mark.parametrize("name", ["lammps_cut.lammpstrj", "lammps_cut.lammpstrj.gz"])
@pytest.mark.parametrize("idle_cpus", [1, 2])
def test_all_frames_writes_the_complete_frames(name, idle_cpus, tmp_path, capsys,
                                               monkeypatch):
    """With idle CPUs the automatic worker count looks at the file first and, finding it
    short, reads it in this process: still one warning."""
    import voidfabric.io.trajectory as trajectory

    monkeypatch.setattr(trajectory, "auto_workers", lambda: idle_cpus)
    out = tmp_path / "series.csv"
    assert main(["trajectory", str(FIX / name), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "truncated" in err and len(err.strip().splitlines()) == 1
    series = pd.read_csv(out)
    assert len(series) == COMPLETE
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TruncationWarning)
        for k in (0, 4, COMPLETE - 1):
            d = describe(read_snapshot(FIX / name, frame=k))
            assert series["E_d"][k] == d.E_d  # row k is --frame k, bit for bit


def test_a_cut_gzip_at_a_frame_boundary_still_warns(tmp_path):
    import gzip

    text = (FIX / "lammps_cut.lammpstrj").read_bytes()
    starts = [k for k in range(len(text)) if text.startswith(b"ITEM: TIMESTEP", k)]
    whole = gzip.compress(text[:starts[3]], mtime=0)
    p = tmp_path / "d.lammpstrj.gz"
    p.write_bytes(whole[:-8])  # the trailer (CRC, size) missing
    with pytest.warns(TruncationWarning, match="compressed stream ends"):
        assert len(list(iter_snapshots(p))) == 3
