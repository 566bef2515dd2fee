"""``voidfabric describe``, ``trajectory``, ``plot-cells`` and ``plot-rtheta``: the fabric of
one snapshot file, or of every frame of a trajectory.

User errors (a missing or malformed file, an unknown format or method, a particle index out of
range, an output that cannot be written) raise :class:`voidfabric.errors.DataError` or
:class:`voidfabric.errors.ConfigError`; the top-level ``main()`` prints them as one line and
exits with status 2.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import click
import numpy as np

from .._json import to_plain
from ..errors import ConfigError, DataError

METHODS = ("fast", "qhull")


def one_line_warnings() -> None:
    """Show the readers' warnings (precision, boundaries) as one line each on stderr."""
    import warnings

    def _show(message, category, filename, lineno, file=None, line=None):  # noqa: ARG001
        click.echo(f"voidfabric: warning: {message}", err=True)

    warnings.showwarning = _show

_FORMAT_HELP = ("Input format: json, text, npz, lammps (dumps), lammps-data (write_data "
                "files), gsd, yade, vtk or hdf5 (a run's snapshot files; default: from the "
                "file, compressed files too).")
_CELL_HELP = ("Cell matrix H row by row, in m (columns of H are the lattice vectors); "
              "replaces the file's cell; needed for Yade exports without a cell header.")


