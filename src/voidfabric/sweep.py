"""Many runs at once on Dask distributed: by default the study's nine cases (the study's Table 1).

```python
from voidfabric.sweep import default_cases, run_sweep
result = run_sweep(default_cases(seeds=1), "runs/sweep", workers=2, overrides={"particles": 400})
```

* Every case is an ordinary run folder ``OUT/<sample>_CSR<csr>_s<seed>`` made by
  :func:`voidfabric.protocols.run_test`, so it can be reported, compared or resumed on its own.
* Re-running a sweep over the same ``OUT`` skips finished cases (``status.json`` state
  ``finished``) and resumes the others from their last checkpoint (``run_test(resume=True)``);
  a folder without ``config.json`` (killed while being created) is renamed aside and the case
  starts again, unless a live writer holds its lock (another process is creating it: the
  case is skipped, its folder never renamed).
* One sweep (or study) at a time per ``OUT``: :func:`run_sweep` holds ``OUT/sweep.lock``
  (flock) while it runs; a second one is refused in one line naming the holder.
* A failed case is reported (its state ``failed`` and the error) and does not stop the others.
* The cases run on a :class:`distributed.LocalCluster` of worker processes with one thread each
  (``workers``; default min(cases, CPU cores)), or on an existing cluster (``scheduler``
  address). Run folders must then be on a file system that the workers and this process share.
  Each case's engine chooses its numba threads itself (``threads = None``: timed trials
  among the counts its CPU share allows, one thread on a busy machine) unless
  ``overrides["threads"]`` says otherwise; the results do not depend on it.
* A lost scheduler (a cluster that went away) ends the sweep with one line
  (:class:`SchedulerLostError`, a :class:`voidfabric.errors.SweepError`) after ``sweep.json``
  is written; the unfinished cases resume on the next run.
* Before the cases, e_max / e_min are computed once per cloud (seed) and each sample's density
  search once per sample and seed (the preparation cache of :mod:`voidfabric.protocols`), so
  the three CSRs of a sample do not repeat the same preparation in parallel.
* Workers send progress through a Dask queue; :func:`run_sweep` shows every case in a rich
  table (state, phase, cycle, gamma, sigma'_v, tau, Z, time) on a terminal, or, when the
  output is not a terminal (a log file, a batch job), plain lines with the cases done,
  running and queued and an estimate of the time left; it ends with
  ``voidfabric compare`` over every case folder that can be read (``OUT/comparison``) and a
  ``sweep.json`` summary.

dask[distributed] comes with the package; an installation without it makes
:func:`run_sweep` raise a one-line :class:`voidfabric.errors.ConfigError`.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
import traceback
import uuid
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

from .config import CASES
from .errors import ConfigError, SweepError
from .protocols.progress import ProgressEvent

__all__ = [
    "Case",
    "CaseResult",
    "CaseRunner",
    "StageResult",
    "SchedulerLostError",
    "SweepResult",
    "default_cases",
    "parse_cases",
    "run_case",
    "run_sweep",
    "thread_policy",
]

_DASK_MISSING = ("voidfabric sweep needs dask[distributed], a dependency of voidfabric that "
                 "is missing here: pip install 'voidfabric[sweep]'")


class SchedulerLostError(SweepError):
    """The connection to the Dask scheduler was lost during a sweep (the scheduler stopped or
    its machine went away). The case folders keep what was finished and checkpointed: the
    same sweep run again resumes them."""


@dataclass(frozen=True)
class Case:
    """One loading case: sample preset, CSR (-) and sample seed."""

    sample: str
    csr: float
    seed: int = 1

    @property
    def name(self) -> str:
        """Folder name of the case, e.g. ``Dr62_CSR0.25_s1``."""
        return f"{self.sample}_CSR{self.csr:g}_s{self.seed}"


class RunStatus(Protocol):
    """What a :class:`CaseRunner` returns: an object with the run's ``status`` mapping
    ("state": "finished" when the run ended as it should, and a "reason"), as
    :class:`voidfabric.store.Run` has."""

    @property
    def status(self) -> dict[str, Any]: ...


class CaseRunner(Protocol):
    """The function that runs one case in its folder: :func:`voidfabric.protocols.run_test`
    by default, or another protocol (or a stand-in) given to :func:`run_sweep` /
    :func:`voidfabric.study.run_study` as ``runner``.

    It is called as ``runner(cfg, out=folder, progress=send)`` for a new case (``cfg``: the
    case's :class:`~voidfabric.config.RunConfig`, :func:`case_config`) and as
    ``runner(None, out=folder, resume=True, progress=send)`` for a partial folder (one with
    ``config.json``); ``send`` is a callback for
    :class:`~voidfabric.protocols.progress.ProgressEvent` objects, or False. A new case's
    folder must get ``config.json`` and ``status.json`` (state "finished" at the end) so
    that the next sweep skips or resumes it; an exception is the case's failure. It runs on
    the Dask workers, so it must be picklable (a module-level function;
    :mod:`voidfabric.testing.synthetic_study` has one).
    """

    def __call__(self, config: Any, *, out: Path, resume: bool = False,
                 progress: Callable[[ProgressEvent], None] | bool = False) -> RunStatus: ...


@dataclass(frozen=True)
class CaseResult:
    """What :func:`run_case` did with one case (a row of ``sweep.json``).

    case : the case's folder name. path : its folder. state : "finished", "skipped",
    "failed" or "interrupted". action : "new", "resumed", "restarted" or "skipped" ("?"
    when the worker died; None when the case never ran: the sweep stopped first). reason :
    why it ended so (the run's status reason, the error's one line). wall_s : wall-clock
    seconds on the worker (NaN when unknown). error : the traceback of a failed case, or None.
    """

    case: str
    path: str
    state: str
    action: str | None = None
    reason: str = ""
    wall_s: float = math.nan
    error: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """The row of ``sweep.json``; ``action`` and ``error`` only for a case that ran."""
        d = asdict(self)
        if self.action is None:
            del d["action"], d["error"]
        return d


@dataclass(frozen=True)
class StageResult:
    """What :func:`prepare_stage` did: its ``kind`` and ``label``, whether it succeeded
    (``ok``; else ``error`` says why in one line) and its wall-clock seconds ``wall_s``."""

    kind: str
    label: str
    ok: bool
    error: str | None
    wall_s: float


def default_cases(seeds: int = 1, first_seed: int = 1) -> list[Case]:
    """The nine cases of Table 1, each with ``seeds`` sample seeds (first_seed, +1, ...)."""
    return [Case(s, c, first_seed + k) for s, csrs in CASES.items() for c in csrs
            for k in range(seeds)]


def parse_cases(spec: str | Sequence[str] | None, seeds: int = 1, first_seed: int = 1
                ) -> list[Case]:
    """Cases from a text spec: comma- or space-separated items ``Dr62:0.25`` (one case),
    ``Dr46`` (its three CSRs of Table 1), or ``all`` (the nine); None = all.

    Every case gets ``seeds`` seeds. Raises ConfigError naming a bad item.
    """
    if spec is None:
        return default_cases(seeds, first_seed)
    items: list[str] = []
    for part in ([spec] if isinstance(spec, str) else list(spec)):
        items += [x for x in part.replace(",", " ").split() if x]
    if not items:
        return default_cases(seeds, first_seed)
    pairs: list[tuple[str, float]] = []
    for it in items:
        if it.lower() == "all":
            pairs += [(s, c) for s, csrs in CASES.items() for c in csrs]
            continue
        sample, _, csr = it.partition(":")
        if sample not in CASES:
            raise ConfigError(f"--cases: {it!r}: unknown sample {sample!r}; choose one of "
                              f"{', '.join(CASES)} (as Dr62 or Dr62:0.25)")
        if not csr:
            pairs += [(sample, c) for c in CASES[sample]]
            continue
        try:
            value = float(csr)
        except ValueError:
            raise ConfigError(f"--cases: {it!r}: CSR {csr!r} is not a number") from None
        if not 0 < value < 1:
            raise ConfigError(f"--cases: {it!r}: CSR {value:g} must be in (0, 1)")
        pairs.append((sample, value))
    seen: set[tuple[str, float]] = set()
    out = []
    for s, c in pairs:
        if (s, c) in seen:
            continue
        seen.add((s, c))
        out += [Case(s, c, first_seed + k) for k in range(seeds)]
    return out


# --------------------------------------------------------------------------------------------
# the work of one case (runs on a worker)
# --------------------------------------------------------------------------------------------
def _state_of(folder: Path) -> str:
    """'new', 'finished', 'partial', 'busy' (a live writer holds its lock) or 'broken' (no
    config.json) for a case folder."""
    if not folder.exists() or not any(folder.iterdir()):
        return "new"
    from .store import lock_holder

    if lock_holder(folder) is not None:
        return "busy"
    if not (folder / "config.json").is_file():
        return "broken"
    try:
        st = json.loads((folder / "status.json").read_text())
    except (OSError, ValueError):
        return "partial"
    return "finished" if st.get("state") == "finished" else "partial"


def _publisher(queue_name: str | None, case: str, period: float = 1.0
               ) -> Callable[[ProgressEvent], None] | None:
    """A progress callback that sends each event (at most one a ``period`` seconds, s, and
    every "finished" one) to the sweep's Dask queue ``queue_name`` as ``{"case": case,
    "event": event.to_dict()}``; None off a worker or without a queue."""
    if not queue_name:
        return None
    try:
        from distributed import Queue
        q = Queue(queue_name)
    except Exception:  # not on a worker (direct call) or no dask: no progress
        return None
    last = [-math.inf]  # the first event is always sent

    def send(info: ProgressEvent) -> None:
        now = time.monotonic()
        if now - last[0] < period and info.phase != "finished":
            return
        last[0] = now
        item = {"case": case, "event": info.to_dict()}
        try:
            q.put(item, timeout=5)
        except Exception:  # progress is best effort
            pass

    return send


def thread_policy(workers: int, cores: int | None = None) -> int:
    """Engine threads per run when ``workers`` runs share ``cores`` CPU cores (default: the
    cores this process may use): :func:`voidfabric.parallel.threads_per_worker`."""
    from .parallel import threads_per_worker

    return threads_per_worker(workers, cores)


def case_config(case: Case, overrides: dict[str, Any] | None = None) -> Any:
    """The RunConfig of a case: its sample preset and CSR (``quick`` settings if
    ``overrides["quick"]``), the case seed, its name, the engine's automatic thread count,
    then ``overrides``."""
    from .config import RunConfig

    ov = {"threads": None, "name": case.name, **(overrides or {})}
    quick = bool(ov.pop("quick", False))
    ov["seed"] = case.seed
    return RunConfig.from_preset(case.sample, case.csr, quick=quick, **ov)


def prepare_stage(kind: str, case: dict[str, Any], overrides: dict[str, Any] | None = None,
                  queue_name: str | None = None, after: Any = None) -> StageResult:
    """Fill the preparation cache ahead of the cases that share it (runs on a worker).

    ``kind`` "limits": e_max / e_min of the case's cloud (shared by every sample of the same
    size distribution, N and seed); "limits/e_max", "limits/e_min": one of the two compactions
    alone (two workers run them at the same time; "limits" then only completes the pair);
    "sample": the prepared sample (shared by the CSRs of one sample and seed). Only an
    optimisation: errors are returned, not raised, and each case prepares what is still
    missing itself. ``after`` is a dependency (ignored).
    """
    c = Case(**case)
    what = {"sample": c.sample, "limits": "e_max/e_min"}.get(kind, kind.split("/")[-1])
    label = f"prep {what} s{c.seed}"
    send = _publisher(queue_name, label)
    t0 = time.monotonic()
    error: str | None = None
    try:
        from .protocols import prepare_sample, void_ratio_limits

        cfg = case_config(c, overrides)
        if send is not None:
            send(ProgressEvent(phase=kind, state="running"))
        if kind == "limits":
            void_ratio_limits(cfg)
        elif kind.startswith("limits/"):
            void_ratio_limits(cfg, only=kind.split("/", 1)[1])
        else:
            prepare_sample(cfg)
    except Exception as exc:  # the cases will meet (and report) the same problem
        error = f"{type(exc).__name__}: {exc}"[:300]
    res = StageResult(kind=kind, label=label, ok=error is None, error=error,
                      wall_s=time.monotonic() - t0)
    if send is not None:
        state = "finished" if res.ok else "failed"
        send(ProgressEvent(phase=state, state=state))
    return res


def run_case(case: dict[str, Any], out: str, overrides: dict[str, Any] | None = None,
             queue_name: str | None = None, runner: CaseRunner | None = None,
             after: Any = None) -> CaseResult:
    """Run, resume or skip one case in ``out/<case name>``; never raises for a failed run.

    ``runner`` runs the case (a :class:`CaseRunner`; default
    :func:`voidfabric.protocols.run_test`); ``after`` is a dependency (the preparation stage;
    ignored).
    Returns the :class:`CaseResult`.
    """
    c = Case(**case)
    folder = Path(out) / c.name
    t0 = time.monotonic()
    base = {"case": c.name, "path": str(folder)}
    state = _state_of(folder)
    run_test: CaseRunner
    if state == "finished":
        return CaseResult(**base, state="skipped", action="skipped", reason="already finished",
                          wall_s=0.0)
    if state == "busy":  # another process writes it: never renamed, never shared
        from .store import lock_holder

        note = lock_holder(folder) or {}
        return CaseResult(**base, state="skipped", action="skipped", wall_s=0.0,
                          reason=f"being written by PID {note.get('pid', '?')} on "
                                 f"{note.get('host', '?')}")
    send = _publisher(queue_name, c.name)
    from .protocols.runner import STOP_FILE, RunInterrupted

    stop = folder / STOP_FILE
    if stop.is_file() and not stop.is_symlink():  # a request of an earlier, stopped sweep
        stop.unlink()
    action, reason, error = "new", "", None
    try:
        if runner is None:
            from .protocols import run_test
        else:
            run_test = runner
        if state == "partial":
            action = "resumed"
            run = run_test(None, out=folder, resume=True, progress=send or False)
        else:
            if state == "broken":
                aside = folder.with_name(f"{folder.name}.broken-{int(time.time())}")
                folder.rename(aside)
                action, reason = "restarted", f"unusable folder moved to {aside.name}"
            cfg = case_config(c, overrides)
            folder.parent.mkdir(parents=True, exist_ok=True)
            run = run_test(cfg, out=folder, progress=send or False)
        st = run.status
        outcome = "finished" if st.get("state") == "finished" else "failed"
        reason = str(st.get("reason", ""))
    except (KeyboardInterrupt, RunInterrupted) as exc:
        outcome = "interrupted"
        reason = "interrupted" if isinstance(exc, KeyboardInterrupt) else \
            f"interrupted ({exc.signal_name}), checkpointed"
    except Exception as exc:  # a failed case is reported, the others go on
        outcome, reason = "failed", f"{type(exc).__name__}: {exc}"[:300]
        error = traceback.format_exc(limit=8)
    res = CaseResult(**base, state=outcome, action=action, reason=reason,
                     wall_s=time.monotonic() - t0, error=error)
    if send is not None:
        send(ProgressEvent(phase="finished" if res.state == "finished" else res.state))
    return res


# --------------------------------------------------------------------------------------------
# the sweep (runs here)
# --------------------------------------------------------------------------------------------
@dataclass
class SweepResult:
    """What a sweep did: one :class:`CaseResult` per case, the wall time (s), the comparison
    folder (None if nothing could be compared) and the comparison error."""

    out: Path
    results: list[CaseResult]
    wall_s: float
    comparison: Path | None = None
    comparison_error: str | None = None
    interrupted: bool = False
    scheduler: str = ""
    workers: int = 0
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def failed(self) -> list[CaseResult]:
        """The failed cases."""
        return [r for r in self.results if r.state == "failed"]

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (``sweep.json``)."""
        d = asdict(self)
        d["out"] = str(self.out)
        d["results"] = [r.to_dict() for r in self.results]
        d["comparison"] = None if self.comparison is None else str(self.comparison)
        return d


