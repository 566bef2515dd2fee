"""Benchmark of voidfabric.fabric: ms per snapshot, tessellation and descriptors separately.

    python benchmarks/bench_describe.py [--json] [--sizes 1000 4000 16000 64000] [--repeats 7]
                                        [--threads 2] [--lammps] [--qhull-max N]
    python benchmarks/bench_describe.py --sizes 4000 100000 1000000 --threads 2 --lammps
    python benchmarks/bench_describe.py --trajectory [--frames 1000] [--particles 4000]
                                        [--workers default 1 2] [--stage-frames 200]

``--trajectory``: a LAMMPS dump (``dump custom`` layout with ``units``/``time`` sections and
``%.17g`` numbers, ``id type x y z radius vx vy``, rows shuffled as LAMMPS's atom sorting
leaves them) of ``--frames`` frames of a dense ``--particles``-disk packing (20 distinct
frames of small displacements, cycled) is written to a temporary folder; then a per-stage
breakdown (ms/frame, wall and CPU, one process: parse, plausibility before, tessellation,
plausibility after, descriptors, row) over the first ``--stage-frames`` frames, the parsing
alone (``iter_snapshots``), and, end to end, ``voidfabric.describe_trajectory`` (read +
describe + series row) with each ``--workers`` setting ("default" = the default settings).
Prints ms per frame, frames/s and the machine (with its load average before and after each
run: on a shared machine the figures are upper bounds).

For each N: a dense polydisperse packing (radii uniform 0.15-0.45 mm, packing fraction 0.80,
square periodic cell) is made cheaply: disks on a jittered hexagonal lattice sized for that
packing fraction, radii assigned at random, then a few sweeps of overlap removal (each
overlapping pair pushed apart along its branch by half the overlap, cell list, numba) so
that the remaining overlaps are small (the residual is printed). Then, on one core (numba
threads = 1, BLAS threads = 1), the minimum over ``repeats`` after one warm-up of:

* tessellation: ``voidfabric.fabric.tessellate(positions, radii, cell, threads=1)`` (fast route),
  and with ``--threads T`` also split between T threads (numba gets T threads; the cells are
  checked to be the one-thread cells bit for bit);
* descriptors: ``describe_tessellation(t)`` (S0, S2, e_d, theta_d, packing values);
* checked: ``voidfabric.fabric.describe(positions, radii, cell, threads=1)``, the call a user
  makes, with its input checks (finite values, disks in the cell, overlaps among the cell
  neighbours), and with ``--threads T`` also ``threads=T``;
* qhull alone: ``scipy.spatial.ConvexHull`` of the same lifted points (x, y, x^2+y^2-R^2)
  with the periodic ghosts the qhull route uses: the floor of any qhull-based route;
* the full qhull route (``method="qhull"``), fewer repeats, up to ``--qroute-max`` disks
  (qhull alone up to ``--qhull-max``);
* the peak memory that one describe allocates (tracemalloc: numpy arrays and Python
  objects), in MB and bytes per particle;
* with ``--lammps``: LAMMPS's one-core speed on the engine benchmark's shear, and the goals
  (100,000 disks in 75 ms, 1,000,000 in 1 s on a machine where LAMMPS does 11.74 M
  particle-steps/s on one core) scaled to this machine;
* pyvoro (pyvoro-rimoli) ``compute_2d_voronoi`` radical tessellation, when importable (up to
  ``--pyvoro-max`` disks), with the largest relative difference of its cell areas from ours.
"""

from __future__ import annotations

import os
import sys


def _threads_option(argv: list[str]) -> int:
    """The value of ``--threads`` (read before numba is imported: it fixes numba's pool)."""
    for k, a in enumerate(argv):
        if a == "--threads" and k + 1 < len(argv):
            return max(1, int(argv[k + 1]))
        if a.startswith("--threads="):
            return max(1, int(a.split("=", 1)[1]))
    return 1


