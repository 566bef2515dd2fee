"""``voidfabric export-vtk FILE|RUN``: particles with their fabric, power cells and the periodic
cell outline for ParaView, with ``.pvd`` time series for runs and trajectories.

For each frame (a run's snapshots, every frame of a trajectory, or the one packing of a file):
``LABEL.vtp`` (particles: radius, id, e_d, theta_d, e_L, cell_area, director, velocities and
contact forces where present), ``LABEL_cells.vtp`` (power cells as polygons) and
``LABEL_box.vtp`` (the cell outline); and ``snapshots.pvd``, ``cells.pvd``, ``box.pvd``
indexing them by time (s; the timestep where a dump has no time, the frame index otherwise).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import click

from ..errors import ConfigError, DataError

__all__ = ["export_vtk"]


def _frames(src: Path, fmt: str | None, cell: Any, plane: str | None, sort_by_id: bool,
            all_frames: bool):
    """(label, time, snapshot) of every frame to export."""
    if src.is_dir():
        from ..store import load_run

        run = load_run(src)
        for ref in run.snapshots:
            yield ref.label, float(ref.t), ref.load()
        return
    from ..io import iter_snapshots, read_snapshot

    opts: dict[str, Any] = {}
    if plane is not None:
        opts["plane"] = plane
    if sort_by_id:
        opts["sort_by_id"] = True
    cell = list(cell) if cell else None
    stem = src.name.split(".")[0] or "frame"
    if not all_frames:
        snap = read_snapshot(src, format=fmt, cell=cell, **opts)
        yield stem, _time(snap, 0), snap
        return
    for k, snap in enumerate(iter_snapshots(src, fmt, cell=cell, **opts)):
        yield f"{stem}_{k:06d}", _time(snap, k), snap


def _time(snap: Any, k: int) -> float:
    meta = snap.metadata
    if meta.get("time") is not None:
        return float(meta["time"])
    if meta.get("timestep") is not None:
        return float(meta["timestep"])
    return float(k)


@click.command("export-vtk")
@click.argument("source", metavar="FILE|RUN", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path),
              help="Output folder (default RUN/vtk, or FILE's folder/NAME_vtk).")
@click.option("--format", "fmt", default=None, metavar="FORMAT",
              help="Input format of FILE (default: from the file).")
@click.option("--cell", nargs=4, type=float, default=None, metavar="H11 H12 H21 H22",
              help="Cell matrix H row by row (m), for files without one.")
@click.option("--plane", default=None, metavar="xy|xz|yz",
              help="Plane of a 3D-coordinate file to analyse.")
@click.option("--sort-by-id", "sort_by_id", is_flag=True,
              help="Order the particles by their ids instead of the file's order.")
@click.option("--all-frames/--first-frame", "all_frames", default=True,
              help="For a trajectory file: every frame (default) or the first only.")
@click.option("--fabric/--no-fabric", "fabric", default=True,
              help="Describe each frame (e_d, theta_d, e_L, power cells); default on.")
def export_vtk(source: Path, out: Path | None, fmt: str | None, cell: Any, plane: str | None,
               sort_by_id: bool, all_frames: bool, fabric: bool) -> None:
    """Export FILE (a snapshot or a trajectory) or a RUN folder's snapshots for ParaView."""
    from ..fabric import describe
    from ..io.vtk import export_frame, write_pvd
    from .describe import one_line_warnings

    one_line_warnings()
    if not source.exists():
        raise DataError(f"{source}: no such file or run folder")
    if source.is_dir() and (fmt or cell or plane):
        raise ConfigError("--format, --cell and --plane apply to files, not run folders")
    if out is not None:
        dest = out
    elif source.is_dir():
        dest = source / "vtk"
    else:
        dest = source.parent / f"{source.name.split('.')[0]}_vtk"
    try:
        dest.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DataError(f"{dest}: cannot create the output folder "
                        f"({exc.strerror or exc})") from None
    series: dict[str, list[tuple[float, str]]] = {"particles": [], "cells": [], "box": []}
    skipped = []
    for label, t, snap in _frames(source, fmt, cell, plane, sort_by_id, all_frames):
        d = None
        if fabric:
            try:
                d = describe(snap)
            except DataError as exc:  # keep the particles; say why the fabric is missing
                skipped.append(f"{label}: {exc}")
        names = export_frame(snap, dest, label, d)
        for kind, name in names.items():
            series[kind].append((t if math.isfinite(t) else 0.0, name))
    if not series["particles"]:
        raise DataError(f"{source}: no snapshots to export")
    write_pvd(series["particles"], dest / "snapshots.pvd")
    write_pvd(series["box"], dest / "box.pvd")
    if series["cells"]:
        write_pvd(series["cells"], dest / "cells.pvd")
    n = len(series["particles"])
    click.echo(f"voidfabric: {n} snapshot(s) -> {dest} (open snapshots.pvd"
               + (", cells.pvd" if series["cells"] else "") + " and box.pvd in ParaView)")
    for line in skipped:
        click.echo(f"voidfabric: no fabric for {line}", err=True)
