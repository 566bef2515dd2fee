"""``run_test``: the whole undrained cyclic simple shear test, from nothing to a run folder.

Order of work: create the run folder (config.json, with the record schedule) -> e_max / e_min
(cached) -> the sample at the target density (cached) -> preparation.json -> the shear loop:
the controller (:class:`voidfabric.protocols.cyclic.ShearController`) runs engine segments and
emits events; after each segment the writers (:mod:`.writers`) whose triggers fire record the
series, snapshots, events and checkpoints -> status "finished".

The loop, like HOOMD-blue's ``Simulation.run`` over its operations: each segment ends at the
smallest horizon of the writers' triggers, at a controller event, or after
``numerics.chunk_steps`` steps. Segment ends depend on the simulation state and the triggers'
(checkpointed) state only, never on the wall clock, so a resumed run performs exactly the same
engine calls from its checkpoint on and writes the same records, bit for bit, as a run never
interrupted. On resume, records, events and snapshots written after the checkpoint are dropped
and regenerated. A run killed before its first checkpoint restarts from the preparation (which
is deterministic and cached).

Signals: SIGINT (Ctrl-C), SIGTERM (a scheduler's stop) and SIGHUP (a closed terminal) set a flag;
at the end of the current segment the loop writes a checkpoint, marks the run "interrupted"
(reason: the signal's name) and raises :class:`RunInterrupted` (the CLI exits 128 + the signal
number: 130, 143, 129). A second signal interrupts at once. During the preparation the flag is
checked between the preparation's own steps.

Failures: an unphysical state (:class:`voidfabric.protocols.cyclic.UnphysicalState`) or a
record that cannot be computed (:class:`voidfabric.protocols.writers.RecordError`) stops the run
with status "failed" and its one-line message; the records before it stay. The run folder's
writer is closed in every case.
"""

from __future__ import annotations

import json
import signal
import stat
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..config import RunConfig
from ..errors import ConfigError, RunStoreError
from ..store import Run, RunWriter, load_run
from .cyclic import RunFailed, ShearController, ShearState
from .prepare import Prepared, prepare_sample, to_shearing_timestep
from .progress import ProgressEvent
from .writers import (
    SERIES_SCHEMA,
    CheckpointWriter,
    EventWriter,
    Frame,
    SeriesWriter,
    SnapshotWriter,
    Writer,
    resolve_schedule,
    schedule_triggers,
)

__all__ = ["RunInterrupted", "run_test", "default_out"]

#: the signals handled like Ctrl-C
SIGNALS = tuple(s for s in (getattr(signal, n, None) for n in ("SIGINT", "SIGTERM", "SIGHUP"))
                if s is not None)


class RunInterrupted(KeyboardInterrupt):
    """The run was interrupted by ``signum``; ``path`` is its folder, ``checkpoint`` whether a
    checkpoint was saved. ``exit_code`` = 128 + signum."""

    def __init__(self, path: Path, checkpoint: bool, signum: int = signal.SIGINT) -> None:
        super().__init__(str(path))
        self.path = path
        self.checkpoint = checkpoint
        self.signum = int(signum)

    @property
    def signal_name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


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


#: a file a sweep writes into a run folder to ask the run, wherever it runs, to stop at the end
#: of its segment with a checkpoint, as on SIGTERM (a run in a worker thread receives no signal)
STOP_FILE = "stop.request"


def stop_requested(path: Path) -> bool:
    """Whether ``path`` holds a stop request (:data:`STOP_FILE`, a regular file)."""
    try:
        return stat.S_ISREG((path / STOP_FILE).lstat().st_mode)
    except OSError:
        return False


