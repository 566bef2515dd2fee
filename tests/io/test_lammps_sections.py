"""LAMMPS dumps with every optional section LAMMPS's header writer prints, compressed dumps,
planes of 3D coordinates, the precision warning."""

from __future__ import annotations

import bz2
import gzip
import lzma
import warnings

import numpy as np
import pytest

from voidfabric.errors import DataError
from voidfabric.io import detect_format, iter_snapshots, read_snapshot
from voidfabric.io.lammps import PrecisionWarning, count_frames, significant_digits

RNG_SEED = 11


def frame_text(ts, pos3, radii, ids, *, units=None, time=None, box=((0, 1), (0, 1), (-.5, .5)),
               fmt="%.17g", cols="id type x y z radius"):
    out = []
    if units:
        out += ["ITEM: UNITS", units]
    if time is not None:
        out += ["ITEM: TIME", repr(time)]
    out += ["ITEM: TIMESTEP", str(ts), "ITEM: NUMBER OF ATOMS", str(len(radii)),
            "ITEM: BOX BOUNDS pp pp pp"] + [f"{lo:.16e} {hi:.16e}" for lo, hi in box]
    out.append(f"ITEM: ATOMS {cols}")
    for i, (p, r) in enumerate(zip(pos3, radii, strict=True)):
        out.append(" ".join([str(ids[i]), "1"] + [fmt % v for v in p] + [fmt % r]))
    return "\n".join(out) + "\n"


def packing(n=6, seed=RNG_SEED):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.05, 0.95, size=(n, 2))
    return pos, np.full(n, 0.01)


def test_units_and_time_sections_as_lammps_writes_them(tmp_path):
    pos, r = packing()
    p3 = np.column_stack([pos, np.zeros(len(r))])
    ids = [5, 2, 9, 1, 7, 3]
    text = (frame_text(100, p3, r, ids, units="si", time=0.5)
            + frame_text(200, p3, r, ids, time=1.0))  # UNITS only in the first frame
    path = tmp_path / "granular.lammpstrj"
    path.write_text(text)
    frames = list(iter_snapshots(path))
    assert [f.metadata["timestep"] for f in frames] == [100, 200]
    assert [f.metadata["time"] for f in frames] == [0.5, 1.0]
    assert [f.metadata["units"] for f in frames] == ["si", "si"]
    assert frames[0].metadata["ids"] == ids  # file order
    np.testing.assert_array_equal(frames[1].positions, pos)
    assert read_snapshot(path, frame=-1).metadata["timestep"] == 200


@pytest.mark.parametrize("codec", [gzip, bz2, lzma])
def test_compressed_dumps_detected_by_content(tmp_path, codec):
    pos, r = packing()
    p3 = np.column_stack([pos, np.zeros(len(r))])
    text = frame_text(1, p3, r, range(1, 7)) + frame_text(2, p3, r, range(1, 7))
    plain = tmp_path / "d.lammpstrj"
    plain.write_text(text)
    for name in ("d.lammpstrj.gz", "noext"):  # by name or by content alone
        path = tmp_path / name
        path.write_bytes(codec.compress(text.encode()))
        assert detect_format(path) == "lammps"
        got = read_snapshot(path, frame=1)
        np.testing.assert_array_equal(got.positions, read_snapshot(plain, frame=1).positions)
        assert count_frames(path) == 2


def test_broken_gzip_is_one_line(tmp_path):
    path = tmp_path / "d.lammpstrj.gz"
    path.write_bytes(gzip.compress(b"ITEM: TIMESTEP\n1\n" * 100)[:30])
    with pytest.raises(DataError) as exc:
        read_snapshot(path)
    assert "\n" not in str(exc.value) and str(path) in str(exc.value)