def _require_dask() -> Any:
    try:
        import distributed
    except ImportError:
        raise ConfigError(_DASK_MISSING) from None
    return distributed


class _Display:
    """Progress of a sweep: a rich live table with one row per case on a terminal; plain lines
    otherwise (a log file), each with the cases done, running and queued and an estimate of
    the time left: one at the start, one whenever a case changes state, and one every
    ``period`` seconds (s) in between; nothing when not shown."""

    COLS = ("case", "state", "phase", "cycle", "post", "gamma (%)", "sigma'_v (kPa)",
            "tau (kPa)", "Z", "time (s)")

    def __init__(self, cases: Sequence[Case], show: bool, title: str = "voidfabric sweep",
                 stream: Any = None, period: float = 60.0, workers: int = 1) -> None:
        self.title = title
        self.rows: dict[str, dict[str, Any]] = {c.name: {"state": "queued"} for c in cases}
        self.cases = [c.name for c in cases]
        self.t0 = time.monotonic()
        self.live = None
        self.stream = None
        self.period = period
        self.workers = max(1, int(workers))
        self.last_line = -math.inf
        self.ran: list[float] = []  # wall times (s) of the cases that ran to completion
        self.started: dict[str, float] = {}  # when each case was first seen running
        self.last_text = ""
        if not show:
            return
        stream = sys.stdout if stream is None else stream
        if bool(getattr(stream, "isatty", lambda: False)()):
            from rich.console import Console
            from rich.live import Live

            self.live = Live(self.table(), refresh_per_second=2, transient=False,
                             console=Console(file=stream))
            self.live.__enter__()
        else:
            self.stream = stream
            self.line()

    def counts(self) -> dict[str, int]:
        """Cases (not the preparation stages) per state: done (finished or skipped), failed,
        running, queued."""
        out = {"done": 0, "failed": 0, "running": 0, "queued": 0}
        for name in self.cases:
            st = self.rows[name].get("state", "queued")
            key = {"finished": "done", "skipped": "done", "failed": "failed",
                   "interrupted": "failed", "running": "running"}.get(st, "queued")
            out[key] += 1
        return out

    def time_left(self) -> float | None:
        """Seconds left: the mean wall time of the cases that ran to completion so far, minus
        what the running cases have already spent, plus the queued cases in rounds of
        ``workers`` at that mean; None before the first case has completed."""
        if not self.ran:
            return None
        mean = sum(self.ran) / len(self.ran)
        now = time.monotonic()
        running = [now - self.started.get(n, now) for n in self.cases
                   if self.rows[n].get("state") == "running"]
        queued = self.counts()["queued"]
        first = max((max(0.0, mean - t) for t in running), default=0.0)
        return first + math.ceil(queued / self.workers) * mean

    def summary(self) -> str:
        """One plain line: elapsed time, cases per state, the running ones, time left."""
        from .protocols.progress import format_duration

        c = self.counts()
        now = time.monotonic() - self.t0
        running = [n for n, r in self.rows.items() if r.get("state") == "running"]
        parts = [f"{self.title} {format_duration(now)}: {c['done']}/{len(self.cases)} done",
                 f"{c['failed']} failed", f"{c['running']} running", f"{c['queued']} queued"]
        if c["running"] + c["queued"]:
            left = self.time_left()
            parts.append("time left ?" if left is None else f"time left ~{format_duration(left)}")
        text = ", ".join(parts)
        if running:
            text += " | " + "; ".join(self._brief(n) for n in running[:6])
            if len(running) > 6:
                text += f"; +{len(running) - 6} more"
        return text

    def _brief(self, name: str) -> str:
        r = self.rows[name]
        bits = [name, str(r.get("phase", ""))]
        if isinstance(r.get("cycle"), int):
            bits.append(f"cycle {r['cycle']}")
        return " ".join(b for b in bits if b)

    def line(self) -> None:
        """Print the summary line (plain mode only)."""
        if self.stream is None:
            return
        self.last_line = time.monotonic()
        text = self.summary()
        if text != self.last_text:
            print(text, file=self.stream, flush=True)
        self.last_text = text

    def table(self) -> Any:
        from rich.table import Table

        from .protocols.progress import format_duration

        left = self.time_left()
        t = Table(title=f"{self.title} — {time.monotonic() - self.t0:.0f} s, time left "
                        + ("?" if left is None else f"~{format_duration(left)}"),
                  title_justify="left")
        for c in self.COLS:
            t.add_column(c, justify="left" if c in ("case", "state", "phase") else "right")
        style = {"finished": "green", "skipped": "green", "failed": "red", "running": "cyan",
                 "interrupted": "yellow"}
        def num(r: dict[str, Any], key: str, f: float = 1.0, spec: str = ".3g") -> str:
            v = r.get(key)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            return format(v * f, spec) if ok else ""

        for name, r in self.rows.items():
            st = r.get("state", "")
            t.add_row(name, f"[{style.get(st, 'white')}]{st}[/]", str(r.get("phase", "")),
                      str(r.get("cycle", "")), str(r.get("post_cycle", "")),
                      num(r, "gamma", 100.0), num(r, "sigma_yy", 1e-3), num(r, "tau", 1e-3),
                      num(r, "Z", 1.0, ".2f"), num(r, "elapsed", 1.0, ".0f"))
        return t

    def update(self, name: str, info: dict[str, Any]) -> None:
        row = self.rows.setdefault(name, {})
        before = row.get("state")
        row.update(info)
        changed = row.get("state") != before
        now = time.monotonic()
        if name in self.cases and row.get("state") == "running":
            self.started.setdefault(name, now)
        if changed and name in self.cases and row.get("state") in ("finished", "failed") \
                and name in self.started:
            self.ran.append(now - self.started[name])
        if self.live is not None:
            self.live.update(self.table())
        elif self.stream is not None and (
                (changed and name in self.cases)
                or time.monotonic() - self.last_line >= self.period):
            self.line()

    def tick(self) -> None:
        """A plain line if none was printed for ``period`` seconds."""
        if self.stream is not None and time.monotonic() - self.last_line >= self.period:
            self.line()

    def close(self) -> None:
        if self.live is not None:
            self.live.update(self.table())
            self.live.__exit__(None, None, None)
            self.live = None
        elif self.stream is not None:
            self.line()
            self.stream = None