class _Signals:
    """SIGINT / SIGTERM / SIGHUP -> a flag holding the signal (main thread only); a second
    signal raises KeyboardInterrupt at once."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _Signals:
        if threading.current_thread() is threading.main_thread():
            for s in SIGNALS:
                self._old[s] = signal.signal(s, self._handler)
        return self

    def _handler(self, signum: int, frame: Any) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum

    def __exit__(self, *exc: Any) -> None:
        for s, old in self._old.items():
            signal.signal(s, old)
        self._old = {}


def run_test(config: RunConfig | str | Path | dict | None = None, out: str | Path | None = None,
             *, resume: bool = False, progress: bool | Callable[[ProgressEvent], None] = False,
             prepared: Prepared | None = None, **overrides: Any) -> Run:
    """Run (or, with ``resume=True``, continue) the cyclic simple shear test; return the Run.

    ``config``: a RunConfig, a TOML path, a nested dict, or None (the default case, Dr62 at
    CSR 0.25, or the preset named by ``sample="Dr46"|"Dr62"|"Dr74"`` / ``quick=True``);
    ``overrides`` as in :meth:`RunConfig.with_overrides` (``csr=0.28``,
    ``particles=1000``, ``**{"test.post_cycles": 5}``). ``out``: the run folder (default a new
    folder under ``runs/`` named after the case; an existing non-empty folder is refused). With
    ``resume=True``, ``out`` is the folder to continue and ``config``/``overrides`` must be empty.
    ``progress``: True for the terminal display, or a callable receiving each
    :class:`~.progress.ProgressEvent`.
    ``prepared``: shear this consolidated sample (a :class:`~.prepare.Prepared`, e.g. from
    :func:`~.prepare.prepare_sample` or a cache entry) instead of preparing one; it must have
    the configuration's particle count. With the automatic timestep it is sheared at the
    configuration's ``numerics.dt_safety``, whatever factor prepared it (the timestep study
    shears one sample at several factors). Its preparation record is kept with
    ``"given": true``; resumes need nothing more (the checkpoint holds the state).
    Raises RunInterrupted on SIGINT / SIGTERM / SIGHUP (after a checkpoint), RunFailed when the
    run cannot go on (status "failed"), ConfigError / RunStoreError on bad input.
    """
    if callable(progress):
        report: Callable[[ProgressEvent], None] | None = progress
        reporter = None
    elif progress:
        from .progress import Reporter

        reporter = Reporter()
        report = reporter.update
    else:
        report = reporter = None
    try:
        return _run(config, out, resume, report, overrides, prepared)
    finally:
        if reporter is not None:
            reporter.close()


class _Session:
    """One run: the store, the controller, the writers, the wall clock."""

    def __init__(self, store: RunWriter, cfg: RunConfig, schedule: dict[str, Any],
                 report: Callable | None) -> None:
        self.store = store
        self.cfg = cfg
        self.report = report
        self.wall0 = time.monotonic()
        self.wall_before = 0.0  # wall seconds spent in earlier sessions of this run
        self.prep_info: dict[str, Any] = {}
        self.controller: ShearController | None = None
        triggers = schedule_triggers(schedule)
        self.series = SeriesWriter(triggers["series"], store.append_records,
                                   n_records=store.n_records)
        self.checkpointer = CheckpointWriter(triggers["checkpoint"], self._save_checkpoint,
                                             self.payload, self.series)
        self.writers: list[Writer] = [
            self.series,
            SnapshotWriter(triggers["snapshots"], store.add_snapshot, self.series),
            EventWriter(triggers["events"], store.add_event, self.series),
            self.checkpointer,
        ]
        self.serial = 0

    def wall(self) -> float:
        return self.wall_before + time.monotonic() - self.wall0

    def payload(self) -> dict[str, Any]:
        """The checkpoint: plain data only."""
        ctl = self.controller
        assert ctl is not None
        return {"engine": ctl.sim.get_state(), "shear": ctl.state.to_dict(),
                "writers": {w.name: w.state() for w in self.writers},
                "wall_elapsed": self.wall(), "preparation": self.prep_info}

    def _save_checkpoint(self, payload: dict[str, Any]) -> None:
        """Write the checkpoint, then status.json with the progress it holds (a reader of the
        folder sees the step and cycle of the last checkpoint, not the preparation's)."""
        self.store.write_checkpoint(payload)
        self.status("running", "shearing")

    def restore_writers(self, states: dict[str, Any]) -> None:
        for w in self.writers:
            w.load_state(states.get(w.name, {}))

    def status(self, state: str, reason: str, **extra: Any) -> None:
        info: dict[str, Any] = {"wall_elapsed": self.wall()}
        ctl = self.controller
        if ctl is not None:
            st = ctl.state
            info.update(step=int(ctl.sim.step_count), cycle=st.cycle, post_cycle=st.post_cycle,
                        half_cycle=st.half_cycle, gamma=st.gamma, liquefied=st.liquefied,
                        cycles_to_liquefaction=st.cycle_liq if st.liquefied else None,
                        records=self.series.n_records,
                        max_reversal_overshoot=st.max_abs_overshoot,
                        engine_threads={str(k): v for k, v in sorted(
                            getattr(ctl.sim, "steps_by_threads", {}).items())})
        info.update(extra)
        self.store.set_status(state, reason, **info)

    def emit(self, events: list[dict[str, Any]]) -> None:
        """Build the frame of the current state and run the writers whose triggers fire."""
        from ..fabric import describe

        ctl = self.controller
        assert ctl is not None
        self.serial += 1
        tick = ctl.tick(tuple(e["kind"] for e in events), self.serial, self.wall())
        frame = Frame(tick, ctl, events, describe)
        frame.ensure_record = self.series.write
        for w in self.writers:
            if w.trigger(tick):
                w.write(frame)

    def loop(self, interrupted: Callable[[], int | None]) -> None:
        """Run the shear to its end: segments, writers. ``interrupted()`` returns the number
        of a signal received (then: checkpoint, status "interrupted", RunInterrupted)."""
        ctl = self.controller
        assert ctl is not None
        events = ctl.start()
        if events:
            self.emit(events)  # the consolidated state: record, snapshot, checkpoint
        last_report = 0.0
        while not ctl.state.done:
            self.emit(ctl.advance(self.horizon()))
            signum = interrupted()
            if signum is not None and not ctl.state.done:
                self.checkpointer.write()
                self.status("interrupted", signal.Signals(signum).name)
                raise RunInterrupted(self.store.path, checkpoint=True, signum=signum)
            now = time.monotonic()
            if self.report is not None and now - last_report > 0.25:
                last_report = now
                self.report(_progress_info(self))
        for w in self.writers:
            w.flush()

    def horizon(self) -> int | None:
        """Steps to the next segment end the writers' triggers ask for (None: no bound)."""
        ctl = self.controller
        assert ctl is not None
        tick = ctl.tick((), self.serial)
        hs = [h for h in (w.trigger.horizon(tick) for w in self.writers) if h is not None]
        return min(hs) if hs else None


def _run(config: Any, out: Any, resume: bool, report: Callable | None,
         overrides: dict[str, Any], prepared: Prepared | None = None) -> Run:
    checkpoint = None
    if resume:
        if out is None:
            raise ConfigError("resume: the run folder to continue is required")
        if config is not None or overrides or prepared is not None:
            raise ConfigError("resume: the configuration and sample come from the run folder; "
                              "give no config, overrides or prepared sample")
        store = RunWriter.reopen(out)
        if _recorded_state(store.path) == "finished":
            # checked again under the lock: the run may have finished since the caller looked,
            # and restoring its last checkpoint would take records back and run them again
            store.close()
            return load_run(store.path)
    else:
        cfg = _as_config(config, overrides)
        if prepared is not None:
            _check_given(prepared, cfg)
        path = Path(out) if out is not None else default_out(cfg)
        schedule = resolve_schedule(cfg.records, cfg.checkpoint_every)
        resolved = cfg.resolved()
        resolved["records"]["schedule"] = schedule
        store = RunWriter.create(path, resolved, SERIES_SCHEMA)  # with the units
    # signals are caught until the folder is closed: one that comes after the last record
    # waits for the store to close instead of cutting its files short
    with _Signals() as sig:
        try:
            if resume:
                cfgd = store.read_config()
                try:
                    cfg = RunConfig.from_resolved(cfgd)
                except ConfigError as exc:
                    raise RunStoreError(f"{Path(out) / 'config.json'}: {exc}") from None
                schedule = resolve_schedule(cfg.records, cfg.checkpoint_every)
                checkpoint = store.read_checkpoint()
                store.restore(checkpoint)
            sess = _Session(store, cfg, schedule, report)
            if checkpoint is not None:
                sess.wall_before = float(checkpoint.get("wall_elapsed", 0.0))
            _shear(sess, checkpoint, sig, prepared)
        finally:
            store.close()
    return load_run(store.path)


def _check_given(prepared: Any, cfg: RunConfig) -> None:
    """A given prepared sample must be a Prepared with the configuration's particle count."""
    if not isinstance(prepared, Prepared):
        raise ConfigError(f"run_test: prepared must be a voidfabric Prepared sample, got "
                          f"{type(prepared).__name__}")
    n = len(prepared.state.get("rad", ()))
    if n != cfg.sample.n_particles:
        raise ConfigError(f"run_test: the prepared sample has {n} particles, the "
                          f"configuration sample.n_particles = {cfg.sample.n_particles}")


def _recorded_state(path: Path) -> str | None:
    """The state written in a run folder's status.json (None when unreadable)."""
    try:
        return json.loads((path / "status.json").read_text()).get("state")
    except (OSError, ValueError, AttributeError):
        return None


def software() -> dict[str, Any]:
    """What made a run, for its records: the package version, the fingerprint of the engine's
    code (the one in every preparation cache key) and, where the package runs from a git
    checkout, its commit and whether the checkout had uncommitted changes (else None)."""
    import subprocess

    from .._version import __version__
    from .prepare.cache import _engine_fingerprint

    here = Path(__file__).resolve().parent
    commit: str | None = None
    dirty: bool | None = None
    try:
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "--short=12", "HEAD"],
                             capture_output=True, text=True, timeout=5, check=False)
        if out.returncode == 0 and out.stdout.strip():
            commit = out.stdout.strip()
            st = subprocess.run(["git", "-C", str(here), "status", "--porcelain",
                                 "--untracked-files=no", "--", str(here.parent)],
                                capture_output=True, text=True, timeout=5, check=False)
            dirty = bool(st.stdout.strip()) if st.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        pass
    return {"voidfabric": __version__, "engine": _engine_fingerprint(), "commit": commit,
            "dirty": dirty}


