"""``run_test``: the whole undrained cyclic simple shear test, from nothing to a run folder.

Order of work: create the run folder (config.json) -> e_max / e_min (cached) -> the sample at the
target density (cached) -> preparation.json, the consolidated record and snapshot, a checkpoint
-> cyclic shear segments (:class:`voidfabric.protocols.cyclic.ShearLoop`), with a checkpoint every
``checkpoint_every`` wall-clock seconds -> the final snapshot, status "finished".

Checkpoints are taken only between segments, and segments are scheduled from the simulation
state alone (never from the wall clock), so a resumed run performs exactly the same engine
calls from the checkpoint on and writes the same records, bit for bit, as a run never
interrupted. On resume, records, events and snapshots written after the checkpoint are dropped
and regenerated. A run killed before its first checkpoint restarts from the preparation (which
is deterministic and cached).

SIGINT (Ctrl-C) sets a flag; the loop then writes a checkpoint, marks the run "stopped"
(reason "interrupted") and raises :class:`RunInterrupted`. A second Ctrl-C interrupts at once.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..config import RunConfig
from ..errors import ConfigError, RunStoreError
from ..store import Run, RunWriter, load_run
from . import _engine as eng
from .cyclic import ShearLoop, ShearState
from .prepare import prepare_sample

__all__ = ["RunInterrupted", "run_test", "default_out"]


class RunInterrupted(KeyboardInterrupt):
    """The run was interrupted (SIGINT); ``path`` is its folder, ``checkpoint`` whether saved."""

    def __init__(self, path: Path, checkpoint: bool) -> None:
        super().__init__(str(path))
        self.path = path
        self.checkpoint = checkpoint


def default_out(cfg: RunConfig, root: str | Path = "runs") -> Path:
    """A new folder ``runs/<case>`` (``<case>-2``, ``-3``... if taken); never an existing one."""
    root = Path(root)
    base = root / cfg.case_name
    p, k = base, 1
    while p.exists():
        k += 1
        p = root / f"{cfg.case_name}-{k}"
    return p


def _as_config(config: Any, overrides: dict[str, Any]) -> RunConfig:
    overrides = dict(overrides)
    sample = overrides.pop("sample", None)
    quick = bool(overrides.pop("quick", False))
    if sample is not None and not isinstance(sample, str):
        raise ConfigError(f"sample = {sample!r}: expected a preset name (Dr46, Dr62, Dr74)")
    if config is None:
        cfg = RunConfig.from_preset(sample=sample, quick=quick)
    elif sample is not None or quick:
        raise ConfigError("sample / quick presets cannot be combined with a config")
    elif isinstance(config, RunConfig):
        cfg = config
    elif isinstance(config, (str, Path)):
        cfg = RunConfig.from_toml(config)
    elif isinstance(config, dict):
        cfg = RunConfig.from_dict(config)
    else:
        raise ConfigError(f"config = {config!r}: expected a RunConfig, a TOML path or a dict")
    if overrides:
        cfg = cfg.with_overrides(**overrides)
    return cfg


class _Interrupt:
    """SIGINT -> a flag (main thread only); a second SIGINT raises KeyboardInterrupt."""

    def __init__(self) -> None:
        self.flag = False
        self._old: Any = None

    def __enter__(self) -> _Interrupt:
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def _handler(self, signum: int, frame: Any) -> None:
        if self.flag:
            raise KeyboardInterrupt
        self.flag = True

    def __exit__(self, *exc: Any) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)


class _Session:
    """Glue between the shear loop and the run store (buffered records, checkpoints)."""

    def __init__(self, writer: RunWriter, cfg: RunConfig, report: Callable | None) -> None:
        self.writer = writer
        self.cfg = cfg
        self.buffer: list[dict[str, Any]] = []
        self.last_flush = time.monotonic()
        self.report = report
        self.wall0 = time.monotonic()
        self.wall_before = 0.0  # wall seconds spent in earlier sessions of this run
        self.loop: ShearLoop | None = None
        self.sim: Any = None
        self.prep_info: dict[str, Any] = {}

    # sink of the shear loop
    def sink(self, kind: str, payload: dict[str, Any]) -> None:
        if kind == "record":
            self.buffer.append(payload)
            if len(self.buffer) >= 64 or time.monotonic() - self.last_flush > 2.0:
                self.flush()
        elif kind == "snapshot":
            self.flush()
            self.writer.add_snapshot(payload["snapshot"], step=payload["step"], t=payload["t"],
                                     gamma=payload["gamma"], reason=payload["reason"],
                                     record=payload["record"])
        elif kind == "event":
            self.flush()
            self.writer.add_event(payload)

    def flush(self) -> None:
        if self.buffer:
            self.writer.append_records(self.buffer)
            self.buffer = []
        self.last_flush = time.monotonic()

    def wall(self) -> float:
        return self.wall_before + time.monotonic() - self.wall0

    def checkpoint(self) -> None:
        assert self.loop is not None
        self.flush()
        self.writer.write_checkpoint({
            "engine": eng.state_of(self.sim),
            "shear": self.loop.state,
            "wall_elapsed": self.wall(),
            "preparation": self.prep_info,
        })
        self.status("running", "checkpoint")

    def status(self, state: str, reason: str, **extra: Any) -> None:
        loop = self.loop
        info: dict[str, Any] = {"wall_elapsed": self.wall()}
        if loop is not None:
            st = loop.state
            info.update(step=int(self.sim.step_count), cycle=st.cycle, post_cycle=st.post_cycle,
                        half_cycle=st.half_cycle, gamma=st.gamma, liquefied=st.liquefied,
                        cycles_to_liquefaction=st.cycle_liq if st.liquefied else None,
                        records=st.records, max_reversal_overshoot=st.max_abs_overshoot)
        info.update(extra)
        self.writer.set_status(state, reason, **info)


def run_test(config: RunConfig | str | Path | dict | None = None, out: str | Path | None = None,
             *, resume: bool = False, progress: bool | Callable[[dict[str, Any]], None] = False,
             **overrides: Any) -> Run:
    """Run (or, with ``resume=True``, continue) the cyclic simple shear test; return the Run.

    ``config``: a RunConfig, a TOML path, a nested dict, or None (the default case, Dr62 at
    CSR 0.25, or the preset named by ``sample="Dr46"|"Dr62"|"Dr74"`` / ``quick=True``);
    ``overrides`` as in :meth:`RunConfig.with_overrides` (``csr=0.28``,
    ``particles=1000``, ``**{"test.post_cycles": 5}``). ``out``: the run folder (default a new
    folder under ``runs/`` named after the case; an existing non-empty folder is refused). With
    ``resume=True``, ``out`` is the folder to continue and ``config``/``overrides`` must be empty.
    ``progress``: True for the terminal display, or a callable receiving progress dicts.
    Raises RunInterrupted on SIGINT (after a checkpoint), ConfigError / RunStoreError on bad
    input.
    """
    if callable(progress):
        report: Callable | None = progress
        reporter = None
    elif progress:
        from .progress import Reporter

        reporter = Reporter()
        report = reporter.update
    else:
        report = reporter = None
    try:
        return _run(config, out, resume, report, overrides)
    finally:
        if reporter is not None:
            reporter.close()


def _run(config: Any, out: Any, resume: bool, report: Callable | None,
         overrides: dict[str, Any]) -> Run:
    checkpoint = None
    if resume:
        if out is None:
            raise ConfigError("resume: the run folder to continue is required")
        if config is not None or overrides:
            raise ConfigError("resume: the configuration comes from the run folder; "
                              "give no config or overrides")
        writer = RunWriter.reopen(out)
        cfgd = writer.read_config()
        try:
            cfg = RunConfig.from_resolved({k: v for k, v in cfgd.items()})
        except ConfigError as exc:
            raise RunStoreError(f"{Path(out) / 'config.json'}: {exc}") from None
        checkpoint = writer.read_checkpoint()
        writer.restore(checkpoint)
    else:
        cfg = _as_config(config, overrides)
        path = Path(out) if out is not None else default_out(cfg)
        writer = RunWriter.create(path, cfg.resolved())
    sess = _Session(writer, cfg, report)
    path = writer.path
    if checkpoint is not None:
        sess.wall_before = float(checkpoint.get("wall_elapsed", 0.0))

    with _Interrupt() as intr:
        def check() -> None:
            if intr.flag:
                sess.status("stopped", "interrupted during preparation")
                raise RunInterrupted(path, checkpoint=False)

        def prep_progress(info: dict[str, Any]) -> None:
            if report is not None:
                report(dict(info, elapsed=sess.wall(), liquefied=False))

        try:
            if checkpoint is None:
                writer.set_status("running", "preparation")
                prepared = prepare_sample(cfg, progress=prep_progress, check=check)
                sess.prep_info = prepared.info
                writer.write_preparation(prepared.info)
                sess.sim = prepared.simulation(cfg.numerics.threads)
                sess.loop = ShearLoop(cfg, sess.sim, None, sess.sink)
                sess.checkpoint()  # phase end: prepared, before shearing
            else:
                sess.prep_info = checkpoint.get("preparation", {})
                sess.sim = eng.restore(checkpoint["engine"], cfg.numerics.threads)
                state: ShearState = checkpoint["shear"]
                sess.loop = ShearLoop(cfg, sess.sim, state, sess.sink)
                sess.status("running", "resumed")
            loop = sess.loop
            last_ck = time.monotonic()
            last_report = 0.0
            while not loop.state.done:
                loop.advance()
                if intr.flag:
                    sess.checkpoint()
                    sess.status("stopped", "interrupted")
                    raise RunInterrupted(path, checkpoint=True)
                now = time.monotonic()
                if now - last_ck >= cfg.checkpoint_every:
                    sess.checkpoint()
                    last_ck = now
                if report is not None and now - last_report > 0.25:
                    last_report = now
                    report(_progress_info(sess))
            loop.finish()
            sess.flush()
            sess.status("finished", loop.state.stop_reason)
            if report is not None:
                report(dict(_progress_info(sess), phase="finished"))
        except RunInterrupted:
            sess.flush()
            raise
        except BaseException as exc:
            sess.flush()
            if not isinstance(exc, KeyboardInterrupt):
                try:
                    sess.status("stopped", f"error: {type(exc).__name__}: {exc}"[:300])
                except Exception:  # noqa: BLE001
                    pass
            raise
    return load_run(path)


def _progress_info(sess: _Session) -> dict[str, Any]:
    loop = sess.loop
    assert loop is not None
    st, m = loop.state, loop.last_meas
    info: dict[str, Any] = {
        "phase": "shear" if not st.liquefied else "post-liquefaction",
        "cycle": st.cycle, "post_cycle": st.post_cycle, "half_cycle": st.half_cycle,
        "gamma": st.gamma, "liquefied": st.liquefied, "elapsed": sess.wall(),
        "post_cycles": sess.cfg.test.post_cycles, "step": int(sess.sim.step_count),
        "sigma0": sess.cfg.test.sigma_v0,
    }
    if m is not None:
        info.update(sigma_yy=m.syy, tau=m.tau, Z=m.Z)
    return info