def run_sweep(
    cases: Sequence[Case],
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    overrides: dict[str, Any] | None = None,
    progress: bool = True,
    compare: bool = True,
    compare_formats: tuple[str, ...] = ("png", "pdf"),
    runner: CaseRunner | None = None,
    on_result: Callable[[CaseResult], None] | None = None,
    prepare: bool | None = None,
    connect_timeout: float = 20.0,
    title: str = "voidfabric sweep",
) -> SweepResult:
    """Run ``cases`` into ``out`` on Dask (see the module docstring); return a SweepResult.

    ``runner`` runs each case in its folder (a :class:`CaseRunner`; default
    :func:`voidfabric.protocols.run_test`).
    ``prepare`` (default: True with the default ``runner``) first fills the preparation cache
    once per cloud (e_max / e_min) and once per sample (the density search), so that the CSRs
    of a sample do not repeat that work in parallel; the cases then depend on it.
    ``connect_timeout`` (s) bounds the connection to ``scheduler``; ``title`` heads the table.
    ``on_result`` is called with each case's result as it completes. KeyboardInterrupt (and
    SIGTERM, which raises it here) first asks every running case to checkpoint and stop (up to
    30 s), then cancels the cases (their folders keep their checkpoint, so the next sweep
    resumes them), writes ``sweep.json`` and is raised again.
    """
    distributed = _require_dask()
    if not cases:
        raise ConfigError("sweep: no cases to run")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    from .store import RunLock

    study_lock = RunLock(out, "sweep.lock")
    study_lock.acquire(wait=0.0)  # one sweep per folder; a second is refused in one line
    old_term = _term_as_interrupt()
    try:
        return _run_sweep_locked(cases, out, workers, scheduler, overrides, progress, compare,
                                 compare_formats, runner, on_result, prepare,
                                 connect_timeout, title, distributed)
    finally:
        if old_term is not None:
            import signal

            signal.signal(signal.SIGTERM, old_term)
        study_lock.release()