for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
os.environ.setdefault("NUMBA_NUM_THREADS", str(_threads_option(sys.argv[1:])))

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numba  # noqa: E402
import numpy as np  # noqa: E402
import scipy  # noqa: E402
from numba import njit  # noqa: E402
from scipy.spatial import ConvexHull  # noqa: E402

from voidfabric.cell import cell_widths, reduce_basis  # noqa: E402
from voidfabric.fabric import describe, describe_tessellation, tessellate  # noqa: E402
from voidfabric.fabric.plausibility import PlausibilityWarning  # noqa: E402
from voidfabric.fabric.tessellation import lifted_ghosts  # noqa: E402

RMIN, RMAX, PHI = 0.15e-3, 0.45e-3, 0.80


@njit(cache=True)
def _relax_sweep(pos, radii, side, nb, factor):
    """One Jacobi sweep of overlap removal in a square periodic cell; returns the max overlap
    relative to the smaller radius before the sweep."""
    n = pos.shape[0]
    cnt = np.zeros(nb * nb + 1, dtype=np.int64)
    cell_of = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = int(pos[i, 0] / side * nb) % nb
        cy = int(pos[i, 1] / side * nb) % nb
        cell_of[i] = cy * nb + cx
        cnt[cell_of[i] + 1] += 1
    for c in range(nb * nb):
        cnt[c + 1] += cnt[c]
    order = np.empty(n, dtype=np.int64)
    fill = cnt[:-1].copy()
    for i in range(n):
        order[fill[cell_of[i]]] = i
        fill[cell_of[i]] += 1
    disp = np.zeros((n, 2))
    worst = 0.0
    for i in range(n):
        cx = cell_of[i] % nb
        cy = cell_of[i] // nb
        for oy in range(-1, 2):
            for ox in range(-1, 2):
                c = ((cy + oy) % nb) * nb + (cx + ox) % nb
                for q in range(cnt[c], cnt[c + 1]):
                    j = order[q]
                    if j <= i:
                        continue
                    dx = pos[j, 0] - pos[i, 0]
                    dy = pos[j, 1] - pos[i, 1]
                    dx -= side * np.rint(dx / side)
                    dy -= side * np.rint(dy / side)
                    d = np.sqrt(dx * dx + dy * dy)
                    ov = radii[i] + radii[j] - d
                    if ov > 0 and d > 0:
                        rel = ov / min(radii[i], radii[j])
                        if rel > worst:
                            worst = rel
                        sx = factor * 0.5 * ov * dx / d
                        sy = factor * 0.5 * ov * dy / d
                        disp[i, 0] -= sx
                        disp[i, 1] -= sy
                        disp[j, 0] += sx
                        disp[j, 1] += sy
    for i in range(n):
        pos[i, 0] = (pos[i, 0] + disp[i, 0]) % side
        pos[i, 1] = (pos[i, 1] + disp[i, 1]) % side
    return worst


def dense_packing(n: int, seed: int = 0, sweeps: int = 200):
    """(positions, radii, cell, residual max overlap / smaller radius) of a dense packing."""
    rng = np.random.default_rng(seed)
    radii = rng.uniform(RMIN, RMAX, n)
    side = float(np.sqrt(np.pi * np.sum(radii**2) / PHI))
    ny = max(1, int(round(np.sqrt(n * np.sqrt(3) / 2))))
    nx = int(np.ceil(n / ny))
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny))
    sites = np.column_stack([(ix + 0.5 * (iy % 2)).ravel() / nx, iy.ravel() / ny]) * side
    sites = sites[rng.permutation(len(sites))[:n]]
    pos = (sites + rng.normal(0, 0.05 * side / nx, sites.shape)) % side
    nb = max(1, int(side / (2 * RMAX)))
    worst = np.inf
    for _ in range(sweeps):
        worst = _relax_sweep(pos, radii, side, nb, 1.2)
    worst = _relax_sweep(pos, radii, side, nb, 0.0)
    return pos, radii, np.eye(2) * side, float(worst)


_CPU: dict = {}


