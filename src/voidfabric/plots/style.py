"""One style for every voidfabric figure: sizes, fonts, colours, axis labels, saving.

Figures are sized for a journal page (single column 3.5 in, double column 7.2 in), drawn with
matplotlib's object API (no pyplot state: every function returns a new Figure), labelled with
units (stresses in kPa, strains in %), and saved as PNG (300 dpi) and PDF.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import multiprocessing
import os
import sys
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib as mpl
from matplotlib.colors import Colormap
from matplotlib.figure import Figure

__all__ = [
    "COLORS",
    "DOUBLE",
    "LABELS",
    "SINGLE",
    "cycle_cmap",
    "layout_problems",
    "legend_below",
    "new_figure",
    "panel_title",
    "place_labels",
    "run_color",
    "sample_marker",
    "save_figure",
    "save_figures",
    "style",
]

SINGLE = 3.5  #: single-column width (in)
DOUBLE = 7.2  #: double-column width (in)

RC: dict[str, Any] = {
    "font.size": 8.5,
    "axes.labelsize": 8.5,
    "axes.titlesize": 8.5,
    "xtick.labelsize": 7.5,
    "ytick.labelsize": 7.5,
    "legend.fontsize": 7,
    "figure.titlesize": 9,
    "legend.frameon": False,
    "axes.linewidth": 0.7,
    "lines.linewidth": 1.0,
    "lines.markersize": 4,
    "xtick.direction": "in",
    "ytick.direction": "in",
    "xtick.top": True,
    "ytick.right": True,
    "xtick.major.width": 0.6,
    "ytick.major.width": 0.6,
    "savefig.dpi": 300,
    "savefig.bbox": "tight",
    "savefig.pad_inches": 0.03,
    "figure.dpi": 100,
    "mathtext.fontset": "dejavusans",
    "pdf.fonttype": 42,
    "axes.prop_cycle": mpl.cycler(color=[
        "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000",
        "#F0E442", "#999999"]),
}

#: named colours (colour-blind safe, Okabe-Ito)
COLORS: dict[str, str] = {
    "pre": "#9a9a9a", "flow": "#0072B2", "hardening": "#D55E00", "jam": "#000000",
    "hsl": "#D55E00", "liq": "#CC79A7", "reversal": "#E69F00",
}

#: axis labels with units
LABELS: dict[str, str] = {
    "gamma": r"Shear strain, $\gamma$ (%)",
    "tau": r"Shear stress, $\tau$ (kPa)",
    "sigma_v": r"Vertical effective stress, $\sigma'_v$ (kPa)",
    "Z": r"Coordination number, $Z$ (–)",
    "E_d": r"$E_d$ (–)",
    "A_d": r"$A_d$ (–)",
    "abs_A_d": r"$|A_d|$ (–)",
    "N": r"Number of cycles, $N$",
    "N_post": r"Cycles after initial liquefaction, $N - N_L$",
    "x": r"$e_d / E_d$ (–)",
    "density": r"Probability density (–)",
    "gamma_0": r"Flow strain, $\gamma_0$ (%)",
    "abs_A_d_unl": r"$|A_d|$ at unloading (–)",
    "cycle_fraction": r"Time within the cycle, $t / T$ (–)",
}


def style() -> contextlib.AbstractContextManager:
    """A context manager applying the voidfabric rcParams (and the Agg-safe defaults)."""
    return mpl.rc_context(RC)


def new_figure(width: float = SINGLE, height: float = 2.6, nrows: int = 1, ncols: int = 1,
               **kwargs: Any) -> tuple[Figure, Any]:
    """A new Figure (not registered with pyplot) and its axes, in the voidfabric style.

    ``width`` and ``height`` in inches; extra keywords go to ``Figure.subplots``.
    """
    with style():
        fig = Figure(figsize=(width, height), layout="constrained")
        axes = fig.subplots(nrows, ncols, **kwargs)
    return fig, axes


@contextlib.contextmanager
def styled() -> Iterator[None]:
    """Draw inside the voidfabric style (use around axis calls that read rcParams)."""
    with style():
        yield


def save_figure(fig: Figure, stem: str | Path, formats: Sequence[str] = ("png", "pdf"),
                dpi: float | None = None) -> list[Path]:
    """Save ``fig`` as ``stem.png`` and ``stem.pdf`` (parent folders made); the paths.

    ``dpi`` overrides the style's 300 dpi of raster output (e.g. for quick previews).
    """
    import logging

    # fontTools warns about the DejaVu fonts' old 'head' timestamps when subsetting for PDF
    logging.getLogger("fontTools").setLevel(logging.ERROR)
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = _figure_paths(stem, formats)
    with style():
        for fmt, p in zip(formats, out, strict=True):
            # never through a link planted where the figure goes (O_NOFOLLOW: ELOOP)
            fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW, 0o666)
            with os.fdopen(fd, "wb") as fh:
                fig.savefig(fh, format=fmt, **({"dpi": dpi} if dpi else {}))
    return out


def _figure_paths(stem: Path, formats: Sequence[str]) -> list[Path]:
    """The files of figure ``stem``: ``stem.<format>`` for each format."""
    return [stem.with_suffix("." + fmt) for fmt in formats]


#: environment variable: ``2`` saves a report's figures with a helper process (default ``1``)
FIGURE_PROCESSES_ENV = "VOIDFABRIC_FIGURE_PROCESSES"


def _figure_processes(n_figures: int, processes: int | None) -> int:
    """How many processes save the figures: 1 unless asked for 2 (``processes`` or the
    environment variable), and 2 only where a helper process is available and useful (Linux,
    whose ``forkserver`` start method starts it cheaply; at least two CPUs for this process;
    at least two figures)."""
    if processes is None:
        raw = os.environ.get(FIGURE_PROCESSES_ENV, "").strip()
        processes = int(raw) if raw.isdigit() else 1
    from ..parallel import available_cpus

    cpus = available_cpus()
    if (processes < 2 or n_figures < 2 or cpus < 2 or not sys.platform.startswith("linux")
            or "forkserver" not in multiprocessing.get_all_start_methods()):
        return 1
    return 2


def _save_each(items: Sequence[tuple[str, Figure]], folder: Path, formats: Sequence[str],
               dpi: float | None, keep_going: bool
               ) -> tuple[dict[str, list[Path]], dict[str, str], OSError | None]:
    """Save ``items`` in order: (paths per stem, failure per stem, the OSError that stopped
    it). An OSError stops; another error stops too unless ``keep_going``."""
    done: dict[str, list[Path]] = {}
    failed: dict[str, str] = {}
    for stem, fig in items:
        try:
            done[stem] = save_figure(fig, folder / stem, formats, dpi)
        except OSError as exc:
            return done, failed, exc
        except Exception as exc:  # a figure that cannot be drawn
            failed[stem] = f"{type(exc).__name__}: {exc}"
            if not keep_going:
                break
    return done, failed, None


def _helper_pool() -> concurrent.futures.ProcessPoolExecutor:
    """One helper process from a ``forkserver`` (a clean interpreter that imports only this
    module: no state of the calling program is copied, and nothing of ``__main__`` is run)."""
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload([__name__])
    return concurrent.futures.ProcessPoolExecutor(max_workers=1, mp_context=ctx)


def save_figures(figs: Mapping[str, Figure], folder: str | Path,
                 formats: Sequence[str] = ("png", "pdf"), dpi: float | None = None,
                 processes: int | None = None, errors: dict[str, str] | None = None
                 ) -> dict[str, list[Path]]:
    """Save each figure as ``folder/stem.<format>`` (:func:`save_figure`); the paths per stem.

    Writing PNG and PDF files is most of a report's time (PDF font subsetting above all), and
    one figure does not depend on another. With ``processes=2`` (or the environment variable
    ``VOIDFABRIC_FIGURE_PROCESSES=2``), where it is available (Linux, two CPUs or more), a
    helper process (:class:`concurrent.futures.ProcessPoolExecutor` on a ``forkserver``)
    saves every other figure while this process saves the rest. The figures travel to the
    helper pickled, which costs time for the large ones (the tessellation), so the default is
    one process: measured on a busy 2-core machine the helper did not pay.

    A file that cannot be written raises ``OSError`` (with its file name), whichever process
    met it. A figure that fails to draw raises ``RuntimeError`` naming it; with ``errors``
    (a dict) it is recorded there instead (stem: message) and the other figures are saved.
    """
    folder = Path(folder)
    items = list(figs.items())
    keep_going = errors is not None
    theirs: list[tuple[str, Figure]] = []
    their_done: dict[str, list[Path]] = {}
    their_failed: dict[str, str] = {}
    their_oserr: OSError | None = None
    if _figure_processes(len(items), processes) < 2:
        done, failed, oserr = _save_each(items, folder, formats, dpi, keep_going)
    else:
        folder.mkdir(parents=True, exist_ok=True)
        theirs = items[1::2]
        with _helper_pool() as pool:
            future = pool.submit(_save_each, theirs, folder, tuple(formats), dpi, keep_going)
            done, failed, oserr = _save_each(items[0::2], folder, formats, dpi, keep_going)
            try:
                their_done, their_failed, their_oserr = future.result()
            except concurrent.futures.BrokenExecutor as exc:
                raise RuntimeError("the process saving the figures "
                                   f"{', '.join(stem for stem, _ in theirs)} ended: {exc}"
                                   ) from exc
        done.update(their_done)
    for err in (oserr, their_oserr):
        if err is not None:
            raise err
    failed.update(their_failed)
    if failed and errors is None:
        stem = next(s for s, _ in items if s in failed)
        raise RuntimeError(f"figure {stem}: {failed[stem]}")
    if errors is not None:
        errors.update({s: failed[s] for s, _ in items if s in failed})
    return {stem: done[stem] for stem, _ in items if stem in done}


def legend_below(ax: Any, ncols: int = 2, **kwargs: Any) -> Any:
    """A legend under the axes, which constrained layout makes room for.

    The only subplot of a figure gets a figure legend placed just below its x-axis label
    (``loc="outside lower center"``, no empty band whatever the height of the tick labels);
    an axes in a grid gets one anchored under it at a fixed fraction of its height.
    """
    spec = ax.get_subplotspec()
    grid = spec.get_gridspec() if spec is not None else None
    if grid is not None and grid.nrows == grid.ncols == 1:
        handles = kwargs.pop("handles", None)
        if handles is None:
            handles, labels = ax.get_legend_handles_labels()
        else:
            labels = [h.get_label() for h in handles]
        return ax.figure.legend(handles, labels, loc="outside lower center", ncols=ncols,
                                **kwargs)
    return ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncols=ncols,
                     borderaxespad=0.0, **kwargs)


def cycle_cmap() -> Colormap:
    """The colour map of post-liquefaction cycle numbers."""
    return mpl.colormaps["viridis"]


def run_color(i: int) -> str:
    """The i-th run colour of the style's cycle."""
    cols = RC["axes.prop_cycle"].by_key()["color"]
    return cols[i % len(cols)]