def _remember(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
    ctx.meta[f"voidfabric.{param.name}"] = value
    return value


def _extra(name: str, default: Any = None) -> Any:
    """A shared option kept out of the commands' signatures (see :func:`_input_options`)."""
    ctx = click.get_current_context(silent=True)
    return default if ctx is None else ctx.meta.get(f"voidfabric.{name}", default)


def _input_options(func: Any, *, frame: bool = True) -> Any:
    """The options shared by the commands: format, cell, frame (``frame=False``: none, the
    command reads every frame), plane, ids, method, and (kept in the context, read by
    :func:`_load`) the LAMMPS atom style and the plausibility switch."""
    func = click.option("--skip-checks", "skip_checks", is_flag=True, expose_value=False,
                        callback=_remember,
                        help="Skip the plausibility checks (overlaps, radii against the "
                             "cell): describe the packing exactly as given.")(func)
    func = click.option("--atom-style", "atom_style", default=None, expose_value=False,
                        callback=_remember, metavar="STYLE",
                        help="Atom style of a LAMMPS data file whose Atoms section does not "
                             "say it, e.g. 'sphere' or 'hybrid sphere dipole'.")(func)
    func = click.option("--sort-by-id", "sort_by_id", is_flag=True,
                        help="Order the particles by their ids (LAMMPS id, Yade body id) "
                             "instead of the file's order.")(func)
    func = click.option("--plane", default=None, metavar="xy|xz|yz",
                        help="Plane of a 3D-coordinate file (LAMMPS, Yade) to analyse; "
                             "needed when the third coordinate varies.")(func)
    func = click.option("--method", default="fast", show_default=True, metavar="fast|qhull",
                        help="Tessellation route: the compiled kernel or scipy's qhull "
                             "reference.")(func)
    if frame:
        func = click.option("--frame", type=int, default=None, metavar="K",
                            help="Frame of a multi-frame LAMMPS dump or GSD file (0 = first, "
                                 "-1 = last).")(func)
    func = click.option("--cell", nargs=4, type=float, default=None,
                        metavar="H11 H12 H21 H22", help=_CELL_HELP)(func)
    func = click.option("--format", "fmt", default=None, metavar="FORMAT",
                        help=_FORMAT_HELP)(func)
    return click.argument("file", type=click.Path(path_type=Path, dir_okay=True))(func)


def _read_opts(plane: str | None, sort_by_id: bool) -> dict[str, Any]:
    opts: dict[str, Any] = {}
    if plane is not None:
        opts["plane"] = plane
    if sort_by_id:
        opts["sort_by_id"] = True
    return opts


def _load(file: Path, fmt: str | None, cell: tuple[float, ...] | None, frame: int | None,
          method: str, plane: str | None = None, sort_by_id: bool = False
          ) -> tuple[Any, Any, dict[str, float]]:
    """Read ``file`` and describe it; return (snapshot, description, timings in s)."""
    from ..fabric import describe
    from ..io import detect_format, read_snapshot

    if method not in METHODS:
        raise ConfigError(f"--method {method!r} is unknown; choose one of: "
                          f"{', '.join(METHODS)}")
    opts = _read_opts(plane, sort_by_id)
    atom_style = _extra("atom_style")
    if atom_style is not None:
        opts["atom_style"] = atom_style
    if frame is not None:
        opts["frame"] = frame
    if frame is not None and detect_format(file, fmt) not in ("lammps", "gsd"):
        raise ConfigError(f"--frame applies to LAMMPS dumps and GSD files only; {file} is "
                          f"{detect_format(file, fmt)}")
    t0 = time.perf_counter()
    snap = read_snapshot(file, format=fmt, cell=list(cell) if cell else None, **opts)
    t1 = time.perf_counter()
    d = describe(snap, method=method, check=not _extra("skip_checks", False))
    t2 = time.perf_counter()
    timings = {"read": t1 - t0, "describe": t2 - t1}
    for key in ("tessellation", "descriptors"):
        if key in getattr(d, "timings", {}):
            timings[key] = float(d.timings[key])
    return snap, d, timings


def _ms(seconds: float) -> str:
    return f"{1e3 * seconds:.1f} ms" if seconds < 10 else f"{seconds:.2f} s"


def _deg(angle: float) -> str:
    return f"{math.degrees(angle):.2f} deg" if math.isfinite(angle) else "undefined"


def _ids(snap: Any) -> np.ndarray | None:
    ids = snap.metadata.get("ids") if isinstance(snap.metadata, dict) else None
    return None if ids is None else np.asarray(ids, dtype=np.int64)


def _write_per_particle(path: Path, snap: Any, d: Any) -> None:
    """Per-particle descriptors with the input ids, in the snapshot's order: CSV (NaN as
    ``nan``), JSON (NaN as null) or HDF5 (one dataset per column, with units). Written to a
    hidden file beside ``path`` and renamed onto it when complete: a failure leaves nothing."""
    from .._safefs import staged_file

    with staged_file(path, "the per-particle table") as tmp:
        _write_per_particle_to(tmp, path.suffix.lower(), path, snap, d)


def _write_per_particle_to(tmp: Path, ext: str, path: Path, snap: Any, d: Any) -> None:
    """:func:`_write_per_particle` into ``tmp`` in the format of ``ext`` (messages name
    ``path``)."""
    if ext in (".h5", ".hdf5", ".json"):
        from ..io.trajectory import PARTICLE_FIELDS, particle_arrays

        arrays = particle_arrays(snap, d)
        try:
            if ext == ".json":
                doc = {k: [None if not math.isfinite(float(v)) else
                           (int(v) if k == "ids" else float(v)) for v in a]
                       for k, a in arrays.items()}
                doc["units"] = PARTICLE_FIELDS
                tmp.write_text(json.dumps(doc, allow_nan=False) + "\n", encoding="utf-8")
            else:
                import h5py

                with h5py.File(tmp, "w") as f:
                    for k, a in arrays.items():
                        f.create_dataset(k, data=a).attrs["units"] = PARTICLE_FIELDS[k]
        except OSError as exc:
            raise DataError(f"{path}: cannot write the per-particle table "
                            f"({exc.strerror or exc})") from None
        return
    ids = _ids(snap)
    cols = {
        "index": np.arange(d.n),
        "id": ids if ids is not None else np.arange(d.n),
        "x_m": snap.positions[:, 0],
        "y_m": snap.positions[:, 1],
        "radius_m": snap.radii,
        "cell_area_m2": d.cell_areas,
        "e_L": d.e_L,
        "e_d": d.e_d,
        "theta_d_rad": d.theta_d,
        "theta_d_deg": np.degrees(d.theta_d),
    }
    lines = [",".join(cols)]
    table = np.column_stack([np.asarray(v, dtype=float) for v in cols.values()])
    for row in table:
        cells = [str(int(row[0])), str(int(row[1]))] + [
            repr(float(v)) if math.isfinite(v) else "nan" for v in row[2:]]
        lines.append(",".join(cells))
    try:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    except OSError as exc:
        raise DataError(f"{path}: cannot write the per-particle table "
                        f"({exc.strerror or exc})") from None


@click.command("describe")
@_input_options
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object (per-particle lists in input order, NaN as null).")
@click.option("--per-particle", "per_particle", type=click.Path(path_type=Path), default=None,
              metavar="OUT.csv|.json|.h5",
              help="Also write the per-particle descriptors with the input ids (file order "
                   "unless --sort-by-id).")
def describe(file: Path, fmt: str | None, cell: tuple[float, ...] | None, frame: int | None,
             method: str, plane: str | None, sort_by_id: bool, as_json: bool,
             per_particle: Path | None) -> None:
    """Particle-void descriptors of the packing in FILE.

    Prints N, the void ratio, E_d, the signed A_d, Theta_d (rad and degrees) and the time
    taken. With --json, prints one JSON object with keys n_particles, void_ratio, E_d, A_d,
    Theta_d, e_d, theta_d, e_L, ids (and a few more). Every frame of a trajectory:
    ``voidfabric trajectory``.
    """
    one_line_warnings()
    snap, d, timings = _load(file, fmt, cell, frame, method, plane, sort_by_id)
    if per_particle is not None:
        _write_per_particle(per_particle, snap, d)
    if as_json:
        doc: dict[str, Any] = {"file": str(file), "method": method}
        doc.update(d.to_dict(per_particle=True))
        ids = _ids(snap)
        doc["ids"] = ids.tolist() if ids is not None else None
        doc["Theta_d_deg"] = math.degrees(d.Theta_d)
        doc["time_s"] = timings
        click.echo(json.dumps(to_plain(doc), allow_nan=False))
        return
    fabric_time = timings.get("tessellation", timings["describe"])
    rows = [
        ("file", f"{file}"),
        ("particles", f"N = {d.n}"),
        ("void ratio", f"e = {d.void_ratio:.6g}"),
        ("E_d", f"{d.E_d:.6g}  (mean cell shape factor)"),
        ("A_d", f"{d.A_d:+.6g}  (|A_d| = {d.abs_A_d:.6g})"),
        ("Theta_d", f"{d.Theta_d:.6g} rad = {_deg(d.Theta_d)}" if math.isfinite(d.Theta_d)
         else "undefined (no particle has a defined theta_d)"),
        ("e_L", f"mean {d.e_L_mean:.6g}, std {d.e_L_std:.6g}"),
        ("time", f"read {_ms(timings['read'])}, tessellation {_ms(fabric_time)}, "
                 f"descriptors {_ms(timings.get('descriptors', 0.0))} ({method})"),
    ]
    if per_particle is not None:
        rows.append(("per particle", str(per_particle)))
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        click.echo(f"{key:<{width}}  {value}")


def _trajectory_inputs(func: Any) -> Any:
    return _input_options(func, frame=False)


@click.command("trajectory")
@_trajectory_inputs
@click.option("--out", "out", type=click.Path(path_type=Path), required=True,
              metavar="SERIES.csv|.h5", help="The series file: one row per frame.")
@click.option("--with-particles", "with_particles", is_flag=True,
              help="With an .h5 --out: also the per-particle arrays of every frame.")
@click.option("--jobs", "-j", "workers", type=click.IntRange(min=1), default=None,
              metavar="N", help="Processes describing frames (default: the idle CPUs, for "
                                "an uncompressed LAMMPS dump; else 1).")
@click.option("--resume", is_flag=True,
              help="Write into --out as the frames come and continue an interrupted one "
                   "(frames already written are skipped); without it --out appears only "
                   "once complete.")
@click.option("--progress/--no-progress", "show_progress", default=None,
              help="Progress bar (default: on a terminal).")
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object: file, out, frames, wall_s.")
def trajectory(file: Path, fmt: str | None, cell: tuple[float, ...] | None, method: str,
               plane: str | None, sort_by_id: bool, out: Path, with_particles: bool,
               workers: int | None, resume: bool, show_progress: bool | None,
               as_json: bool) -> None:
    """Describe every frame of the trajectory FILE (a LAMMPS dump, a GSD file or any snapshot
    file): one row per frame (timestep, time, N, e, E_d, A_d, Theta_d, mean e_L, Z) to --out.
    """
    import sys

    from ..io.trajectory import describe_trajectory

    one_line_warnings()
    if method not in METHODS:
        raise ConfigError(f"--method {method!r} is unknown; choose one of: "
                          f"{', '.join(METHODS)}")
    if with_particles and out.suffix.lower() not in (".h5", ".hdf5"):
        raise ConfigError(f"--with-particles needs an .h5 --out, got {out}")
    show = sys.stderr.isatty() if show_progress is None else show_progress
    t0 = time.perf_counter()
    series = describe_trajectory(file, out, format=fmt, cell=list(cell) if cell else None,
                                 plane=plane, sort_by_id=sort_by_id, method=method,
                                 check=not _extra("skip_checks", False),
                                 per_particle=with_particles, workers=workers, resume=resume,
                                 progress=show)
    wall = time.perf_counter() - t0
    n = len(series)
    if as_json:
        click.echo(json.dumps({"file": str(file), "out": str(out), "frames": n,
                               "wall_s": wall}, allow_nan=False))
        return
    click.echo(f"{file}: {n} frame(s) described -> {out}  ({_ms(wall)}"
               + (f", {1e3 * wall / n:.1f} ms per frame" if n else "") + ")")


def _save(fig: Any, out: Path, dpi: int) -> None:
    supported = fig.canvas.get_supported_filetypes()
    ext = out.suffix.lower().lstrip(".")
    if ext not in supported:
        raise ConfigError(f"{out}: unsupported figure type {ext or '(none)'!r}; use one of: "
                          f"{', '.join(sorted(supported))}")
    try:
        fig.savefig(out, dpi=dpi, bbox_inches="tight")
    except OSError as exc:
        raise DataError(f"{out}: cannot write the figure ({exc.strerror or exc})") from None


_OUT = click.option("-o", "--output", "out", type=click.Path(path_type=Path), required=True,
                    metavar="OUT.png", help="Figure file (png, pdf, svg, ...).")
_DPI = click.option("--dpi", type=int, default=300, show_default=True,
                    help="Resolution of raster figures.")


@click.command("plot-cells")
@_input_options
@_OUT
@_DPI
@click.option("--color-by", default="e_d", show_default=True, metavar="e_d|e_L|none",
              help="Colour the cells by their shape factor, their local void ratio, or not.")
@click.option("--images/--clip", "images", default=False,
              help="--images: whole cells around their own centres with faded periodic "
                   "images; --clip (default): cells and their images clipped to the cell.")
def plot_cells(file: Path, fmt: str | None, cell: tuple[float, ...] | None, frame: int | None,
               method: str, plane: str | None, sort_by_id: bool, out: Path, dpi: int,
               color_by: str, images: bool) -> None:
    """Draw the tessellated packing of FILE: disks, power cells, theta_d bars."""
    from ..plots.fabric import plot_cells as _plot

    if color_by not in ("e_d", "e_L", "none"):
        raise ConfigError(f"--color-by {color_by!r} is unknown; choose e_d, e_L or none")
    _, d, _ = _load(file, fmt, cell, frame, method, plane, sort_by_id)
    fig = _plot(d, color_by=color_by, periodic="images" if images else "clip")
    _save(fig, out, dpi)
    click.echo(f"wrote {out}")


@click.command("plot-rtheta")
@_input_options
@click.option("--particle", "-p", "particle", type=int, required=True, metavar="I",
              help="Particle index (0-based, in the file's order, or by id with "
                   "--sort-by-id).")
@_OUT
@_DPI
@click.option("--kind", default="both", show_default=True, metavar="both|polar|cartesian",
              help="Panels to draw.")
def plot_rtheta(file: Path, fmt: str | None, cell: tuple[float, ...] | None, frame: int | None,
                method: str, plane: str | None, sort_by_id: bool, particle: int, out: Path,
                dpi: int, kind: str) -> None:
    """Draw r(theta) of the cell of one particle of FILE with its second-harmonic fit."""
    from ..plots.fabric import plot_rtheta as _plot

    if kind not in ("both", "polar", "cartesian"):
        raise ConfigError(f"--kind {kind!r} is unknown; choose both, polar or cartesian")
    _, d, _ = _load(file, fmt, cell, frame, method, plane, sort_by_id)
    if not 0 <= particle < d.n:
        raise ConfigError(f"--particle {particle} is out of range: {file} has {d.n} "
                          f"particles (0..{d.n - 1})")
    fig = _plot(d, particle, kind=kind)
    _save(fig, out, dpi)
    click.echo(f"wrote {out}")