def _best(fn, repeats: int) -> float:
    """Min wall time (ms) over ``repeats`` calls after a warm-up; the min thread CPU time of
    the same calls goes to _CPU["last"] (on a shared machine, wall >> CPU means preemption)."""
    fn()  # warm-up
    best = np.inf
    best_cpu = np.inf
    for _ in range(repeats):
        c0 = time.thread_time()
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.thread_time() - c0)
    _CPU["last"] = best_cpu * 1e3
    return best * 1e3


def _lifted_points(pos, radii, cell):
    """The lifted points of the qhull route (particles and periodic ghosts), scaled."""
    hr, _ = reduce_basis(cell)
    s = np.linalg.solve(hr, pos.T).T
    s -= np.floor(s)
    wa, wb = cell_widths(hr)
    n = len(radii)
    det = abs(np.linalg.det(hr))
    margin = 3.0 * np.sqrt(det / n) + 2.0 * radii.max()
    gs, gi, _ = lifted_ghosts(s, hr, margin / wa, margin / wb)
    scale = np.sqrt(det / n)
    xy = (gs @ hr.T - hr @ np.array([0.5, 0.5])) / scale
    return np.column_stack([xy, (xy**2).sum(axis=1) - (radii[gi] / scale) ** 2])


def _pyvoro_fn(pos, radii, side):
    """pyvoro's periodic radical tessellation of the same packing, or None without pyvoro.

    Coordinates go in mm: voro++ works with absolute tolerances, and in m its cells are off by
    about 1e-3 (in mm they agree with ours to about 1e-13)."""
    try:
        import pyvoro  # type: ignore[import-not-found]
    except ImportError:
        return None
    k = 1e3
    pts = (pos * k).tolist()
    rr = (radii * k).tolist()

    def run():
        cells = pyvoro.compute_2d_voronoi(pts, [[0.0, side * k], [0.0, side * k]], 2.0 * RMAX * k,
                                          radii=rr, periodic=[True, True], z_height=2.0 * RMAX * k)
        return np.array([c["volume"] for c in cells]) / k**2

    return run


def peak_memory(fn) -> float:
    """Peak of the memory (bytes) that numpy and Python allocate during ``fn()`` (tracemalloc;
    the compiled kernels' own small scratch arrays are not counted)."""
    import gc
    import tracemalloc

    gc.collect()
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        fn()
        return float(tracemalloc.get_traced_memory()[1] - base)
    finally:
        tracemalloc.stop()