_MARKERS = {"Dr46": "o", "Dr62": "s", "Dr74": "^"}


def sample_marker(sample: str, i: int = 0) -> str:
    """Marker of a sample (Dr46 circle, Dr62 square, Dr74 triangle, others by index)."""
    return _MARKERS.get(sample, "oDv<>ph*"[i % 8])


def panel_title(ax: Any, index: int, text: str = "") -> None:
    """The one panel-label style: ``(a) text`` as the axes' left-aligned title."""
    label = f"({'abcdefghijklmnopqrstuvwxyz'[index]})"
    ax.set_title(f"{label} {text}".rstrip(), loc="left")


def _text_boxes(fig: Figure, renderer: Any) -> list[tuple[str, Any, Any]]:
    """(name, display bbox, axes or None) of every legend and free text of ``fig``: legends,
    texts and annotations placed in axes or on the figure, and axes titles."""
    out: list[tuple[str, Any, Any]] = []
    for leg in fig.legends:
        out.append(("figure legend", leg.get_window_extent(renderer), None))
    for text in fig.texts:
        if text.get_visible() and text.get_text().strip():
            out.append((f"figure text {text.get_text()!r}", text.get_window_extent(renderer),
                        None))
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is not None and leg.get_visible():
            out.append(("legend", leg.get_window_extent(renderer), ax))
        for text in ax.texts:
            if text.get_visible() and text.get_text().strip():
                out.append((f"text {text.get_text()!r}", text.get_window_extent(renderer), ax))
        for loc in ("left", "center", "right"):
            title = ax.get_title(loc)
            if title:
                artist = {"left": ax._left_title, "center": ax.title,
                          "right": ax._right_title}[loc]
                out.append((f"title {title!r}", artist.get_window_extent(renderer), None))
    return out