def _term_as_interrupt() -> Any:
    """In the main thread: SIGTERM (a batch system's stop, ``kill``) raises KeyboardInterrupt,
    so that a sweep stops its cases with a checkpoint as on Ctrl-C; returns the old handler
    (None elsewhere)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    return signal.signal(signal.SIGTERM, handler)


@dataclass
class _Tally:
    """What a sweep knows while it waits: the submitted futures and their cases, the results
    in so far, the most workers seen, and why the scheduler was lost (None while it is not)."""

    futs: dict[Any, Case] = field(default_factory=dict)
    results: dict[str, CaseResult] = field(default_factory=dict)
    n_workers: int = 0
    lost: str | None = None


def _connect(scheduler: str | None, workers: int | None, n_cases: int,
             connect_timeout: float, distributed: Any) -> tuple[Any, Any]:
    """(client, cluster): a client of the scheduler at ``scheduler``, or of a new local
    cluster sized for ``n_cases`` (returned as ``cluster``, None for a scheduler's)."""
    if scheduler:
        try:
            client = distributed.Client(scheduler, timeout=f"{connect_timeout}s")
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        return client, None
    from .parallel import local_workers

    n = local_workers(n_cases, workers)
    # the scheduler's HTTP server (health, dashboard) on a free loopback port: the default
    # port 8787 taken by another cluster would print a warning into the output
    cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                       dashboard_address="127.0.0.1:0", silence_logs=40)
    return distributed.Client(cluster), cluster


