"""``voidfabric describe``, ``plot-cells`` and ``plot-rtheta`` through ``voidfabric.cli.main``."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from voidfabric import Snapshot, write_snapshot
from voidfabric.cli import main
from voidfabric.fabric import describe


def _packing(seed: int = 11) -> Snapshot:
    """30 non-overlapping polydisperse disks on a jittered grid in a sheared cell (m)."""
    rng = np.random.default_rng(seed)
    nx, ny, a = 6, 5, 1e-3
    h = np.array([[nx * a, 0.15 * ny * a], [0.0, ny * a]])
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    s = np.column_stack([(i.ravel() + 0.5) / nx, (j.ravel() + 0.5) / ny])
    s += rng.uniform(-0.06, 0.06, s.shape) / np.array([nx, ny])
    return Snapshot(h, s @ h.T, rng.uniform(0.18, 0.32, nx * ny) * a)


@pytest.fixture(scope="module")
def snap():
    return _packing()


@pytest.fixture
def packing_file(tmp_path, snap):
    path = tmp_path / "packing.json"
    write_snapshot(snap, path)
    return path


@pytest.fixture
def lattice_file(tmp_path):
    n = 4
    pos = [[(a + 0.5) / n, (b + 0.5) / n] for a in range(n) for b in range(n)]
    path = tmp_path / "square.txt"
    write_snapshot(Snapshot(np.eye(2), pos, np.full(n * n, 0.1 / n)), path)
    return path


def _one_line_error(capsys, rc: int, *words: str) -> str:
    out, err = capsys.readouterr()
    assert rc == 2
    assert err.startswith("voidfabric: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err + out
    for w in words:
        assert w in err, err
    return err


def test_describe_prints_the_packing_descriptors(capsys, packing_file, snap):
    assert main(["describe", str(packing_file)]) == 0
    out = capsys.readouterr().out
    d = describe(snap)
    assert "N = 30" in out
    assert f"e = {d.void_ratio:.6g}" in out
    assert f"E_d         {d.E_d:.6g}" in out
    assert f"{d.A_d:+.6g}" in out
    assert f"{math.degrees(d.Theta_d):.2f} deg" in out
    assert "time" in out and "ms" in out


def test_one_snapshot_and_a_trajectory_are_two_commands(capsys, packing_file):
    # describe reads one frame; the series of every frame is the trajectory command's
    for extra in (["--all-frames"], ["--out", "x.csv"], ["--repeat", "3"]):
        rc = main(["describe", str(packing_file), *extra])
        assert rc == 2, extra
        assert "No such option" in capsys.readouterr().err
    rc = main(["trajectory", str(packing_file), "--frame", "0", "--out", "x.csv"])
    assert rc == 2 and "No such option" in capsys.readouterr().err


def test_describe_json(capsys, packing_file, snap):
    assert main(["describe", str(packing_file), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for key in ("n_particles", "void_ratio", "E_d", "A_d", "Theta_d", "e_d", "theta_d", "e_L"):
        assert key in doc
    d = describe(snap)
    assert doc["n_particles"] == 30
    assert doc["E_d"] == pytest.approx(d.E_d, rel=1e-12)
    assert doc["A_d"] == pytest.approx(d.A_d, rel=1e-12)
    assert doc["Theta_d_deg"] == pytest.approx(math.degrees(d.Theta_d))
    np.testing.assert_allclose(doc["e_d"], d.e_d, rtol=1e-12)
    np.testing.assert_allclose(doc["e_L"], d.e_L, rtol=1e-12)
    assert len(doc["theta_d"]) == 30


def test_describe_json_nan_is_null(capsys, lattice_file):
    assert main(["describe", str(lattice_file), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)  # strict JSON: no NaN tokens
    assert doc["Theta_d"] is None and doc["A_d"] == 0.0
    assert doc["theta_d"] == [None] * 16
    assert doc["E_d"] == pytest.approx(0.0, abs=1e-12)


def test_describe_per_particle_csv(capsys, packing_file, snap, tmp_path):
    out = tmp_path / "pp.csv"
    assert main(["describe", str(packing_file), "--per-particle", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    header = out.read_text().splitlines()[0].split(",")
    assert header[:5] == ["index", "id", "x_m", "y_m", "radius_m"]
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    d = describe(snap)
    assert table.shape == (30, len(header))
    np.testing.assert_array_equal(table[:, 0], np.arange(30))
    np.testing.assert_array_equal(table[:, 1], np.arange(30))  # no ids in the file: index
    np.testing.assert_allclose(table[:, header.index("e_d")], d.e_d, rtol=1e-12)
    np.testing.assert_allclose(table[:, header.index("theta_d_deg")], np.degrees(d.theta_d))


def test_describe_yade_with_cell_option_and_qhull(capsys, tmp_path, snap):
    path = tmp_path / "yade.txt"
    rows = [f"{float(x)!r} {float(y)!r} 0 {float(r)!r}"
            for (x, y), r in zip(snap.positions, snap.radii, strict=True)]
    path.write_text("#format x_y_z_r\n" + "\n".join(rows) + "\n")
    h = snap.cell
    cell = [repr(float(v)) for v in (h[0, 0], h[0, 1], h[1, 0], h[1, 1])]
    assert main(["describe", str(path), "--cell", *cell, "--method", "qhull", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["method"] == "qhull"
    assert doc["E_d"] == pytest.approx(describe(snap).E_d, rel=1e-9)
    rc = main(["describe", str(path)])  # no cell anywhere
    _one_line_error(capsys, rc, "no periodic cell", "--cell")


def test_describe_format_option(capsys, tmp_path, snap):
    path = tmp_path / "packing.bin"
    write_snapshot(snap, path, format="npz")
    assert main(["describe", str(path), "--format", "npz"]) == 0
    assert "N = 30" in capsys.readouterr().out


def test_describe_lammps_frame(capsys, tmp_path, snap):
    path = tmp_path / "two.dump"
    frames = []
    for step, dx in ((0, 0.0), (100, 1e-4)):
        h = snap.cell.tolist()
        rows = "\n".join(f"{k + 1} 1 {float(x) + dx!r} {float(y)!r} 0 {2 * float(r)!r}"
                         for k, ((x, y), r) in enumerate(zip(snap.positions, snap.radii,
                                                             strict=True)))
        frames.append(f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{snap.n}\n"
                      f"ITEM: BOX BOUNDS xy xz yz pp pp pp\n0 {h[0][0] + h[0][1]!r} "
                      f"{h[0][1]!r}\n0 {h[1][1]!r} 0\n-1e-3 1e-3 0\n"
                      f"ITEM: ATOMS id type x y z diameter\n{rows}\n")
    path.write_text("".join(frames))
    assert main(["describe", str(path), "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert main(["describe", str(path), "--json", "--frame", "-1"]) == 0
    last = json.loads(capsys.readouterr().out)
    # a rigid translation leaves every descriptor unchanged
    assert first["E_d"] == pytest.approx(describe(snap).E_d, rel=1e-9)
    assert last["E_d"] == pytest.approx(first["E_d"], rel=1e-9)
    rc = main(["describe", str(path), "--frame", "2"])
    _one_line_error(capsys, rc, "frame 2 requested, the dump has 2 frame")


def test_error_frame_on_a_single_frame_format(capsys, packing_file):
    rc = main(["describe", str(packing_file), "--frame", "1"])
    _one_line_error(capsys, rc, "--frame applies to LAMMPS dumps and GSD files only")


def test_error_missing_file(capsys, tmp_path):
    rc = main(["describe", str(tmp_path / "missing.json")])
    _one_line_error(capsys, rc, "missing.json", "no such file")


def test_error_unknown_format(capsys, packing_file):
    rc = main(["describe", str(packing_file), "--format", "xyz"])
    _one_line_error(capsys, rc, "unknown format 'xyz'",
                    "json, text, npz, lammps, lammps-data, gsd, yade")


def test_error_corrupt_file(capsys, packing_file):
    text = packing_file.read_text()
    packing_file.write_text(text[: len(text) // 2])
    rc = main(["describe", str(packing_file)])
    err = _one_line_error(capsys, rc, "invalid JSON")
    assert f"{packing_file}:1:" in err  # json.dumps writes one line


def test_error_bad_method(capsys, packing_file):
    rc = main(["describe", str(packing_file), "--method", "voro"])
    _one_line_error(capsys, rc, "--method 'voro'", "fast, qhull")


def test_plot_commands_write_figures(capsys, packing_file, tmp_path):
    cells = tmp_path / "cells.png"
    assert main(["plot-cells", str(packing_file), "-o", str(cells), "--dpi", "60"]) == 0
    assert cells.read_bytes()[:4] == b"\x89PNG"
    images = tmp_path / "cells.pdf"
    assert main(["plot-cells", str(packing_file), "-o", str(images), "--images",
                 "--color-by", "e_L"]) == 0
    assert images.read_bytes()[:4] == b"%PDF"
    rt = tmp_path / "rt.png"
    assert main(["plot-rtheta", str(packing_file), "--particle", "29", "-o", str(rt),
                 "--dpi", "60"]) == 0
    assert rt.read_bytes()[:4] == b"\x89PNG"
    assert "wrote" in capsys.readouterr().out


@pytest.mark.parametrize("index", ["30", "-1"])
def test_error_particle_out_of_range(capsys, packing_file, tmp_path, index):
    rc = main(["plot-rtheta", str(packing_file), "--particle", index, "-o",
               str(tmp_path / "x.png")])
    _one_line_error(capsys, rc, f"--particle {index} is out of range", "30 particles (0..29)")
    assert not (tmp_path / "x.png").exists()


def test_error_plot_options(capsys, packing_file, tmp_path):
    rc = main(["plot-cells", str(packing_file), "-o", str(tmp_path / "x.xyz")])
    _one_line_error(capsys, rc, "unsupported figure type 'xyz'")
    rc = main(["plot-cells", str(packing_file), "-o", str(tmp_path / "x.png"), "--color-by", "p"])
    _one_line_error(capsys, rc, "--color-by 'p'")
    rc = main(["plot-rtheta", str(packing_file), "-p", "0", "-o", str(tmp_path / "x.png"),
               "--kind", "3d"])
    _one_line_error(capsys, rc, "--kind '3d'")
    rc = main(["plot-cells", str(packing_file), "-o", str(tmp_path / "no" / "dir" / "x.png")])
    _one_line_error(capsys, rc, "cannot write the figure")


def test_subprocess_error_and_normal_run(tmp_path, packing_file):
    env = dict(os.environ, MPLBACKEND="Agg")
    cmd = [sys.executable, "-m", "voidfabric.cli"]
    bad = subprocess.run(cmd + ["describe", str(tmp_path / "missing.json")],
                         capture_output=True, text=True, env=env, timeout=300)
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and "Traceback" not in bad.stderr
    assert "missing.json: no such file" in bad.stderr
    good = subprocess.run(cmd + ["describe", str(packing_file), "--json"],
                          capture_output=True, text=True, env=env, timeout=300)
    assert good.returncode == 0, good.stderr
    assert json.loads(good.stdout)["n_particles"] == 30


# ------------------------------------------------------------------ ids, trajectories
FIX = __import__("pathlib").Path(__file__).parent / "io" / "fixtures"


def test_per_particle_carries_the_input_ids_in_file_order(tmp_path):
    from voidfabric.io import read_snapshot

    src = FIX / "lammps_custom.lammpstrj"
    snap = read_snapshot(src)
    for ext in ("csv", "json", "h5"):
        out = tmp_path / f"pp.{ext}"
        assert main(["describe", str(src), "--per-particle", str(out)]) == 0
        if ext == "csv":
            ids = np.loadtxt(out, delimiter=",", skiprows=1)[:, 1].astype(int).tolist()
        elif ext == "json":
            ids = json.loads(out.read_text())["ids"]
        else:
            import h5py

            with h5py.File(out) as f:
                ids = f["ids"][()].tolist()
                np.testing.assert_array_equal(f["e_d"][()], describe(snap).e_d)
        assert ids == snap.metadata["ids"] != sorted(ids)
    out = tmp_path / "sorted.csv"
    assert main(["describe", str(src), "--per-particle", str(out), "--sort-by-id"]) == 0
    ids = np.loadtxt(out, delimiter=",", skiprows=1)[:, 1].astype(int).tolist()
    assert ids == sorted(snap.metadata["ids"])


def test_describe_json_has_ids(capsys):
    src = FIX / "lammps_custom.lammpstrj"
    assert main(["describe", str(src), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    from voidfabric.io import read_snapshot

    assert doc["ids"] == read_snapshot(src).metadata["ids"]


def test_all_frames_series_matches_one_describe_per_frame(tmp_path, capsys):
    from voidfabric.io import iter_snapshots
    from voidfabric.io.trajectory import load_series

    src = FIX / "lammps_custom.lammpstrj"
    out = tmp_path / "series.csv"
    assert main(["trajectory", str(src), "--out", str(out), "--no-progress"]) == 0
    series = load_series(out)
    snaps = list(iter_snapshots(src))
    assert series["timestep"].tolist() == [s.metadata["timestep"] for s in snaps]
    assert series["time_s"].tolist() == [s.metadata["time"] for s in snaps]
    for k, s in enumerate(snaps):
        d = describe(s)
        assert series["E_d"][k] == d.E_d and series["A_d"][k] == d.A_d
        assert series["e_L_mean"][k] == d.e_L_mean
    assert series["Z"].isna().all()  # a dump has no contacts
    # the same with two workers, into HDF5 with per-particle arrays
    h5 = tmp_path / "series.h5"
    assert main(["trajectory", str(src), "--out", str(h5), "--with-particles",
                 "--jobs", "2", "--no-progress"]) == 0
    s2 = load_series(h5)
    np.testing.assert_array_equal(s2["E_d"].to_numpy(), series["E_d"].to_numpy())
    import h5py

    with h5py.File(h5) as f:
        units = json.loads(f["series"].attrs["units"])
        assert units["E_d"] == "-" and units["time_s"] == "s" and units["Theta_d"] == "rad"
        np.testing.assert_array_equal(f["frames/00000002/ids"][()], snaps[2].metadata["ids"])
        np.testing.assert_array_equal(f["frames/00000002/e_d"][()], describe(snaps[2]).e_d)


def test_all_frames_resume(tmp_path):
    from voidfabric.io.trajectory import describe_trajectory, load_series

    src = FIX / "lammps_custom.lammpstrj"
    full = describe_trajectory(src)
    out = tmp_path / "s.csv"
    describe_trajectory(src, out)
    lines = out.read_text().splitlines()
    out.write_text("\n".join(lines[:2]) + "\n" + lines[2][:10])  # killed inside row 2
    seen = []
    got = describe_trajectory(src, out, resume=True, on_frame=seen.append)
    assert [r["frame"] for r in seen] == [1, 2]  # frame 0 was not described again
    np.testing.assert_array_equal(got["E_d"].to_numpy(), full["E_d"].to_numpy())
    np.testing.assert_array_equal(load_series(out)["timestep"], full["timestep"])
    # a series of another trajectory is refused
    other = tmp_path / "o.csv"
    describe_trajectory(FIX / "lammps_triclinic.lammpstrj.gz", other)
    assert main(["trajectory", str(src), "--out", str(other), "--resume"]) == 2


def test_all_frames_option_errors(tmp_path, capsys):
    src = FIX / "lammps_custom.lammpstrj"
    assert main(["trajectory", str(src)]) == 2
    assert "--out" in capsys.readouterr().err
    assert main(["trajectory", str(src), "--out", str(tmp_path / "x.csv"),
                 "--with-particles"]) == 2
    assert main(["trajectory", str(src), "--out", str(tmp_path / "x.txt")]) == 2


def test_plane_option(tmp_path, capsys):
    lines = ["ITEM: TIMESTEP", "0", "ITEM: NUMBER OF ATOMS", "4", "ITEM: BOX BOUNDS pp pp pp",
             "0 4e-3", "0 1e-3", "0 4e-3", "ITEM: ATOMS id x y z radius"]
    pts = [(1e-3, 0.2e-3, 1e-3), (3e-3, 0.5e-3, 1e-3), (1e-3, 0.7e-3, 3e-3), (3e-3, 0.9e-3, 3e-3)]
    lines += [f"{i + 1} {x!r} {y!r} {z!r} 0.5e-3" for i, (x, y, z) in enumerate(pts)]
    p = tmp_path / "xz.dump"
    p.write_text("\n".join(lines) + "\n")
    assert main(["describe", str(p)]) == 2
    assert "z varies" in capsys.readouterr().err
    assert main(["describe", str(p), "--plane", "xz", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["n_particles"] == 4
    assert doc["void_ratio"] == pytest.approx(16 / (4 * np.pi * 0.25) - 1, rel=1e-12)


def test_precision_warning_is_one_line(capsys):
    assert main(["describe", str(FIX / "lammps_g.dump")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "6 significant digits" in err[0] and "%.17g" in err[0]


def _dump_with_a_bad_last_frame(tmp_path):
    """The 3-frame fixture dump with a word in place of a number in its last frame."""
    lines = (FIX / "lammps_custom.lammpstrj").read_text().splitlines()
    k = max(i for i, ln in enumerate(lines) if ln.startswith("ITEM: ATOMS")) + 1
    cells = lines[k].split()
    cells[2] = "oops"
    lines[k] = " ".join(cells)
    bad = tmp_path / "src" / "bad.lammpstrj"
    bad.parent.mkdir()
    bad.write_text("\n".join(lines) + "\n")
    return bad


@pytest.mark.parametrize("name, workers", [("s.csv", "1"), ("s.h5", "1"), ("s.csv", "2")])
def test_a_failed_all_frames_leaves_no_output(tmp_path, capsys, name, workers):
    bad = _dump_with_a_bad_last_frame(tmp_path)
    outdir = tmp_path / "out"
    outdir.mkdir()
    out = outdir / name
    args = ["trajectory", str(bad), "--out", str(out), "--jobs", workers,
            "--no-progress"]
    assert main(args) == 2
    assert "bad.lammpstrj:108: column 'x' 'oops'" in capsys.readouterr().err
    assert list(outdir.iterdir()) == []  # no partial series, no staged file left behind
    # an output already there stays as it was
    out.write_bytes(b"kept\n")
    assert main(args) == 2
    assert out.read_bytes() == b"kept\n" and list(outdir.iterdir()) == [out]


def test_a_good_all_frames_replaces_the_output(tmp_path):
    from voidfabric.io.trajectory import describe_trajectory, load_series

    out = tmp_path / "s.csv"
    out.write_text("old\n")
    got = describe_trajectory(FIX / "lammps_custom.lammpstrj", out)
    np.testing.assert_array_equal(load_series(out)["E_d"].to_numpy(), got["E_d"].to_numpy())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.csv"]
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask


@pytest.mark.parametrize("ext", [".csv", ".json", ".h5"])
def test_a_failed_per_particle_write_leaves_nothing(tmp_path, capsys, monkeypatch, packing_file,
                                                    ext):
    """A write that fails half-way (a full disk) leaves neither a partial table nor a staged
    file."""
    import errno
    import pathlib

    out = tmp_path / "pp" / f"table{ext}"
    out.parent.mkdir()
    real_write_text = pathlib.Path.write_text

    def full_disk(self, text, *a, **k):
        real_write_text(self, text[: len(text) // 2], *a, **k)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))

    monkeypatch.setattr(pathlib.Path, "write_text", full_disk)
    if ext == ".h5":
        import h5py

        real_create = h5py.Group.create_dataset

        def create_then_fail(self, name, *a, **k):
            if name == "e_d":
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return real_create(self, name, *a, **k)

        monkeypatch.setattr(h5py.Group, "create_dataset", create_then_fail)
    assert main(["describe", str(packing_file), "--per-particle", str(out)]) == 2
    err = capsys.readouterr().err
    assert "cannot write the per-particle table" in err
    assert list(out.parent.iterdir()) == []
