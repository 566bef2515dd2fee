"""Per-frame analyses: FrameAnalysis hooks and FabricSeries against describing each frame."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pytest

from voidfabric import DataError, Snapshot
from voidfabric.analysis.frames import FabricSeries, FrameAnalysis, coordination_number
from voidfabric.fabric import describe


def _packing(seed: int, shear: float = 0.0, contacts: int | None = None) -> Snapshot:
    """A jittered 6 x 6 lattice of disks (no overlaps) in a sheared cell (m)."""
    rng = np.random.default_rng(seed)
    a = 1e-3
    cell = np.array([[6 * a, shear * 6 * a], [0.0, 6 * a]])
    grid = (np.stack(np.meshgrid(np.arange(6), np.arange(6)), -1).reshape(-1, 2) + 0.5) / 6
    pos = (grid + rng.uniform(-0.05, 0.05, grid.shape) / 6) @ cell.T  # jitter 0.05 a
    radii = rng.uniform(0.25 * a, 0.4 * a, len(pos))
    pairs = None if contacts is None else np.c_[np.arange(contacts), np.arange(contacts) + 1]
    return Snapshot(cell, pos, radii, contacts=pairs, metadata={"step": 100 * seed})


@dataclass
class Ref:
    """A snapshot reference like the run store's: metadata and ``load()``."""

    label: str
    step: int
    gamma: float
    snapshot: Snapshot | None

    def load(self) -> Snapshot:
        if self.snapshot is None:
            raise DataError(f"{self.label}.h5: truncated")
        return self.snapshot


FRAMES = [_packing(k, shear=0.1 * k, contacts=3 * k) for k in range(5)]


def test_fabric_series_equals_describing_each_frame():
    fs = FabricSeries(FRAMES, keep_descriptions=True).run()
    series = fs.results.series
    assert list(series["frame"]) == list(range(5)) and fs.results.frames.tolist() == [0, 1, 2, 3, 4]
    for k, snap in enumerate(FRAMES):
        d = describe(snap.positions, snap.radii, snap.cell)
        row = series.iloc[k]
        for key in ("E_d", "A_d", "abs_A_d", "e_L_mean", "void_ratio"):
            assert row[key] == pytest.approx(getattr(d, key), rel=1e-12), key
        assert row["Theta_d"] == pytest.approx(d.Theta_d, abs=1e-12)
        assert row["Z"] == pytest.approx(2 * 3 * k / 36)
        assert row["step"] == 100 * k
        np.testing.assert_array_equal(fs.results.descriptions[k].e_d, d.e_d)


def test_frame_selection_and_references():
    refs = [Ref(f"snap_{k}", 10 * k, 0.01 * k, s) for k, s in enumerate(FRAMES)]
    fs = FabricSeries(refs).run(start=1, step=2)
    assert fs.results.series["frame"].tolist() == [1, 3]
    assert fs.results.series["label"].tolist() == ["snap_1", "snap_3"]
    assert fs.results.series["gamma"].tolist() == [0.01, 0.03]
    direct = describe(FRAMES[3])
    assert fs.results.series["E_d"].iloc[1] == pytest.approx(direct.E_d, rel=1e-12)
    assert fs.results["series"] is fs.results.series


def test_a_run_stands_for_its_snapshots():
    @dataclass
    class Run:
        snapshots: list

    fs = FabricSeries(Run([Ref("a", 0, 0.0, FRAMES[0]), Ref("b", 1, 0.0, FRAMES[4])])).run()
    assert fs.n_frames == 2 and fs.results.series["label"].tolist() == ["a", "b"]


def test_unreadable_frames_raise_or_are_skipped():
    refs = [Ref("good", 0, 0.0, FRAMES[0]), Ref("broken", 1, 0.0, None),
            Ref("good2", 2, 0.0, FRAMES[1])]
    with pytest.raises(DataError, match="truncated"):
        FabricSeries(refs).run()
    fs = FabricSeries(refs, skip_unreadable=True).run()
    assert fs.results.frames.tolist() == [0, 2]
    assert fs.results.skipped == [(1, "broken: broken.h5: truncated")]


def test_no_frames_gives_an_empty_series():
    fs = FabricSeries([]).run()
    assert isinstance(fs.results.series, pd.DataFrame) and len(fs.results.series) == 0


def test_hooks_run_in_order_and_subclasses_define_the_frame_work():
    class MeanRadius(FrameAnalysis):
        def _prepare(self):
            self.calls = ["prepare"]
            self.results.radius = []

        def _single_frame(self):
            self.calls.append(self.frame_index)
            self.results.radius.append(float(self.snapshot.radii.mean()))

        def _conclude(self):
            self.calls.append("conclude")
            self.results.radius = np.array(self.results.radius)

    m = MeanRadius(FRAMES).run(stop=3)
    assert m.calls == ["prepare", 0, 1, 2, "conclude"]
    np.testing.assert_allclose(m.results.radius, [s.radii.mean() for s in FRAMES[:3]])
    with pytest.raises(NotImplementedError):
        FrameAnalysis(FRAMES).run()


def test_coordination_number():
    assert math.isnan(coordination_number(_packing(0)))
    assert coordination_number(_packing(0, contacts=9)) == pytest.approx(0.5)


def test_a_run_series_and_a_trajectory_series_share_their_fabric_columns(tmp_path):
    """The same frames as a run's FabricSeries and as a LAMMPS dump through
    describe_trajectory: one column naming, one unit per column, the same values."""
    from voidfabric.fabric.series import FABRIC_COLUMNS, FABRIC_UNITS
    from voidfabric.io.trajectory import describe_trajectory

    frames = [_packing(k, shear=0.1 * k) for k in range(3)]
    text = []
    for k, snap in enumerate(frames):
        h = snap.cell.tolist()
        rows = "\n".join(f"{i + 1} 1 {x!r} {y!r} 0 {2 * r!r}" for i, ((x, y), r)
                         in enumerate(zip(snap.positions.tolist(), snap.radii.tolist(),
                                          strict=True)))
        text.append(f"ITEM: TIMESTEP\n{10 * k}\nITEM: NUMBER OF ATOMS\n{snap.n}\n"
                    f"ITEM: BOX BOUNDS xy xz yz pp pp pp\n{min(0.0, h[0][1])!r} "
                    f"{h[0][0] + max(0.0, h[0][1])!r} {h[0][1]!r}\n0 {h[1][1]!r} 0\n"
                    f"-1e-3 1e-3 0\nITEM: ATOMS id type x y z diameter\n{rows}\n")
    dump = tmp_path / "frames.lammpstrj"
    dump.write_text("".join(text))
    traj = describe_trajectory(dump, workers=1)
    run = FabricSeries(frames).run().results.series
    assert set(FABRIC_COLUMNS) <= set(traj.columns) and set(FABRIC_COLUMNS) <= set(run.columns)
    for col in FABRIC_COLUMNS:
        assert traj.attrs["units"][col] == run.attrs["units"][col] == FABRIC_UNITS[col][0]
        if col == "Z":  # neither source has contacts
            assert traj[col].isna().all() and run[col].isna().all()
            continue
        np.testing.assert_allclose(traj[col].to_numpy(dtype=float),
                                   run[col].to_numpy(dtype=float), rtol=1e-9, atol=1e-12,
                                   err_msg=col)
