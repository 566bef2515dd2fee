"""describe_trajectory with several processes: the same rows, in frame order, as one process;
the automatic worker count; resume and errors with workers."""

from __future__ import annotations

import numpy as np
import pytest

from voidfabric import parallel as P
from voidfabric.cli import main
from voidfabric.errors import DataError
from voidfabric.io import trajectory as T
from voidfabric.io.trajectory import describe_trajectory, load_series


def _dump(path, frames: int = 11, n: int = 30, bad_frame: int | None = None, seed: int = 4):
    """A dump of ``frames`` frames of a jittered grid of n disks in the unit cell."""
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(np.arange(6), np.arange(5)), -1).reshape(-1, 2)[:n]
    base = (g + 0.5) / np.array([6.0, 5.0])
    ids = rng.permutation(np.arange(1, 3 * n, 3))[:n]
    out = []
    for k in range(frames):
        pos = base + rng.normal(0, 0.01, base.shape)
        r = 0.04 + 0.01 * rng.random(n)
        out += ["ITEM: TIME", repr(k * 1e-3), "ITEM: TIMESTEP", str(10 * k),
                "ITEM: NUMBER OF ATOMS", str(n), "ITEM: BOX BOUNDS pp pp pp", "0 1", "0 1",
                "-0.5 0.5", "ITEM: ATOMS id type x y z radius"]
        for i in range(n):
            x = "zz" if (k == bad_frame and i == 3) else repr(float(pos[i, 0]))
            out.append(f"{ids[i]} 1 {x} {float(pos[i, 1])!r} 0 {float(r[i])!r}")
    path.write_text("\n".join(out) + "\n")
    return path


def test_workers_give_the_serial_rows_in_frame_order(tmp_path):
    src = _dump(tmp_path / "t.lammpstrj")
    ref = describe_trajectory(src, workers=1)
    assert ref["frame"].tolist() == list(range(11))
    for workers in (2, 3, None):
        seen = []
        got = describe_trajectory(src, workers=workers, chunk=2, on_frame=seen.append)
        assert [r["frame"] for r in seen] == list(range(11))
        assert got.equals(ref)


