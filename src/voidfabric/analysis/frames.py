"""Per-frame analyses over a run's snapshots or any trajectory (a sequence of packings).

In the manner of MDAnalysis's ``AnalysisBase``: a subclass of :class:`FrameAnalysis` states what
to do before the first frame (:meth:`~FrameAnalysis._prepare`), at each frame
(:meth:`~FrameAnalysis._single_frame`) and after the last (:meth:`~FrameAnalysis._conclude`);
:meth:`~FrameAnalysis.run` drives it and returns the analysis itself, whose ``results`` hold
what it found (like freud's ``compute(...)`` returning self).

Frames are :class:`~voidfabric.snapshot.Snapshot` objects, or references that load one
(``.load()``, e.g. :class:`voidfabric.store.SnapshotRef`); a run (anything with a
``snapshots`` list, e.g. :func:`voidfabric.store.load_run`'s result) stands for its snapshots.

```python
from voidfabric.analysis.frames import FabricSeries
fs = FabricSeries(run).run()            # or FabricSeries([snap0, snap1, ...]).run(step=2)
fs.results.series                       # one row per frame: E_d, A_d, Theta_d, e_L_mean, Z, ...
```
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from types import SimpleNamespace
from typing import Any

import numpy as np
import pandas as pd

from ..errors import VoidfabricError
from ..fabric.descriptors import Description, describe_snapshot
from ..fabric.series import FABRIC_COLUMNS, FABRIC_UNITS, coordination_number, fabric_row
from ..snapshot import Snapshot

__all__ = ["FrameAnalysis", "FabricSeries", "Results", "coordination_number"]

#: per-frame information copied from a snapshot reference when it has it
_REF_FIELDS = ("label", "step", "t", "gamma", "reason", "record")


class Results(SimpleNamespace):
    """What an analysis found: attributes, also readable as ``results["name"]``."""

    def __getitem__(self, key: str) -> Any:
        return getattr(self, key)


def _frames_of(source: Any) -> list:
    snapshots = getattr(source, "snapshots", None)
    if snapshots is not None and not isinstance(source, Snapshot):
        return list(snapshots)
    if isinstance(source, Snapshot):
        return [source]
    if isinstance(source, Iterable):
        return list(source)
    raise TypeError(f"expected snapshots, snapshot references or a run, not {type(source)!r}")


def _frame_info(frame: Any, snapshot: Snapshot) -> dict[str, Any]:
    if isinstance(frame, Snapshot):
        meta = frame.metadata
        return {k: meta[k] for k in _REF_FIELDS if k in meta}
    return {k: getattr(frame, k) for k in _REF_FIELDS if hasattr(frame, k)}


class FrameAnalysis:
    """Base of per-frame analyses (see the module docstring).

    Parameters
    ----------
    frames : a run, or an iterable of Snapshots or of references with ``load()``.
    skip_unreadable : when True, a frame that cannot be loaded or analysed because of its data
        (a :class:`~voidfabric.errors.VoidfabricError` or an OSError) is left out and listed in
        ``results.skipped`` as (frame index, message); when False (default) the error is raised.

    During :meth:`run`, ``self.frame_index`` is the position of the current frame in the
    whole sequence, ``self.snapshot`` its packing and ``self.frame_info`` what its reference
    says (label, step, t, gamma, reason, record, where known).
    """

    def __init__(self, frames: Any, *, skip_unreadable: bool = False) -> None:
        self._frames = _frames_of(frames)
        self.skip_unreadable = skip_unreadable
        self.results = Results()
        self.frame_index = -1
        self.snapshot: Snapshot | None = None
        self.frame_info: dict[str, Any] = {}

    @property
    def n_frames(self) -> int:
        """Number of frames in the sequence (before any start / stop / step)."""
        return len(self._frames)

    def _prepare(self) -> None:
        """Set up ``self.results`` before the first frame."""

    def _single_frame(self) -> None:
        """Analyse ``self.snapshot`` (the frame ``self.frame_index``); subclasses define it."""
        raise NotImplementedError

    def _conclude(self) -> None:
        """Turn what the frames gathered into the final results."""

    def run(self, start: int | None = None, stop: int | None = None,
            step: int | None = None, progress: Callable[[int, int], None] | None = None
            ) -> FrameAnalysis:
        """Analyse the frames ``[start:stop:step]`` in order; returns ``self``.

        ``progress(done, total)`` is called before the first frame and after each frame
        (analysed or skipped)."""
        self.results = Results(frames=[], skipped=[])
        self._prepare()
        todo = range(self.n_frames)[slice(start, stop, step)]
        if progress is not None:
            progress(0, len(todo))
        for done, index in enumerate(todo, 1):
            if progress is not None and done > 1:
                progress(done - 1, len(todo))
            frame = self._frames[index]
            self.frame_index = index
            try:
                self.snapshot = frame if isinstance(frame, Snapshot) else frame.load()
                self.frame_info = _frame_info(frame, self.snapshot)
                self._single_frame()
            except (VoidfabricError, OSError) as exc:
                if not self.skip_unreadable:
                    raise
                self.results.skipped.append((index, f"{self._name(frame)}: {exc}"))
                continue
            self.results.frames.append(index)
        if progress is not None and len(todo):
            progress(len(todo), len(todo))
        self.snapshot = None
        self._conclude()
        return self

    @staticmethod
    def _name(frame: Any) -> str:
        return str(getattr(frame, "label", None) or getattr(frame, "source", "frame"))


class FabricSeries(FrameAnalysis):
    """The packing descriptors of every frame: E_d, A_d, |A_d|, Theta_d, mean e_L, Z.

    ``results.series`` is a DataFrame with one row per analysed frame: ``frame`` (its index),
    what the frame's reference tells (label, step, t, gamma, reason, record), ``n_particles``,
    ``void_ratio``, ``E_d``, ``A_d``, ``abs_A_d``, ``Theta_d`` (rad), ``e_L_mean`` and ``Z``
    (NaN without contacts): the columns of :mod:`voidfabric.fabric.series`, the same as a
    trajectory's series, with their units in ``series.attrs["units"]``. With
    ``keep_descriptions=True`` ``results.descriptions`` holds the
    full :class:`~voidfabric.fabric.descriptors.Description` of each frame, in the same order.
    ``method`` is the tessellation route ("fast" or "qhull").
    """

    def __init__(self, frames: Any, *, method: str = "fast", keep_descriptions: bool = False,
                 skip_unreadable: bool = False) -> None:
        super().__init__(frames, skip_unreadable=skip_unreadable)
        self.method = method
        self.keep_descriptions = keep_descriptions

    def _prepare(self) -> None:
        self.results.rows = []
        self.results.descriptions = []

    def _single_frame(self) -> None:
        snap = self.snapshot
        d: Description = describe_snapshot(snap, method=self.method, threads=None)
        self.results.rows.append({"frame": self.frame_index, **self.frame_info,
                                  **fabric_row(snap, d)})
        if self.keep_descriptions:
            self.results.descriptions.append(d)

    def _conclude(self) -> None:
        rows = self.results.__dict__.pop("rows")
        self.results.series = pd.DataFrame(rows) if rows else pd.DataFrame(
            columns=["frame", *FABRIC_COLUMNS])
        self.results.series.attrs["units"] = {c: unit for c, (unit, _) in FABRIC_UNITS.items()}
        self.results.frames = np.asarray(self.results.frames, dtype=int)
