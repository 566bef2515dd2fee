"""One style for every voidfabric figure: sizes, fonts, colours, axis labels, saving.

Figures are sized for a journal page (single column 3.5 in, double column 7.2 in), drawn with
matplotlib's object API (no pyplot state: every function returns a new Figure), labelled with
units (stresses in kPa, strains in %), and saved as PNG (300 dpi) and PDF.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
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
    "legend_below",
    "new_figure",
    "run_color",
    "sample_marker",
    "save_figure",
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
    "hsl": "#009E73", "liq": "#CC79A7", "reversal": "#E69F00",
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
    out = []
    with style():
        for fmt in formats:
            p = stem.with_suffix("." + fmt)
            fig.savefig(p, format=fmt, **({"dpi": dpi} if dpi else {}))
            out.append(p)
    return out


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
