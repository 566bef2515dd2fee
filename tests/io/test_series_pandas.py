"""Series files open with pandas.read_hdf(path, "series") (PyTables), no voidfabric needed:
the run store's series.h5 and describe_trajectory's .h5 output."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("tables")


def _row(k: int) -> dict:
    return {"t": 0.1 * k, "step": 10 * k, "phase": "shear", "gamma": 1e-3 * k, "tau": 5.0 * k,
            "sigma_xx": 1e5, "sigma_yy": 9e4, "p": 9.5e4 - k, "Z": 4.0, "Z_no_rattlers": 4.1,
            "E_d": 0.3, "A_d": 0.01, "cycle": 1, "post_cycle": -1, "half_cycle": 0,
            "direction": 1, "liquefied": 0, "reason": "spacing"}


def test_run_series_reads_with_pandas_read_hdf(tmp_path):
    from voidfabric.protocols.writers import SERIES_SCHEMA
    from voidfabric.store import RunWriter, load_run

    w = RunWriter.create(tmp_path / "run", {"name": "x"}, SERIES_SCHEMA)
    try:
        w.append_records([_row(k) for k in range(7)])
    finally:
        w.close()
    got = pd.read_hdf(tmp_path / "run" / "series.h5", "series")
    ref = load_run(tmp_path / "run").series
    assert len(got) == 7
    for col in ("t", "step", "gamma", "tau", "p"):
        np.testing.assert_array_equal(got[col].to_numpy(), ref[col].to_numpy())
    np.testing.assert_array_equal(got["p"].to_numpy(), [9.5e4 - k for k in range(7)])


def test_trajectory_series_reads_with_pandas_read_hdf(tmp_path):
    from voidfabric.io.trajectory import SERIES_COLUMNS, describe_trajectory, load_series

    src = tmp_path / "t.lammpstrj"
    rng = np.random.default_rng(0)
    g = (np.stack(np.meshgrid(np.arange(5), np.arange(4)), -1).reshape(-1, 2) + 0.5) / [5, 4]
    lines = []
    for k in range(3):
        lines += ["ITEM: TIME", repr(k * 0.5), "ITEM: TIMESTEP", str(k), "ITEM: NUMBER OF ATOMS",
                  "20", "ITEM: BOX BOUNDS pp pp pp", "0 1", "0 1", "-0.5 0.5",
                  "ITEM: ATOMS id x y radius"]
        p = g + rng.normal(0, 0.01, g.shape)
        lines += [f"{i + 1} {float(p[i, 0])!r} {float(p[i, 1])!r} 0.05" for i in range(20)]
    src.write_text("\n".join(lines) + "\n")
    out = tmp_path / "series.h5"
    ref = describe_trajectory(src, out, workers=1)
    got = pd.read_hdf(out, "series")
    assert list(got.columns) == list(SERIES_COLUMNS)
    for col in SERIES_COLUMNS:
        np.testing.assert_array_equal(got[col].to_numpy(), ref[col].to_numpy())
    back = load_series(out)
    assert back.attrs["units"]["time_s"] == "s"
    for col in SERIES_COLUMNS:
        np.testing.assert_array_equal(back[col].to_numpy(), ref[col].to_numpy())
    # an interrupted .h5 (2 of 3 rows, a third frame's particle group written): resumed
    import h5py

    out2 = tmp_path / "part.h5"
    describe_trajectory(src, out2, workers=1, per_particle=True)
    with h5py.File(out2, "a") as f:
        f["series"].resize((2,))
    seen = []
    got2 = describe_trajectory(src, out2, workers=1, per_particle=True, resume=True,
                               on_frame=seen.append)
    assert [r["frame"] for r in seen] == [2]
    np.testing.assert_array_equal(got2["E_d"].to_numpy(), ref["E_d"].to_numpy())
    np.testing.assert_array_equal(pd.read_hdf(out2, "series")["E_d"].to_numpy(),
                                  ref["E_d"].to_numpy())