def test_z_that_varies_is_an_error_unless_the_plane_is_picked(tmp_path):
    pos, r = packing()
    z = np.linspace(-0.4, 0.4, len(r))
    path = tmp_path / "layer.dump"
    path.write_text(frame_text(1, np.column_stack([pos, z]), r, range(1, 7)))
    with pytest.raises(DataError, match="z varies.*--plane"):
        read_snapshot(path)
    s = read_snapshot(path, plane="xy")
    np.testing.assert_array_equal(s.positions, pos)
    # an x-z layer: keep x and z (the box's x and z edges), y varies
    s = read_snapshot(path, plane="xz")
    np.testing.assert_allclose(s.positions, np.column_stack([pos[:, 0], z + 0.5]), atol=1e-15)
    np.testing.assert_array_equal(s.cell, [[1.0, 0.0], [0.0, 1.0]])


def test_constant_z_layer_anywhere_is_accepted(tmp_path):
    pos, r = packing()
    path = tmp_path / "layer.dump"
    path.write_text(frame_text(1, np.column_stack([pos, np.full(len(r), 0.25)]), r,
                               range(1, 7)))
    np.testing.assert_array_equal(read_snapshot(path).positions, pos)


def test_general_triclinic_box(tmp_path):
    # LAMMPS 2024+ general triclinic: edge vectors a, b, c and the origin
    a, b = np.array([2.0, 0.0]), np.array([0.5, 1.0])
    origin = np.array([1.0, -0.5])
    frac = np.array([[0.25, 0.25], [0.75, 0.25], [0.5, 0.75]])
    pos = origin + frac @ np.column_stack([a, b]).T
    lines = ["ITEM: TIMESTEP", "0", "ITEM: NUMBER OF ATOMS", "3",
             "ITEM: BOX BOUNDS abc origin pp pp pp",
             f"{a[0]} {a[1]} 0 {origin[0]}", f"{b[0]} {b[1]} 0 {origin[1]}", "0 0 1 -0.5",
             "ITEM: ATOMS id x y z radius"]
    lines += [f"{i + 1} {float(p[0])!r} {float(p[1])!r} 0 0.1" for i, p in enumerate(pos)]
    path = tmp_path / "gen.dump"
    path.write_text("\n".join(lines) + "\n")
    s = read_snapshot(path)
    np.testing.assert_array_equal(s.cell, [[2.0, 0.5], [0.0, 1.0]])
    np.testing.assert_allclose(s.positions, frac @ s.cell.T, atol=1e-15)


def test_precision_warning_for_g_format_only(tmp_path):
    pos, r = packing()
    p3 = np.column_stack([pos, np.zeros(len(r))])
    short = tmp_path / "g.dump"
    short.write_text(frame_text(1, p3, r, range(1, 7), fmt="%g"))
    with pytest.warns(PrecisionWarning, match="6 significant digits.*%.17g"):
        read_snapshot(short)
    full = tmp_path / "full.dump"
    full.write_text(frame_text(1, p3, r, range(1, 7)))
    with warnings.catch_warnings():
        warnings.simplefilter("error", PrecisionWarning)
        read_snapshot(full)


@pytest.mark.parametrize(("tok", "n"), [("0.012500", 5), ("-1.5e-3", 2), ("123456", 6),
                                        ("0.30000000000000004", 17), ("0", 1)])
def test_significant_digits(tok, n):
    assert significant_digits(tok) == n


def test_non_numeric_columns_are_ignored(tmp_path):
    pos, r = packing(3)
    lines = ["ITEM: TIMESTEP", "0", "ITEM: NUMBER OF ATOMS", "3", "ITEM: BOX BOUNDS pp pp pp",
             "0 1", "0 1", "-0.5 0.5", "ITEM: ATOMS id element x y radius"]
    lines += [f"{i + 1} Si {float(p[0])!r} {float(p[1])!r} 0.01" for i, p in enumerate(pos)]
    path = tmp_path / "el.dump"
    path.write_text("\n".join(lines) + "\n")
    np.testing.assert_array_equal(read_snapshot(path).positions, pos)


def test_unreadable_file_is_one_line(tmp_path):
    import os

    path = tmp_path / "locked.dump"
    path.write_text("ITEM: TIMESTEP\n")
    os.chmod(path, 0)
    try:
        if os.access(path, os.R_OK):
            pytest.skip("running as a user who can read any file")
        with pytest.raises(DataError, match="cannot be read"):
            read_snapshot(path)
    finally:
        os.chmod(path, 0o644)