def test_auto_is_serial_with_one_cpu_or_a_short_file(tmp_path, monkeypatch):
    src = _dump(tmp_path / "t.lammpstrj", frames=5)
    calls = []
    real = T._parallel

    def spy(*args, **kw):
        calls.append(args[1])
        return real(*args, **kw)

    monkeypatch.setattr(T, "_parallel", spy)
    monkeypatch.setattr(P, "available_cpus", lambda: 2)
    monkeypatch.setattr(P.os, "getloadavg", lambda: (0.1, 0.1, 0.1))  # an idle machine
    assert T.auto_workers() == 2
    seen = []
    ref = describe_trajectory(src, chunk=1, on_frame=seen.append)  # 5 frames > 2 chunks
    assert calls == [2] and [r["frame"] for r in seen] == list(range(5))
    calls.clear()
    describe_trajectory(src, chunk=4)  # 5 frames <= 2 chunks: not worth a second process
    assert calls == [2]  # asked, and it declined (nothing described there)
    calls.clear()
    monkeypatch.setattr(P.os, "getloadavg", lambda: (1.6, 1.0, 1.0))  # the CPUs are busy
    assert T.auto_workers() == 1
    assert describe_trajectory(src, chunk=1).equals(ref) and calls == []
    monkeypatch.setattr(P.os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    monkeypatch.setattr(P, "available_cpus", lambda: 1)
    assert T.auto_workers() == 1  # one CPU: never more than one process
    assert describe_trajectory(src, chunk=1).equals(ref) and calls == []


def test_resume_with_workers(tmp_path):
    src = _dump(tmp_path / "t.lammpstrj")
    full = describe_trajectory(src, workers=1)
    out = tmp_path / "s.csv"
    describe_trajectory(src, out, workers=1)
    lines = out.read_text().splitlines()
    out.write_text("\n".join(lines[:6]) + "\n" + lines[6][:7])  # 5 rows, then a partial one
    seen = []
    got = describe_trajectory(src, out, resume=True, workers=2, chunk=2, on_frame=seen.append)
    assert [r["frame"] for r in seen] == list(range(5, 11))
    np.testing.assert_array_equal(got["E_d"].to_numpy(), full["E_d"].to_numpy())
    np.testing.assert_array_equal(load_series(out)["timestep"], full["timestep"])


def test_a_bad_frame_is_named_with_workers(tmp_path):
    src = _dump(tmp_path / "t.lammpstrj", bad_frame=7)
    msgs = []
    for workers in (1, 2):
        with pytest.raises(DataError) as info:
            describe_trajectory(src, workers=workers, chunk=2)
        msgs.append(str(info.value))
    assert msgs[0] == msgs[1]
    assert "\n" not in msgs[0] and "'zz'" in msgs[0] and f"{src}:" in msgs[0]


def test_cli_jobs_option(tmp_path, capsys):
    src = _dump(tmp_path / "t.lammpstrj")
    out = tmp_path / "s.csv"
    assert main(["trajectory", str(src), "--out", str(out), "-j", "2",
                 "--no-progress"]) == 0
    np.testing.assert_array_equal(load_series(out)["E_d"].to_numpy(),
                                  describe_trajectory(src, workers=1)["E_d"].to_numpy())
    assert main(["trajectory", str(src), "--out", str(out), "--jobs", "0"]) == 2
    assert main(["describe", str(src), "--jobs", "2"]) == 2  # a trajectory option only


def test_rows_equal_one_describe_per_frame_when_sizes_change(tmp_path):
    """Scratch reused from frame to frame (parse table, tessellation arrays) leaks nothing:
    frames of 30, 12 and 30 disks give the rows of one describe() each."""
    from voidfabric.fabric import describe
    from voidfabric.io import iter_snapshots

    parts = [_dump(tmp_path / f"p{k}.lammpstrj", frames=2, n=n, seed=k).read_text()
             for k, n in enumerate((30, 12, 30))]
    src = tmp_path / "mixed.lammpstrj"
    src.write_text("".join(parts))
    got = describe_trajectory(src, workers=1)
    snaps = list(iter_snapshots(src))
    assert [s.n for s in snaps] == [30, 30, 12, 12, 30, 30]
    for k, s in enumerate(snaps):
        d = describe(s)
        assert (got["E_d"][k], got["A_d"][k], got["e_L_mean"][k]) == (d.E_d, d.A_d, d.e_L_mean)


def test_the_budget_scales_with_the_machine():
    # no fixed cap: an idle 16-CPU machine gets 16 processes, a busy one fewer, never 0
    assert P.idle_cpus(cpus=16, load=0.0) == 16
    assert P.idle_cpus(cpus=16, load=10.0) == 6
    assert P.idle_cpus(cpus=16, load=40.0) == 1
    assert P.idle_cpus(limit=3, cpus=16, load=0.0) == 3
    assert P.threads_per_worker(4, cores=16) == 4 and P.threads_per_worker(3, cores=2) == 1
    assert P.local_workers(9) == min(9, P.available_cpus()) and P.local_workers(9, 2) == 2


WORKER_BLAS = """
import json, sys
from threadpoolctl import threadpool_info
from voidfabric.io import trajectory as T
from voidfabric.io.lammps import DumpReader
path = sys.argv[1]
with DumpReader(path) as rd:
    entry = next(iter(rd.scan_iter()))
before = [d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"]
rows = T._chunk_worker((path, entry, 2, None, None, False, "fast", True, False))
after = [d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"]
print(json.dumps({"before": before, "after": after, "rows": len(rows)}))
"""


def test_a_frame_worker_keeps_blas_on_one_thread(tmp_path):
    # the worker processes are the parallelism: their BLAS must not start threads of its own
    import json
    import os
    import subprocess
    import sys

    pytest.importorskip("threadpoolctl")
    src = _dump(tmp_path / "t.lammpstrj", frames=3)
    env = {k: v for k, v in os.environ.items()
           if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "VOIDFABRIC_BLAS_THREADS")}
    env["OPENBLAS_NUM_THREADS"] = "2"  # a BLAS with threads to start with
    out = subprocess.run([sys.executable, "-c", WORKER_BLAS, str(src)], capture_output=True,
                         text=True, env=env, check=True, timeout=300)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    if not got["before"]:
        pytest.skip("threadpoolctl finds no BLAS library in this numpy")
    assert max(got["before"]) == 2 and got["rows"] == 2
    assert all(n == 1 for n in got["after"])