def _data_points(ax: Any) -> Any:
    """Display coordinates of the drawn data of ``ax`` (line vertices, markers, collections'
    offsets and segment ends), clipped to the axes."""
    import numpy as np

    pts = []
    for line in ax.get_lines():
        xy = np.asarray(line.get_xydata(), dtype=float)
        if len(xy) and line.get_visible():
            pts.append(line.get_transform().transform(xy))
    for coll in ax.collections:
        segs = getattr(coll, "get_segments", None)
        if segs is not None:
            for seg in segs():
                if len(seg):
                    pts.append(coll.get_transform().transform(np.asarray(seg, float)))
        offs = coll.get_offsets()
        if len(offs) and coll.get_offset_transform() is not None:
            pts.append(coll.get_offset_transform().transform(np.asarray(offs, float)))
    if not pts:
        return np.empty((0, 2))
    allp = np.concatenate(pts)
    allp = allp[np.isfinite(allp).all(axis=1)]
    bb = ax.get_window_extent()
    inside = ((allp[:, 0] >= bb.x0) & (allp[:, 0] <= bb.x1)
              & (allp[:, 1] >= bb.y0) & (allp[:, 1] <= bb.y1))
    return allp[inside]


def layout_problems(fig: Figure, *, data: bool = True) -> list[str]:
    """What overlaps in ``fig``, as readable lines (empty when nothing does).

    Checked after a draw: legends and free texts (annotations, notes, titles) against each
    other; a legend or text inside an axes against the axes' frame (it must lie wholly inside
    or wholly outside, never across a spine); and, with ``data``, a legend or text inside an
    axes against the data drawn there (no line vertex, marker or segment end under it).
    Axis labels are checked against the axis labels of the other axes (side by side, long
    labels run into each other); tick labels are matplotlib's to place and are not checked.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    with style():
        canvas.draw()
    renderer = canvas.get_renderer()
    boxes = _text_boxes(fig, renderer)
    problems: list[str] = []
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            (na, a, _), (nb, b, _) = boxes[i], boxes[j]
            if a.width > 0 and b.width > 0 and a.overlaps(b):
                problems.append(f"{na} overlaps {nb}")
    labels = [(f"{axis} label {lab.get_text()!r}", lab.get_window_extent(renderer), ax)
              for ax in fig.axes for axis, lab in (("x", ax.xaxis.label), ("y", ax.yaxis.label))
              if lab.get_visible() and lab.get_text()]
    for i in range(len(labels)):
        for j in range(i + 1, len(labels)):
            (na, a, axa), (nb, b, axb) = labels[i], labels[j]
            if axa is not axb and a.width > 0 and b.width > 0 and a.overlaps(b):
                problems.append(f"{na} overlaps {nb}")
    for name, bb, ax in boxes:
        if ax is None:
            continue
        frame = ax.get_window_extent(renderer)
        inside = (bb.x0 >= frame.x0 - 0.5 and bb.x1 <= frame.x1 + 0.5
                  and bb.y0 >= frame.y0 - 0.5 and bb.y1 <= frame.y1 + 0.5)
        if not inside and bb.overlaps(frame):
            problems.append(f"{name} crosses the frame of its axes")
        if data and inside and ax.name != "polar":
            pts = _data_points(ax)
            under = ((pts[:, 0] > bb.x0) & (pts[:, 0] < bb.x1)
                     & (pts[:, 1] > bb.y0) & (pts[:, 1] < bb.y1))
            if under.any():
                problems.append(f"{name} covers {int(under.sum())} data point(s)")
    return problems


def place_labels(ax: Any, xy: Sequence[tuple[float, float]], texts: Sequence[str],
                 **text_kwargs: Any) -> list[Any]:
    """Write each of ``texts`` next to its data point ``xy`` where it overlaps nothing.

    For each label the candidate offsets around the point (8 directions, 2 distances) are
    tried in turn; the first whose box lies inside the axes, clear of the labels placed so far
    and of the data drawn in the axes is taken, else the one covering the fewest data points.
    Draws the figure once to measure (call it after the data are plotted).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = ax.figure
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    with style():
        canvas.draw()
        renderer = canvas.get_renderer()
        pts = _data_points(ax)
        frame = ax.get_window_extent(renderer)
        placed: list[Any] = []
        boxes: list[Any] = []
        steps = [(1, 1), (1, -1), (-1, 1), (-1, -1), (1, 0), (-1, 0), (0, 1), (0, -1)]
        for (x, y), text in zip(xy, texts, strict=True):
            best = None
            for dist in (3, 8):
                for sx, sy in steps:
                    ha = {1: "left", -1: "right", 0: "center"}[sx]
                    va = {1: "bottom", -1: "top", 0: "center"}[sy]
                    t = ax.annotate(text, (x, y), xytext=(sx * dist, sy * dist),
                                    textcoords="offset points", ha=ha, va=va, **text_kwargs)
                    bb = t.get_window_extent(renderer)
                    inside = (bb.x0 >= frame.x0 and bb.x1 <= frame.x1
                              and bb.y0 >= frame.y0 and bb.y1 <= frame.y1)
                    clash = any(bb.overlaps(o) for o in boxes)
                    under = int(((pts[:, 0] > bb.x0) & (pts[:, 0] < bb.x1)
                                 & (pts[:, 1] > bb.y0) & (pts[:, 1] < bb.y1)).sum())
                    score = (not inside, clash, under)
                    if best is None or score < best[0]:
                        if best is not None:
                            best[1].remove()
                        best = (score, t, bb)
                    else:
                        t.remove()
                    if score == (False, False, 0):
                        break
                if best is not None and best[0] == (False, False, 0):
                    break
            if best is not None:
                placed.append(best[1])
                boxes.append(best[2])
    return placed