def _shear(sess: _Session, checkpoint: dict[str, Any] | None, sig: _Signals,
           given: Prepared | None = None) -> None:
    cfg, store, report = sess.cfg, sess.store, sess.report
    path = store.path
    def check() -> None:
        if sig.signum is not None:
            sess.status("interrupted", f"{signal.Signals(sig.signum).name} during "
                                       "preparation")
            raise RunInterrupted(path, checkpoint=False, signum=sig.signum)

    def prep_progress(info: ProgressEvent) -> None:
        if report is not None:
            report(info.with_(elapsed=sess.wall(), liquefied=False))

    try:
        if checkpoint is None:
            store.set_status("running", "preparation")
            if given is None:
                prepared = prepare_sample(cfg, progress=prep_progress, check=check)
            else:
                prepared = Prepared(state=given.state, info=dict(given.info, given=True))
            sim = prepared.simulation(cfg.numerics.threads)
            # the shear's timestep factor (a given sample may come from another) and
            # its floor (prepared states keep the preparation's, 1e-3 of r_min)
            to_shearing_timestep(sim, cfg)
            # the timestep the shear starts with (s): with the automatic timestep it
            # follows the contact stiffness at each neighbour-list rebuild
            sess.prep_info = dict(prepared.info, shear_dt_start=float(sim.dt),
                                  software=software())
            store.write_preparation(sess.prep_info)
            sess.controller = ShearController(cfg, sim)
            sess.status("running", "shearing")
        else:
            from ..dem import Simulation

            sess.prep_info = checkpoint.get("preparation", {})
            sim = Simulation.from_state(checkpoint["engine"], threads=cfg.numerics.threads)
            state = ShearState.from_dict(checkpoint["shear"])
            sess.controller = ShearController(cfg, sim, state)
            sess.restore_writers(checkpoint.get("writers", {}))
            sess.status("running", "resumed")
        ctl = sess.controller
        sess.loop(lambda: sig.signum or (signal.SIGTERM if stop_requested(path) else None))
        sess.status("finished", ctl.state.stop_reason)
        if report is not None:
            report(_progress_info(sess).with_(phase="finished"))
    except RunInterrupted:
        sess.series.flush()
        raise
    except RunFailed as exc:
        sess.series.flush()
        sess.status("failed", str(exc))
        raise
    except BaseException as exc:
        try:
            sess.series.flush()
            if isinstance(exc, KeyboardInterrupt):
                sess.status("interrupted", "KeyboardInterrupt")
            else:
                sess.status("failed", f"error: {type(exc).__name__}: {exc}"[:300])
        except Exception:  # noqa: BLE001 - keep the original error
            pass
        raise


def _progress_info(sess: _Session) -> ProgressEvent:
    """The shear's progress: the controller's state and its last measurement."""
    ctl = sess.controller
    assert ctl is not None
    st, m = ctl.state, ctl.latest
    return ProgressEvent(
        phase="shear" if not st.liquefied else "post-liquefaction",
        cycle=st.cycle, post_cycle=st.post_cycle, half_cycle=st.half_cycle,
        gamma=st.gamma, liquefied=st.liquefied, elapsed=sess.wall(),
        post_cycles=sess.cfg.test.post_cycles, step=int(ctl.sim.step_count),
        sigma0=sess.cfg.test.sigma_v0, sigma_yy=m.sigma_yy, tau=m.tau, Z=m.Z)
