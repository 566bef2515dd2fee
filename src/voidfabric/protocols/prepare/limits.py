"""e_max and e_min of a configuration's sample: the two limits compactions (cached).

The cloud consolidated with the very high friction ``sample.emax_friction`` gives the loosest
state e_max, with ``sample.emin_friction`` the densest, e_min (:func:`void_ratio_limits`). The
two compactions are independent: they may run at the same time in two threads of one engine
thread each (:func:`_concurrent`, forced by ``voidfabric.protocols.prepare.CONCURRENT_LIMITS``),
the same bits as one after the other. Each keeps its own progress file.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any, overload

from ...config import RunConfig
from ..progress import ProgressEvent
from .cache import _cache_file, _cache_read, _cache_write, _key_hash
from .consolidation import Check, Progress
from .errors import PreparationError
from .journal import _Journal
from .stages import _checkpoint_every, _Stages

__all__ = ["LIMIT_STAGES", "MIN_RANGE_TOLERANCES", "CompactionResult", "LimitStage", "Limits",
           "check_limits_range", "limits_config", "void_ratio_limits"]

#: e_max - e_min must span at least this many e_tolerance (else Dr cannot be resolved)
MIN_RANGE_TOLERANCES = 5.0
LIMIT_STAGES = ("e_max", "e_min")


@dataclass(frozen=True)
class CompactionResult:
    """The state at the end of one limits compaction (SI): the consolidation's end
    (:func:`~.consolidation.consolidate`) and the friction it ran with.

    steps : engine steps of the compaction. sigma_xx, sigma_yy : stresses (Pa).
    unbalanced_force : unbalanced-force ratio (-). void_ratio : e (-). Z : coordination
    number (-). friction : the preparation friction (-).
    """

    steps: int
    sigma_xx: float
    sigma_yy: float
    unbalanced_force: float
    void_ratio: float
    Z: float
    friction: float

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CompactionResult:
        """From the plain form of a cache entry or progress file (:meth:`to_dict`)."""
        return cls(steps=int(d["steps"]), sigma_xx=d["sigma_xx"], sigma_yy=d["sigma_yy"],
                   unbalanced_force=d["unbalanced_force"], void_ratio=d["void_ratio"],
                   Z=d["Z"], friction=d["friction"])

    def to_dict(self) -> dict[str, Any]:
        """Plain data, as the cache entry and the preparation record hold it."""
        return asdict(self)


@dataclass(frozen=True)
class Limits:
    """e_max and e_min of a configuration's sample, with the two compactions that gave them.

    ``e_max`` / ``e_min``: the void ratios (-); ``e_max_compaction`` / ``e_min_compaction``:
    the compactions at ``sample.emax_friction`` / ``emin_friction``; ``key``: the
    configuration key of the cache entry; ``cached``: read from the cache; ``cache_file``:
    the entry's path (None when the cache could not be written).
    """

    e_max: float
    e_min: float
    e_max_compaction: CompactionResult
    e_min_compaction: CompactionResult
    key: dict[str, Any]
    cached: bool
    cache_file: str | None

    def compaction(self, stage: str) -> CompactionResult:
        """The compaction of ``stage`` (one of :data:`LIMIT_STAGES`)."""
        if stage not in LIMIT_STAGES:
            raise ValueError(f"Limits.compaction: stage {stage!r} must be one of {LIMIT_STAGES}")
        return self.e_max_compaction if stage == "e_max" else self.e_min_compaction

    def entry(self) -> dict[str, Any]:
        """The cache entry's plain form: the two void ratios, each compaction under its
        entry name ("emax", "emin") and the key."""
        return {"e_max": self.e_max, "e_min": self.e_min,
                "emax": self.e_max_compaction.to_dict(),
                "emin": self.e_min_compaction.to_dict(), "key": self.key}

    @classmethod
    def from_entry(cls, entry: dict[str, Any], cached: bool, cache_file: str | None
                   ) -> Limits:
        """From a cache entry (:meth:`entry`); KeyError or TypeError when it is not one."""
        return cls(e_max=entry["e_max"], e_min=entry["e_min"],
                   e_max_compaction=CompactionResult.from_dict(entry["emax"]),
                   e_min_compaction=CompactionResult.from_dict(entry["emin"]),
                   key=entry["key"], cached=cached, cache_file=cache_file)

    def to_dict(self) -> dict[str, Any]:
        """The preparation record's form: the cache entry without its key, with ``cached``
        and ``cache_file``."""
        out = {k: v for k, v in self.entry().items() if k != "key"}
        return dict(out, cached=self.cached, cache_file=self.cache_file)


@dataclass(frozen=True)
class LimitStage:
    """One limits compaction run alone (``void_ratio_limits(only=...)``): its stage name
    (one of :data:`LIMIT_STAGES`), its result, and whether the pair was cached already."""

    stage: str
    result: CompactionResult
    cached: bool


def _concurrent(cfg: RunConfig) -> bool:
    """Whether the two limits compactions run at the same time: with the automatic thread
    count, when this process has at least two CPUs to itself (a sweep's share, see
    :mod:`voidfabric.dem.threads`), the machine is not already busy, and one compaction
    could use at most two threads (:func:`~voidfabric.dem.threads.candidate_threads`).

    Why: with e_max taking 222,000 steps and e_min 416,000 (the default case), the pair on
    one thread each, then e_min alone on the automatic count, takes 222 + 194 / S2 units
    against 638 / S2 one after the other (S2 = the two-thread speed-up): less whenever
    S2 < 2, i.e. always. With more threads available (S of 3 or more threads can exceed 2)
    the compactions keep running one after the other on all of them."""
    from .. import prepare as package  # the setting lives where users (and tests) set it

    forced = package.CONCURRENT_LIMITS
    if forced is not None:
        return bool(forced)
    if cfg.numerics.threads is not None:
        return False
    from ...dem import threads as policy

    if policy.max_threads() < 2 or policy.machine_busy():
        return False
    return max(policy.candidate_threads(cfg.sample.n_particles)) <= 2


def limits_config(cfg: RunConfig) -> RunConfig:
    """The configuration whose cloud gives ``cfg``'s limits: ``cfg`` itself, or the same
    material and size distribution with ``sample.limits_seed`` as its seed (so every seed
    that names it shares one cache entry of e_max and e_min) and
    :attr:`~voidfabric.config.RunConfig.limits_particles` disks (a sample larger than the
    reference takes the limits of the reference size's cloud: one cache entry with the
    sample of that size)."""
    ls = cfg.sample.limits_seed
    seed = cfg.sample.seed if ls is None else ls
    n = cfg.limits_particles
    if seed == cfg.sample.seed and n == cfg.sample.n_particles:
        return cfg
    return cfg.with_overrides(**{"sample.seed": seed, "sample.limits_seed": "auto",
                                 "sample.n_particles": n, "sample.limits_particles": "auto"})


@overload
def void_ratio_limits(cfg: RunConfig, *, progress: Progress = None, check: Check = None,
                      use_cache: bool = True, checkpoint_every: float | None = None,
                      only: None = None) -> Limits: ...


@overload
def void_ratio_limits(cfg: RunConfig, *, progress: Progress = None, check: Check = None,
                      use_cache: bool = True, checkpoint_every: float | None = None,
                      only: str) -> LimitStage: ...


def void_ratio_limits(cfg: RunConfig, *, progress: Progress = None, check: Check = None,
                      use_cache: bool = True, checkpoint_every: float | None = None,
                      only: str | None = None) -> Limits | LimitStage:
    """e_max and e_min of the configuration's sample (cached); see the package docstring.

    The two compactions are independent: they run at the same time when :func:`_concurrent`
    says so (progress then reports both, phase "e_max + e_min"), else one after the other;
    the results are the same bits either way. Each keeps its own progress file
    (``limits/<key>-e_max.partial``, ``-e_min``), so an interrupted pair continues where each
    one was.

    ``checkpoint_every``: wall-clock seconds between saves of the progress inside a stage
    (default ``cfg.checkpoint_every``). Returns the :class:`Limits`. Raises PreparationError
    when e_max - e_min is too small to resolve a relative density (too few particles).

    ``only="e_max"`` or ``"e_min"``: run that compaction alone (unless the limits are cached)
    and keep its result in its progress file, for the call that completes the pair: a sweep
    runs the two in two worker processes. Returns a :class:`LimitStage` then.
    """
    if only is not None and only not in LIMIT_STAGES:
        raise ValueError(f"void_ratio_limits: only = {only!r} must be one of {LIMIT_STAGES}")
    cfg = limits_config(cfg)
    key = cfg.sample_key()
    h = _key_hash("limits", key)
    if use_cache:
        hit = _cached(h)
        if hit is not None:
            if only is not None:
                return LimitStage(stage=only, result=hit.compaction(only), cached=True)
            return hit
    s = cfg.sample
    frictions = {"e_max": s.emax_friction, "e_min": s.emin_friction}
    every = _checkpoint_every(cfg, checkpoint_every)
    together = only is None and _concurrent(cfg)
    journals = {st: _Journal("limits", f"{h}-{st}", every, 1 if together else cfg.numerics.threads,
                             enabled=use_cache) for st in LIMIT_STAGES}
    todo = [st for st in LIMIT_STAGES if st not in journals[st].data["done"]]
    if only is not None:
        if only in todo:
            _compact(cfg, only, frictions[only], journals[only], progress, check)
        return LimitStage(stage=only, cached=False,
                          result=CompactionResult.from_dict(journals[only].data["done"][only]))
    if together and len(todo) == 2:
        _compact_together(cfg, todo, frictions, journals, progress, check)
    else:
        for st in todo:
            journals[st].threads = cfg.numerics.threads
            _compact(cfg, st, frictions[st], journals[st], progress, check)
    done = {st: CompactionResult.from_dict(journals[st].data["done"][st]) for st in LIMIT_STAGES}
    check_limits_range(cfg, done["e_max"].void_ratio, done["e_min"].void_ratio)
    fresh = Limits(e_max=done["e_max"].void_ratio, e_min=done["e_min"].void_ratio,
                   e_max_compaction=done["e_max"], e_min_compaction=done["e_min"], key=key,
                   cached=False, cache_file=None)
    entry = fresh.entry()
    path = _cache_write("limits", h, entry, entry)
    for j in journals.values():
        j.remove()
    return replace(fresh, cache_file=None if path is None else str(path))


def _cached(h: str) -> Limits | None:
    """The cached limits of key hash ``h``, or None (missing, damaged, or not an entry of
    limits: then they are computed again and the entry replaced)."""
    hit = _cache_read("limits", h)
    if hit is None:
        return None
    try:
        return Limits.from_entry(hit, cached=True, cache_file=_cache_file("limits", h))
    except (KeyError, TypeError, ValueError):
        return None


def _compact(cfg: RunConfig, stage: str, friction: float, journal: _Journal,
             progress: Progress, check: Check) -> None:
    """One limits compaction (continuing its saved progress); its result goes to the journal."""
    _, info = _Stages(cfg, journal, progress, check).compaction(stage, friction)
    info["friction"] = friction
    journal.finish(stage, info)


class _Halted(Exception):
    """Stops a compaction because the other one of the pair failed or was interrupted."""


def _compact_together(cfg: RunConfig, todo: list[str], frictions: dict[str, float],
                      journals: dict[str, _Journal], progress: Progress, check: Check) -> None:
    """Both compactions at the same time, one thread each (the serial kernels release the
    GIL); the one left alone goes on with the configured thread count. ``check`` and
    ``progress`` are called from both threads, one call at a time; when either raises, or
    one compaction fails, or this thread is interrupted, both save their progress and stop,
    and the first error is raised here."""
    import threading

    stop = threading.Event()
    lock = threading.Lock()
    latest: dict[str, ProgressEvent] = {}
    errors: list[BaseException] = []
    finished: list[str] = []

    def run(stage: str) -> None:
        journal = journals[stage]

        def stage_check() -> None:
            if stop.is_set():
                raise _Halted
            live = journal.live
            if finished and live is not None and live[1].threads == 1:
                live[1].threads = cfg.numerics.threads  # alone now: the automatic count
            if check is not None:
                with lock:
                    check()

        def stage_progress(info: ProgressEvent) -> None:
            with lock:
                latest[stage] = info
                if progress is not None:
                    progress(_pair_info(latest))

        try:
            _compact(cfg, stage, frictions[stage], journal, stage_progress, stage_check)
            finished.append(stage)
        except BaseException as exc:  # noqa: BLE001 - handed to the calling thread
            errors.append(exc)
            stop.set()

    workers = [threading.Thread(target=run, args=(st,), name=f"voidfabric-{st}", daemon=True)
               for st in todo]
    for w in workers:
        w.start()
    interrupted: BaseException | None = None
    while any(w.is_alive() for w in workers):
        try:
            for w in workers:
                w.join(0.2)
        except BaseException as exc:  # KeyboardInterrupt here: stop both, let them save
            interrupted = interrupted or exc
            stop.set()
    if interrupted is not None:
        raise interrupted
    real = [e for e in errors if not isinstance(e, _Halted)]
    if real:
        raise real[0]


def _pair_info(latest: dict[str, ProgressEvent]) -> ProgressEvent:
    """One progress event for the two compactions under way: phase "e_max + e_min", the
    steps of both together, and each one's last report in ``stages``."""
    return ProgressEvent(phase=" + ".join(LIMIT_STAGES),
                         steps=sum(i.steps or 0 for i in latest.values()),
                         stages=tuple(latest[st] for st in LIMIT_STAGES if st in latest))


def check_limits_range(cfg: RunConfig, e_max: float, e_min: float) -> None:
    """Refuse void-ratio limits ``e_max`` and ``e_min`` (-) too close to resolve a relative
    density: raises :class:`PreparationError` (naming ``sample.n_particles``: too few
    particles) unless e_max - e_min >= :data:`MIN_RANGE_TOLERANCES` x ``sample.e_tolerance``
    (a NaN limit is refused too)."""
    s = cfg.sample
    if not e_max - e_min >= MIN_RANGE_TOLERANCES * s.e_tolerance:
        raise PreparationError(
            f"sample.n_particles = {s.n_particles}: too small a sample for distinct e_max and "
            f"e_min (e_max = {e_max:.4f} at friction {s.emax_friction:g}, e_min = {e_min:.4f} "
            f"at friction {s.emin_friction:g}; need e_max - e_min >= "
            f"{MIN_RANGE_TOLERANCES:g} x sample.e_tolerance = "
            f"{MIN_RANGE_TOLERANCES * s.e_tolerance:g}); use more particles")