def _own_worker_pids(client: Any, cluster: Any) -> list[int]:
    """The process ids of our own cluster's workers (killed at once on an interruption);
    none for a scheduler's workers, which are not ours."""
    if cluster is None:
        return []
    try:
        return [int(p) for p in client.run(os.getpid).values()]
    except Exception:
        return []


def _submit_cases(client: Any, cases: Sequence[Case], out: Path, overrides: dict[str, Any],
                  qname: str, runner: CaseRunner | None, deps: dict[Case, Any],
                  tally: _Tally) -> None:
    """Submit one :func:`run_case` task per case, after its preparation task where it has
    one; each future goes into ``tally.futs`` as soon as it is submitted."""
    for c in cases:
        kw = {"after": deps[c]} if c in deps else {}
        f = client.submit(run_case, asdict(c), str(out), dict(overrides or {}), qname,
                          runner=runner, **kw,
                          key=f"vf-case-{c.name}-{uuid.uuid4().hex[:6]}", pure=False)
        tally.futs[f] = c


def _show_progress(queue: Any, tally: _Tally, display: _Display) -> None:
    """Show the progress events the running cases have published since the last poll."""
    try:
        items = queue.get(batch=True)
    except Exception:
        items = []
    for it in items or []:
        name = it.get("case")
        if name and tally.results.get(name) is None:
            event = ProgressEvent.from_dict(it["event"])
            display.update(name, {"state": "running", **event.to_dict()})


