"""Progress display of a run: a rich live line on a terminal, plain log lines otherwise.

Shows the phase, cycle, post-liquefaction cycle, gamma (%), sigma'_v (kPa), tau (kPa), Z, the
elapsed wall-clock time and an estimate of the time left:

* before liquefaction, from the drop of sigma'_v per cycle over the last cycles (the cycles
  left to reach zero at that pace, times the wall time per cycle), plus the post-liquefaction
  cycles at the pre-liquefaction wall time per cycle (a lower bound, marked "~");
* after liquefaction, from the wall time per post-liquefaction half cycle so far.

What a run, a preparation or a sweep's task reports is one :class:`ProgressEvent`: the
preparation's consolidations, the shear and the sweep's tasks fill the fields they know;
:meth:`ProgressEvent.to_dict` / :meth:`ProgressEvent.from_dict` carry it between processes.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["ProgressEvent", "Reporter", "format_duration"]

log = logging.getLogger("voidfabric.run")


@dataclass(frozen=True)
class ProgressEvent:
    """One progress report (SI; None: not known to the reporter).

    phase : what is under way ("e_max", "density search", "shear", "post-liquefaction",
    "finished", a sweep's task kind ...). state : a sweep task's state ("running",
    "finished", "failed"). elapsed : wall-clock seconds of the run so far (s).

    Preparation (one consolidation, after every chunk): steps (engine steps of the stage),
    sigma_xx, sigma_yy (Pa), unbalanced (unbalanced-force ratio, -), void_ratio (-), Z (-);
    stages: the last report of each consolidation under way at the same time (e_max and
    e_min, each named by its ``phase``; ``steps`` then counts both).

    Shear: cycle, half_cycle, post_cycle (-1 before liquefaction) and post_cycles (the
    cycles asked for after it), gamma (shear strain, -), sigma_yy (sigma'_v, Pa), tau (Pa),
    Z (-), sigma0 (sigma'_v0, Pa), step (engine step count), liquefied.

    Every field is a Python scalar (numpy scalars are converted); anything else is a
    TypeError, so an event always survives :meth:`to_dict` whole.
    """

    phase: str
    state: str | None = None
    elapsed: float | None = None
    steps: int | None = None
    sigma_xx: float | None = None
    sigma_yy: float | None = None
    unbalanced: float | None = None
    void_ratio: float | None = None
    Z: float | None = None
    stages: tuple[ProgressEvent, ...] = ()
    cycle: int | None = None
    half_cycle: int | None = None
    post_cycle: int | None = None
    post_cycles: int | None = None
    gamma: float | None = None
    tau: float | None = None
    sigma0: float | None = None
    step: int | None = None
    liquefied: bool | None = None

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "stages":
                stages = tuple(v)
                if not all(isinstance(s, ProgressEvent) for s in stages):
                    raise TypeError("ProgressEvent.stages: every stage must be a ProgressEvent")
                object.__setattr__(self, "stages", stages)
                continue
            if isinstance(v, np.generic):
                v = v.item()
                object.__setattr__(self, f.name, v)
            if not (v is None or isinstance(v, (bool, int, float, str))):
                raise TypeError(f"ProgressEvent.{f.name}: {type(v).__name__} {v!r} is not a "
                                "number, a string, a bool or None")
        if not isinstance(self.phase, str):
            raise TypeError(f"ProgressEvent.phase: {self.phase!r} is not a string")

    def with_(self, **changes: Any) -> ProgressEvent:
        """A copy with ``changes`` (field names as keywords)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for another process (a Dask queue): the fields that are set, the
        stages as a list of their own :meth:`to_dict`."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "stages":
                if v:
                    out["stages"] = [s.to_dict() for s in v]
            elif v is not None:
                out[f.name] = v
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ProgressEvent:
        """The event of :meth:`to_dict`; ValueError for a key that is not a field."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"ProgressEvent: unknown field(s) {', '.join(unknown)}")
        kw = dict(d)
        kw["stages"] = tuple(cls.from_dict(s) for s in kw.get("stages") or ())
        return cls(**kw)


def format_duration(seconds: float | None) -> str:
    """'1h02m', '3m05s', '12s' or '?'."""
    if seconds is None or not math.isfinite(seconds) or seconds < 0:
        return "?"
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600}h{(s % 3600) // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


def _or(value: float | None, default: float) -> float:
    return default if value is None else value


class _Eta:
    def __init__(self) -> None:
        self.cycle_marks: list[tuple[int, float, float]] = []  # (cycle, wall, sigma_yy)
        self.half_marks: list[tuple[int, float]] = []  # post-liq (half_cycle, wall)
        self.liq_wall: float | None = None

    def update(self, info: ProgressEvent) -> float | None:
        wall = float(info.elapsed or 0.0)
        cyc = info.cycle
        syy = info.sigma_yy
        if cyc is None or syy is None:
            return None
        k_post = int(info.post_cycles or 0)
        if not info.liquefied:
            if not self.cycle_marks or self.cycle_marks[-1][0] != cyc:
                self.cycle_marks.append((cyc, wall, syy))
            if len(self.cycle_marks) < 3:
                return None
            (c0, w0, s0), (c1, w1, s1) = self.cycle_marks[-3], self.cycle_marks[-1]
            per_cycle = (w1 - w0) / max(1, c1 - c0)
            drop = (s0 - s1) / max(1, c1 - c0)
            if drop <= 0:
                return None
            left = max(0.0, s1 / drop) * per_cycle - (wall - w1)
            return max(0.0, left) + (k_post + 1) * per_cycle
        hc = int(info.half_cycle or 0)
        if self.liq_wall is None:
            self.liq_wall = wall
            self.half_marks = [(hc, wall)]
        if self.half_marks[-1][0] != hc:
            self.half_marks.append((hc, wall))
        done_half = hc - self.half_marks[0][0]
        total_half = 2 * (k_post + 1)
        if done_half < 1:
            return None
        per_half = (self.half_marks[-1][1] - self.half_marks[0][1]) / done_half
        in_current = wall - self.half_marks[-1][1]
        est = max(per_half, in_current)  # half cycles grow after liquefaction
        after = max(0, total_half - done_half - 1) * est
        return after + max(0.0, est - in_current)


class Reporter:
    """Receives progress events; renders them with rich on a TTY, else logs a line every 15 s."""

    def __init__(self, stream: Any = None, interval: float = 15.0) -> None:
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = interval
        self.eta = _Eta()
        self.last_line = 0.0
        self._live: Any = None
        self._console: Any = None
        self._phase: str | None = None
        if self.tty:
            from rich.console import Console
            from rich.live import Live

            self._console = Console(file=self.stream)
            self._live = Live(console=self._console, refresh_per_second=4, transient=False)
            self._live.start()

    def _text(self, info: ProgressEvent, left: float | None) -> str:
        nan = math.nan
        parts = [f"{info.phase:<18}"]
        if info.cycle is not None:
            pc = info.post_cycle if info.post_cycle is not None else -1
            k_post = info.post_cycles
            if isinstance(pc, int) and isinstance(k_post, int) and pc > k_post:
                # the record that closes the last requested cycle carries the next cycle's
                # number: once that many cycles are complete, show them as complete
                pc = k_post
            post = f"{pc}/{k_post if k_post is not None else '?'}" if pc >= 0 else "-"
            parts.append(f"cycle {info.cycle:>3}  post {post:>6}")
            parts.append(f"gamma {100 * (info.gamma or 0.0):+8.3f} %")
            parts.append(f"sigma'v {_or(info.sigma_yy, nan) / 1e3:8.3f} kPa")
            parts.append(f"tau {_or(info.tau, nan) / 1e3:+8.3f} kPa")
            parts.append(f"Z {_or(info.Z, nan):5.2f}")
        elif info.stages:  # compactions under way at the same time (e_max + e_min)
            for st in info.stages:
                parts.append(f"{st.phase}: e {_or(st.void_ratio, nan):.4f} "
                             f"unbal {_or(st.unbalanced, nan):.1e} "
                             f"Z {_or(st.Z, nan):4.2f}")
        else:
            if info.sigma_yy is not None:
                parts.append(f"sigma_xx {_or(info.sigma_xx, nan) / 1e3:9.3f} kPa")
                parts.append(f"sigma_yy {info.sigma_yy / 1e3:9.3f} kPa")
            if info.void_ratio is not None:
                parts.append(f"e {info.void_ratio:.4f}")
            if info.unbalanced is not None:
                parts.append(f"unbal {info.unbalanced:.1e}")
            if info.Z is not None:
                parts.append(f"Z {info.Z:5.2f}")
        parts.append(f"elapsed {format_duration(info.elapsed)}")
        if info.cycle is not None:
            mark = "" if info.liquefied else "~"
            parts.append(f"left {mark}{format_duration(left)}")
        return "  ".join(parts)

    def update(self, info: ProgressEvent) -> None:
        """Show one progress event."""
        left = self.eta.update(info)
        text = self._text(info, left)
        if self._live is not None:
            from rich.text import Text

            if info.phase != self._phase and self._phase is not None:
                self._console.print(Text(self._last_text, style="dim"))
            self._phase = info.phase
            self._last_text = text
            self._live.update(Text(text, style="bold" if info.liquefied else ""))
            return
        now = time.monotonic()
        phase_changed = info.phase != self._phase
        self._phase = info.phase
        if phase_changed or now - self.last_line >= self.interval or info.phase == "finished":
            self.last_line = now
            print(text, file=self.stream, flush=True)

    def close(self) -> None:
        """Stop the live display."""
        if self._live is not None:
            self._live.stop()
            self._live = None