def bench_one(n: int, seed: int, repeats: int, pyvoro_max: int, threads: int = 1,
              qhull_max: int = 100_000, qroute_max: int = 16_000) -> dict:
    """Timings (ms) of one packing size; with ``threads`` > 1 also the tessellation split
    between that many threads (and a check that its cells are the one-thread cells); qhull
    alone up to ``qhull_max`` disks, the whole qhull route up to ``qroute_max``; the peak
    memory of one describe (tessellation + descriptors)."""
    if n >= 200_000:
        repeats = min(repeats, 3)
    pos, radii, cell, worst = dense_packing(n, seed=seed)
    # threads=1 for the one-core figures: the default (None) splits large packings between
    # the threads numba has, which --threads gives it
    t = tessellate(pos, radii, cell, threads=1)
    row = {"n": n, "packing_fraction": PHI, "max_overlap_rel": worst,
           "mean_vertices": float(np.diff(t.offsets).mean())}
    row["tessellation_ms"] = _best(lambda: tessellate(pos, radii, cell, threads=1), repeats)
    row["tessellation_cpu_ms"] = _CPU["last"]
    row["threads"] = threads
    if threads > 1:
        tt = tessellate(pos, radii, cell, threads=threads)
        row["same_cells_with_threads"] = bool(
            np.array_equal(tt.vertices, t.vertices) and np.array_equal(tt.areas, t.areas)
            and np.array_equal(tt.neighbors, t.neighbors))
        row["tessellation_threads_ms"] = _best(
            lambda: tessellate(pos, radii, cell, threads=threads), repeats)
    row["descriptors_ms"] = _best(lambda: describe_tessellation(t), repeats)
    row["descriptors_cpu_ms"] = _CPU["last"]
    row["describe_ms"] = row["tessellation_ms"] + row["descriptors_ms"]
    row["describe_cpu_ms"] = row["tessellation_cpu_ms"] + row["descriptors_cpu_ms"]
    row["describe_threads_ms"] = (row["tessellation_threads_ms"] + row["descriptors_ms"]
                                  if threads > 1 else None)
    with warnings.catch_warnings():  # the packings' few large overlaps: warned, not refused
        warnings.simplefilter("ignore", PlausibilityWarning)
        row["checked_ms"] = _best(lambda: describe(pos, radii, cell, threads=1), repeats)
        row["checked_threads_ms"] = (
            _best(lambda: describe(pos, radii, cell, threads=threads), repeats)
            if threads > 1 else None)
    row["peak_bytes"] = peak_memory(
        lambda: describe_tessellation(tessellate(pos, radii, cell, threads=1)))
    row["bytes_per_particle"] = row["peak_bytes"] / n
    row["qhull_alone_ms"] = row["qhull_route_ms"] = None
    if n <= qhull_max:
        lifted = _lifted_points(pos, radii, cell)
        row["qhull_points"] = int(lifted.shape[0])
        row["qhull_alone_ms"] = _best(lambda: ConvexHull(lifted, qhull_options="Qt Qbb Qc"),
                                      max(1, repeats // 2))
        del lifted
    if n <= qroute_max:
        row["qhull_route_ms"] = _best(lambda: tessellate(pos, radii, cell, method="qhull"),
                                      max(1, min(3, repeats // 2)))
    pv = _pyvoro_fn(pos, radii, cell[0, 0]) if n <= pyvoro_max else None
    row["pyvoro_ms"] = _best(pv, 1 if n > 4000 else 3) if pv else None
    if pv:
        row["pyvoro_area_max_rel_diff"] = float(np.max(np.abs(pv() / t.areas - 1)))
    row["qhull_alone_over_describe"] = (row["qhull_alone_ms"] / row["describe_ms"]
                                        if row["qhull_alone_ms"] else None)
    row["qhull_route_over_describe"] = (row["qhull_route_ms"] / row["describe_ms"]
                                        if row["qhull_route_ms"] else None)
    row["pyvoro_over_describe"] = (row["pyvoro_ms"] / row["describe_ms"]
                                   if row["pyvoro_ms"] else None)
    row["us_per_particle"] = 1e3 * row["describe_ms"] / n
    return row


#: LAMMPS one-core particle-steps/s on the reference machine of the describe goals
LAMMPS_REFERENCE = 11.74e6


def lammps_one_core() -> float | None:
    """LAMMPS particle-steps/s on one core: the engine benchmark's shear of its 4,000-disk
    dense packing (made and cached by benchmarks/bench_engine.py), 300 steps after 50; None
    without LAMMPS."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import bench_engine as E

    if E.lammps_module() is None:
        return None
    snap = E.make_packing(4000, 1, None, print)
    from voidfabric.dem import Material

    lm = E.run_lammps_shear(snap, Material(friction=0.5), rate=10.0, dt=E.DEFAULT_DT,
                            steps=300, warmup=50, thickness=None, threads=1)
    return float(lm["particle_steps_per_s"])


def machine() -> dict:
    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__, "numba": numba.__version__,
            "numba_threads": numba.get_num_threads(),
            "load_average_1min": round(os.getloadavg()[0], 2)}


def write_dump(path: str, frames: int, n: int, seed: int = 0) -> None:
    """A LAMMPS-style dump of ``frames`` frames (20 distinct ones, cycled), %.17g numbers."""
    pos, radii, cell, _ = dense_packing(n, seed=seed)
    rng = np.random.default_rng(seed + 1)
    side = float(cell[0, 0])
    ids = rng.permutation(n) + 1
    texts = []
    for _k in range(min(20, frames)):
        p = (pos + rng.normal(0, 1e-3 * RMIN, pos.shape)) % side
        v = rng.normal(0, 1e-3, pos.shape)
        rows = np.column_stack([p, np.zeros(n), radii, v])
        body = "\n".join(f"{i} 1 " + " ".join(repr(float(x)) for x in r)
                         for i, r in zip(ids, rows, strict=True))
        texts.append(body + "\n")
    with open(path, "w") as fh:
        for k in range(frames):
            if k == 0:
                fh.write("ITEM: UNITS\nsi\n")
            fh.write(f"ITEM: TIME\n{k * 1e-4!r}\nITEM: TIMESTEP\n{k * 100}\n"
                     f"ITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS pp pp pp\n"
                     f"0.0 {side!r}\n0.0 {side!r}\n-0.5 0.5\n"
                     "ITEM: ATOMS id type x y z radius vx vy\n")
            fh.write(texts[k % len(texts)])


def _stage_pass(dump: str, frames: int) -> dict:
    """Per-stage times (ms per frame, wall and thread CPU) of the first ``frames`` frames, in
    this process, stage by stage as ``describe_trajectory`` runs them: parse (read +
    Snapshot), plausibility before (radii, coincident centres), tessellation, plausibility
    after (overlaps among neighbours), descriptors, series row."""
    from voidfabric.fabric import describe_tessellation
    from voidfabric.fabric import plausibility as P
    from voidfabric.fabric.tessellation import _tessellate_snapshot
    from voidfabric.io.lammps import DumpReader
    from voidfabric.io.trajectory import frame_row

    names = ("parse", "check_before", "tessellation", "check_overlaps", "descriptors", "row")
    wall = dict.fromkeys(names, 0.0)
    cpu = dict.fromkeys(names, 0.0)
    k = 0
    with DumpReader(dump) as rd:
        while k < frames:
            marks = [(time.perf_counter(), time.thread_time())]
            snap = rd.read()
            if snap is None:
                break
            marks.append((time.perf_counter(), time.thread_time()))
            ids = snap.metadata["ids"]
            P.check_before(snap.positions, snap.radii, snap.cell, snap.source, ids)
            marks.append((time.perf_counter(), time.thread_time()))
            t = _tessellate_snapshot(snap, "fast")
            marks.append((time.perf_counter(), time.thread_time()))
            P.check_overlaps(t, snap.source, ids)
            marks.append((time.perf_counter(), time.thread_time()))
            d = describe_tessellation(t)
            marks.append((time.perf_counter(), time.thread_time()))
            frame_row(snap, d, k)
            marks.append((time.perf_counter(), time.thread_time()))
            for q, name in enumerate(names):
                wall[name] += marks[q + 1][0] - marks[q][0]
                cpu[name] += marks[q + 1][1] - marks[q][1]
            k += 1
    return {"frames": k, "ms_per_frame": {n: 1e3 * wall[n] / k for n in names},
            "cpu_ms_per_frame": {n: 1e3 * cpu[n] / k for n in names}}


def bench_trajectory(frames: int, n: int, workers: list[int | None], seed: int,
                     stage_frames: int) -> dict:
    """End-to-end timings of describe_trajectory on a generated dump (s, ms per frame), and
    a per-stage breakdown on its first ``stage_frames`` frames."""
    import tempfile

    import voidfabric as vf
    from voidfabric.parallel import available_cpus

    out: dict = {"frames": frames, "particles": n, "available_cpus": available_cpus()}
    with tempfile.TemporaryDirectory(prefix="vf-bench-") as tmp:
        dump = os.path.join(tmp, "traj.lammpstrj")
        t0 = time.perf_counter()
        write_dump(dump, frames, n, seed)
        out["write_s"] = time.perf_counter() - t0
        out["dump_mb"] = os.path.getsize(dump) / 1e6
        small = os.path.join(tmp, "warm.lammpstrj")  # warm-up: compiled kernels loaded
        write_dump(small, 3, n, seed)
        vf.describe_trajectory(small, workers=1)
        with open(dump, "rb") as fh:  # page cache: every run reads from memory
            while fh.read(1 << 24):
                pass
        out["load_before"] = round(os.getloadavg()[0], 2)
        out["stages"] = _stage_pass(dump, min(stage_frames, frames))
        t0 = time.perf_counter()
        c0 = time.process_time()
        k = sum(1 for _ in vf.iter_snapshots(dump))
        out["parse_ms_per_frame"] = 1e3 * (time.perf_counter() - t0) / k
        out["parse_cpu_ms_per_frame"] = 1e3 * (time.process_time() - c0) / k
        for w in workers:
            t0 = time.perf_counter()
            c0 = time.process_time()
            series = vf.describe_trajectory(dump, workers=w)
            wall = time.perf_counter() - t0
            assert len(series) == frames
            out[f"workers_{w}"] = {"wall_s": wall, "ms_per_frame": 1e3 * wall / frames,
                                   "frames_per_s": frames / wall,
                                   "main_cpu_s": time.process_time() - c0,
                                   "load_after": round(os.getloadavg()[0], 2)}
    return out


def _workers_arg(text: str) -> int | None:
    return None if text == "default" else int(text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trajectory", action="store_true",
                    help="time describe_trajectory on a generated multi-frame dump")
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--particles", type=int, default=4000)
    ap.add_argument("--workers", type=_workers_arg, nargs="+", default=[None, 1],
                    help="describe_trajectory worker counts to time ('default': workers=None, "
                         "the default settings)")
    ap.add_argument("--stage-frames", type=int, default=200,
                    help="frames of the per-stage breakdown (one process)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 4000, 16000, 64000])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--threads", type=int, default=1,
                    help="also time the tessellation split between this many threads")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--qhull-max", type=int, default=100_000,
                    help="largest N timed with qhull alone")
    ap.add_argument("--qroute-max", type=int, default=16_000,
                    help="largest N timed with the whole qhull route (its fans are Python)")
    ap.add_argument("--lammps", action="store_true",
                    help="also measure LAMMPS on one core (the engine benchmark's 4,000-disk "
                         "shear) and print the goals scaled by it")
    ap.add_argument("--pyvoro-max", type=int, default=16000,
                    help="largest N timed with pyvoro (it is slow), when pyvoro is installed")
    args = ap.parse_args(argv)
    numba.set_num_threads(1)
    if args.trajectory:
        res = bench_trajectory(args.frames, args.particles, args.workers, args.seed,
                               args.stage_frames)
        info = machine()
        if args.json:
            print(json.dumps({"machine": info, "trajectory": res}, indent=1))
            return 0
        print("machine: " + ", ".join(f"{k}={v}" for k, v in info.items()))
        print(f"trajectory: {res['frames']} frames x {res['particles']} disks, dump "
              f"{res['dump_mb']:.0f} MB (%.17g), written in {res['write_s']:.1f} s; "
              f"{res['available_cpus']} CPU(s) available; load average before "
              f"{res['load_before']}")
        st = res["stages"]
        print(f"  stages, one process, first {st['frames']} frames (ms/frame, wall / cpu):")
        for name, ms in st["ms_per_frame"].items():
            print(f"    {name:<15} {ms:7.2f} / {st['cpu_ms_per_frame'][name]:6.2f}")
        print(f"    {'total':<15} {sum(st['ms_per_frame'].values()):7.2f} / "
              f"{sum(st['cpu_ms_per_frame'].values()):6.2f}")
        print(f"  parsing alone (iter_snapshots): {res['parse_ms_per_frame']:.2f} ms/frame "
              f"(cpu {res['parse_cpu_ms_per_frame']:.2f})")
        for w in args.workers:
            r = res[f"workers_{w}"]
            label = "default (workers=None)" if w is None else f"workers={w}"
            print(f"  describe_trajectory, {label}: {r['wall_s']:.2f} s, "
                  f"{r['ms_per_frame']:.2f} ms/frame, {r['frames_per_s']:.1f} frames/s "
                  f"(load average after {r['load_after']})")
        return 0
    rows = []
    for n in args.sizes:
        rows.append(bench_one(n, args.seed, args.repeats, args.pyvoro_max, args.threads,
                              args.qhull_max, args.qroute_max))
        if not args.json:
            print(f"  N={n}: done", file=sys.stderr)
    info = machine()
    if args.json:
        print(json.dumps({"machine": info, "results": rows}, indent=1))
        return 0
    print("machine: " + ", ".join(f"{k}={v}" for k, v in info.items()))
    print("dense packings: radii U(0.15, 0.45) mm, packing fraction 0.80, square periodic cell;"
          " times = min of repeats after warm-up, one core, ms; (cpu) = min thread CPU time")
    hdr = (f"{'N':>8} {'tess':>8} {'desc':>7} {'describe':>9} {'(cpu)':>8} {'us/part':>8}"
           f" {'2 thr':>8} {'checked':>8} {'chk 2thr':>8} {'MB peak':>8} {'B/part':>7} {'qhull':>8}"
           f" {'q/desc':>7} {'qroute':>8} {'qr/desc':>8} {'pyvoro':>8} {'pv/desc':>8}"
           f" {'ovl_max':>8}")
    print(hdr)

    def opt(v, spec: str, width: int) -> str:
        return f"{v:{width}{spec}}" if v is not None else f"{'n/a':>{width}}"

    for r in rows:
        print(f"{r['n']:>8} {r['tessellation_ms']:8.2f} {r['descriptors_ms']:7.2f}"
              f" {r['describe_ms']:9.2f} {r['describe_cpu_ms']:8.2f} {r['us_per_particle']:8.3f}"
              f" {opt(r['describe_threads_ms'], '.2f', 8)} {r['checked_ms']:8.2f}"
              f" {opt(r['checked_threads_ms'], '.2f', 8)} {r['peak_bytes'] / 1e6:8.1f}"
              f" {r['bytes_per_particle']:7.0f} {opt(r['qhull_alone_ms'], '.2f', 8)}"
              f" {opt(r['qhull_alone_over_describe'], '.1f', 7)}"
              f" {opt(r['qhull_route_ms'], '.1f', 8)}"
              f" {opt(r['qhull_route_over_describe'], '.1f', 8)}"
              f" {opt(r['pyvoro_ms'], '.1f', 8)} {opt(r['pyvoro_over_describe'], '.1f', 8)}"
              f" {r['max_overlap_rel']:8.3f}")
    print("(2 thr: describe with the tessellation split between --threads threads; checked: "
          "the whole describe() call with its input checks, one core and (chk 2thr) "
          "--threads threads; MB peak: numpy/Python memory allocated during one describe, "
          "tracemalloc)")
    if args.lammps:
        lam = lammps_one_core()
        if lam is None:
            print("LAMMPS: not installed (pip install lammps mpich); goals not scaled")
        else:
            f = LAMMPS_REFERENCE / lam
            print(f"LAMMPS one core here: {lam / 1e6:.2f} M particle-steps/s (reference machine "
                  f"{LAMMPS_REFERENCE / 1e6:.2f} M): goals scaled by {f:.2f}: "
                  f"100,000 disks < {75 * f:.0f} ms, 1,000,000 disks < {1000 * f:.0f} ms")
    for r in rows:
        if r["threads"] > 1:
            print(f"N={r['n']}: tessellation with {r['threads']} threads "
                  f"{r['tessellation_threads_ms']:.2f} ms (one thread {r['tessellation_ms']:.2f}:"
                  f" {r['tessellation_ms'] / r['tessellation_threads_ms']:.2f}x), same cells: "
                  f"{r['same_cells_with_threads']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