def _count_workers(client: Any, tally: _Tally, display: _Display) -> None:
    """Keep the most workers seen: workers may join later (batch jobs that start late)."""
    try:
        tally.n_workers = max(tally.n_workers, len(client.scheduler_info().get("workers", {})))
        display.workers = max(1, tally.n_workers)
    except Exception:
        pass


def _collect(done: Any, tally: _Tally, client: Any, out: Path, display: _Display,
             on_result: Callable[[CaseResult], None] | None) -> None:
    """Record the results of the finished futures ``done`` (a raising task is a failed
    case); stop at the first that says the scheduler is lost (``tally.lost`` set)."""
    for f in done:
        c = tally.futs[f]
        try:
            r = f.result()
        except Exception as exc:  # the worker died or the function raised
            if _scheduler_lost(client, exc):
                tally.lost = f"{type(exc).__name__}"
                return
            r = CaseResult(case=c.name, path=str(out / c.name), state="failed",
                           action="?", reason=f"{type(exc).__name__}: {exc}"[:300])
        tally.results[c.name] = r
        display.update(c.name, {"state": r.state, "phase": r.reason[:40]})
        if on_result is not None:
            on_result(r)


def _wait_for_cases(client: Any, queue: Any, tally: _Tally, display: _Display, out: Path,
                    on_result: Callable[[CaseResult], None] | None, distributed: Any) -> None:
    """Poll the submitted cases every 0.5 s, showing their progress, until all are done or
    the scheduler is lost (``tally.lost`` set)."""
    pending = set(tally.futs)
    while pending:
        try:
            done, pending_now = distributed.wait(list(pending), timeout=0.5,
                                                 return_when="FIRST_COMPLETED")
            pending = set(pending_now)
        except TimeoutError:  # nothing completed in this poll
            done = set()
        except Exception as exc:
            if not _scheduler_lost(client, exc):
                raise
            tally.lost = f"{type(exc).__name__}"
            return
        _show_progress(queue, tally, display)
        _count_workers(client, tally, display)
        display.tick()
        _collect(done, tally, client, out, display, on_result)
        if tally.lost is not None:
            return


