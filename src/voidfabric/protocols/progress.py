"""Progress display of a run: a rich live line on a terminal, plain log lines otherwise.

Shows the phase, cycle, post-liquefaction cycle, gamma (%), sigma'_v (kPa), tau (kPa), Z, the
elapsed wall-clock time and an estimate of the time left:

* before liquefaction, from the drop of sigma'_v per cycle over the last cycles (the cycles
  left to reach zero at that pace, times the wall time per cycle), plus the post-liquefaction
  cycles at the pre-liquefaction wall time per cycle (a lower bound, marked "~");
* after liquefaction, from the wall time per post-liquefaction half cycle so far.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from typing import Any

__all__ = ["Reporter", "format_duration"]

log = logging.getLogger("voidfabric.run")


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


class _Eta:
    def __init__(self) -> None:
        self.cycle_marks: list[tuple[int, float, float]] = []  # (cycle, wall, sigma_yy)
        self.half_marks: list[tuple[int, float]] = []  # post-liq (half_cycle, wall)
        self.liq_wall: float | None = None

    def update(self, info: dict[str, Any]) -> float | None:
        wall = float(info.get("elapsed", 0.0))
        cyc = info.get("cycle")
        syy = info.get("sigma_yy")
        if cyc is None or syy is None:
            return None
        k_post = int(info.get("post_cycles", 0))
        if not info.get("liquefied"):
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
        hc = int(info.get("half_cycle", 0))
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
    """Receives progress dicts; renders them with rich on a TTY, else logs a line every 15 s."""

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

    def _text(self, info: dict[str, Any], left: float | None) -> str:
        phase = info.get("phase", "?")
        parts = [f"{phase:<18}"]
        if "cycle" in info:
            pc = info.get("post_cycle", -1)
            k_post = info.get("post_cycles")
            if isinstance(pc, int) and isinstance(k_post, int) and pc > k_post:
                # the record that closes the last requested cycle carries the next cycle's
                # number: once that many cycles are complete, show them as complete
                pc = k_post
            post = f"{pc}/{k_post if k_post is not None else '?'}" if pc is not None and pc >= 0 \
                else "-"
            parts.append(f"cycle {info['cycle']:>3}  post {post:>6}")
            parts.append(f"gamma {100 * info.get('gamma', 0.0):+8.3f} %")
            parts.append(f"sigma'v {info.get('sigma_yy', math.nan) / 1e3:8.3f} kPa")
            parts.append(f"tau {info.get('tau', math.nan) / 1e3:+8.3f} kPa")
            parts.append(f"Z {info.get('Z', math.nan):5.2f}")
        elif "stages" in info:  # compactions under way at the same time (e_max + e_min)
            for name, st in info["stages"].items():
                parts.append(f"{name}: e {st.get('void_ratio', math.nan):.4f} "
                             f"unbal {st.get('unbalanced', math.nan):.1e} "
                             f"Z {st.get('Z', math.nan):4.2f}")
        else:
            if "sigma_yy" in info:
                parts.append(f"sigma_xx {info.get('sigma_xx', math.nan) / 1e3:9.3f} kPa")
                parts.append(f"sigma_yy {info['sigma_yy'] / 1e3:9.3f} kPa")
            if "void_ratio" in info:
                parts.append(f"e {info['void_ratio']:.4f}")
            if "unbalanced" in info:
                parts.append(f"unbal {info['unbalanced']:.1e}")
            if "Z" in info:
                parts.append(f"Z {info['Z']:5.2f}")
        parts.append(f"elapsed {format_duration(info.get('elapsed'))}")
        if "cycle" in info:
            mark = "" if info.get("liquefied") else "~"
            parts.append(f"left {mark}{format_duration(left)}")
        return "  ".join(parts)

    def update(self, info: dict[str, Any]) -> None:
        """Show one progress dict."""
        left = self.eta.update(info)
        text = self._text(info, left)
        if self._live is not None:
            from rich.text import Text

            if info.get("phase") != self._phase and self._phase is not None:
                self._console.print(Text(self._last_text, style="dim"))
            self._phase = info.get("phase")
            self._last_text = text
            self._live.update(Text(text, style="bold" if info.get("liquefied") else ""))
            return
        now = time.monotonic()
        phase_changed = info.get("phase") != self._phase
        self._phase = info.get("phase")
        if phase_changed or now - self.last_line >= self.interval or info.get("phase") in (
                "finished",):
            self.last_line = now
            print(text, file=self.stream, flush=True)

    def close(self) -> None:
        """Stop the live display."""
        if self._live is not None:
            self._live.stop()
            self._live = None