def _final_results(cases: Sequence[Case], tally: _Tally, out: Path, stopped: bool
                   ) -> list[CaseResult]:
    """One result per case in the order given; a case without one is interrupted (the
    sweep stopped) or failed (it did not complete)."""
    return [tally.results.get(c.name) or CaseResult(
        case=c.name, path=str(out / c.name), state="interrupted" if stopped else "failed",
        reason="scheduler lost" if tally.lost else "not completed") for c in cases]


def _lost_error(res: SweepResult, n_cases: int, scheduler: str | None, out: Path,
                lost: str) -> SchedulerLostError:
    """The one-line error of a sweep whose scheduler was lost, with what was done."""
    n_done = sum(r.state in ("finished", "skipped") for r in res.results)
    where = f"--scheduler {scheduler}" if scheduler else str(out)
    return SchedulerLostError(
        f"{where}: the Dask scheduler was lost ({lost}) after {res.wall_s:.0f} s "
        f"({n_done} of {n_cases} case(s) done); sweep.json lists the cases; run the "
        "sweep again (with a scheduler) to resume the others")


def _run_sweep_locked(cases: Sequence[Case], out: Path, workers: int | None,
                      scheduler: str | None, overrides: dict[str, Any] | None, progress: bool,
                      compare: bool, compare_formats: tuple[str, ...],
                      runner: CaseRunner | None,
                      on_result: Callable[[CaseResult], None] | None,
                      prepare: bool | None, connect_timeout: float, title: str,
                      distributed: Any) -> SweepResult:
    if prepare is None:
        prepare = runner is None
    t0 = time.monotonic()
    client, cluster = _connect(scheduler, workers, len(cases), connect_timeout, distributed)
    tally = _Tally(n_workers=len(client.scheduler_info().get("workers", {})))
    overrides = dict(overrides or {})
    worker_pids = _own_worker_pids(client, cluster)
    qname = f"voidfabric-sweep-{uuid.uuid4().hex[:8]}"
    queue = distributed.Queue(qname, client=client)
    display = _Display(cases, progress, title, workers=tally.n_workers)
    interrupted = False
    quiet = _QuietClientLog() if scheduler else None
    try:
        deps = _submit_preparation(client, cases, out, overrides, qname) if prepare else {}
        _submit_cases(client, cases, out, overrides, qname, runner, deps, tally)
        _wait_for_cases(client, queue, tally, display, out, on_result, distributed)
    except KeyboardInterrupt:
        interrupted = True
        _checkpoint_running(out, [c for c in cases if c.name not in tally.results])
        _stop_now(client, list(tally.futs), worker_pids)
    except Exception as exc:  # the scheduler went away (cancelled futures, a lost comm)
        if not (_scheduler_lost(client, exc) or _lost_by_type(exc)):
            raise
        tally.lost = f"{type(exc).__name__}: {exc}".replace("\n", " ")[:200]
    finally:
        display.close()
        _close_quietly(client, cluster)
        if quiet is not None:
            quiet.restore()
    stopped = interrupted or tally.lost is not None
    res = SweepResult(out=out, results=_final_results(cases, tally, out, stopped),
                      wall_s=time.monotonic() - t0, interrupted=interrupted,
                      scheduler=scheduler or "local", workers=tally.n_workers,
                      meta={"overrides": dict(overrides or {})})
    if compare and not stopped:
        _compare(res, cases, compare_formats)
    from .io.datafile import atomic_write_bytes  # replaces a planted link, never follows it

    atomic_write_bytes(out / "sweep.json",
                       json.dumps(res.to_dict(), indent=1, default=str).encode())
    if interrupted:
        raise KeyboardInterrupt
    if tally.lost is not None:
        raise _lost_error(res, len(cases), scheduler, out, tally.lost)
    return res


def _scheduler_lost(client: Any, exc: BaseException) -> bool:
    """Whether ``exc`` (raised while waiting for results) means that the client lost its
    scheduler, rather than that a case failed."""
    if "scheduler-connection-lost" in str(exc):
        return True
    return getattr(client, "status", "running") not in ("running", "newly-created")


def _lost_by_type(exc: BaseException) -> bool:
    """Whether an exception that escaped the sweep's loop is one of a lost scheduler or
    connection (cancelled futures, a closed comm, a timeout)."""
    names = {t.__name__ for t in type(exc).__mro__}
    return bool(names & {"CancelledError", "FuturesCancelledError", "CommClosedError",
                         "TimeoutError", "OSError", "StreamClosedError"})


class _QuietClientLog:
    """While a sweep uses an existing scheduler: the Dask client's own log of a lost
    connection (its reconnection attempts, with tracebacks) is silenced; the sweep reports
    the loss itself, in one line."""

    NAMES = ("distributed.client",)

    def __init__(self) -> None:
        import logging

        self.levels = {}
        for name in self.NAMES:
            lg = logging.getLogger(name)
            self.levels[name] = lg.level
            lg.setLevel(logging.CRITICAL + 1)

    def restore(self) -> None:
        import logging

        for name, level in self.levels.items():
            logging.getLogger(name).setLevel(level)


def _close_quietly(client: Any, cluster: Any, timeout: float = 30.0) -> None:
    """Close the client and our local cluster; a slow close (a loaded machine, workers
    already killed on an interruption) is not an error of the sweep: its results stand."""
    for obj in (client, cluster):
        if obj is None:
            continue
        try:
            obj.close(timeout=timeout)
        except (TimeoutError, OSError, RuntimeError):
            pass


def _submit_preparation(client: Any, cases: Sequence[Case], out: Path,
                        overrides: dict[str, Any] | None, qname: str) -> dict[Case, Any]:
    """Submit the preparation stages of the cases not finished yet; {case: future}."""
    todo = [c for c in cases if _state_of(out / c.name) in ("new", "broken")]
    ov = dict(overrides or {})
    from .protocols.prepare.limits import limits_config

    limits: dict[str, Any] = {}
    samples: dict[tuple[str, int], Any] = {}
    deps: dict[Case, Any] = {}
    for c in todo:
        # the cases whose limits are one cache entry (the same cloud: sample.limits_seed or
        # their own seed, the same size distribution) share one pair of compactions
        lcfg = limits_config(case_config(c, overrides))
        lkey = json.dumps(lcfg.sample_key(), sort_keys=True)
        lseed = lcfg.sample.seed
        if lkey not in limits:
            # e_max and e_min in two tasks (two workers run them at the same time), then
            # the pair completed (the cache entry written) by a third
            halves = [client.submit(
                prepare_stage, f"limits/{st}", asdict(c), ov, qname, pure=False,
                key=f"vf-prep-{st}-s{lseed}-{uuid.uuid4().hex[:6]}") for st in ("e_max", "e_min")]
            limits[lkey] = client.submit(
                prepare_stage, "limits", asdict(c), ov, qname, after=halves, pure=False,
                key=f"vf-prep-limits-s{lseed}-{uuid.uuid4().hex[:6]}")
        sk = (c.sample, c.seed)
        if sk not in samples:
            samples[sk] = client.submit(
                prepare_stage, "sample", asdict(c), ov, qname, after=limits[lkey],
                pure=False, key=f"vf-prep-{c.sample}-s{c.seed}-{uuid.uuid4().hex[:6]}")
        deps[c] = samples[sk]
    return deps


def _checkpoint_running(out: Path, cases: Sequence[Case], wait: float = 30.0) -> list[str]:
    """Ask every unfinished case that is running to stop with a checkpoint (a stop request in
    its folder, :data:`voidfabric.protocols.runner.STOP_FILE`: the run sees it at the end of
    its segment, wherever it runs), and wait up to ``wait`` seconds for them; returns the cases
    that checkpointed. Cases not running (queued, finished) are left alone."""
    from .protocols.runner import STOP_FILE

    asked = []
    for c in cases:
        folder = out / c.name
        if _state_of(folder) != "busy":  # no live writer: nothing to stop
            continue
        try:
            fd = os.open(folder / STOP_FILE, os.O_WRONLY | os.O_CREAT | os.O_EXCL
                         | getattr(os, "O_NOFOLLOW", 0), 0o644)
            os.close(fd)
            asked.append(c)
        except OSError:
            continue
    done: list[str] = []
    t0 = time.monotonic()
    while asked and time.monotonic() - t0 < wait:
        for c in list(asked):
            try:
                st = json.loads((out / c.name / "status.json").read_text()).get("state")
            except (OSError, ValueError):
                st = None
            if st != "running":
                asked.remove(c)
                done.append(c.name)
        time.sleep(0.2)
    return done


def _stop_now(client: Any, futures: list, pids: list[int]) -> None:
    """On interruption: cancel the cases (so that nothing is rescheduled), then kill our own
    local cluster's worker processes (``pids``) at once: a graceful close would let the running
    cases go on for seconds. Their folders keep their last checkpoint; the next sweep resumes
    them. On an existing cluster (no ``pids``) the cases are only cancelled."""
    import signal

    try:
        client.cancel(futures, force=True)
    except Exception:
        pass
    for pid in pids:
        if pid != os.getpid():
            try:
                os.kill(int(pid), signal.SIGKILL)
            except (OSError, ValueError):
                pass


def _compare(res: SweepResult, cases: Sequence[Case], formats: tuple[str, ...]) -> None:
    folders = [str(res.out / c.name) for c in cases
               if (res.out / c.name / "config.json").is_file()]
    if not folders:
        res.comparison_error = "no case folder to compare"
        return
    try:
        import matplotlib

        matplotlib.use("Agg")
        from ._safefs import staged
        from .plots.report import compare_folders

        with staged(res.out / "comparison", "the comparison") as stage:  # no planted link
            compare_folders(folders, stage, formats=formats)
        res.comparison = res.out / "comparison"
    except Exception as exc:  # the sweep's results stand without the comparison
        res.comparison_error = f"{type(exc).__name__}: {exc}"[:300]
