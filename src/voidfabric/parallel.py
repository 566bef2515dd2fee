"""The CPU budget of a voidfabric process, decided in one place (as ``freud.parallel`` is).

Every layer that starts threads or processes asks here:

* :func:`available_cpus` -- the CPUs this process may run on (its affinity mask);
* :func:`workers_sharing` -- how many engine processes share them
  (``VOIDFABRIC_WORKERS``, set by a sweep for its workers; default 1);
* :func:`threads_per_worker` -- engine threads when ``workers`` runs share the CPUs;
* :func:`idle_cpus` -- processes worth starting now: the CPUs not already busy (available CPUs
  minus the 1-minute load average), at least one; it scales with the machine;
* :func:`others_load` -- the 1-minute load average less this process's own share of it (a
  process running two threads raises the load by two: that is not a busy machine);
* :func:`local_workers` -- the worker processes of a local cluster for ``n_tasks`` tasks.

The engine's own thread choice (timed trials among the counts this share allows) is
:mod:`voidfabric.dem.threads`; numba's threading layer and thread count are set in
:mod:`voidfabric._jit`. Results never depend on any of these counts.
"""

from __future__ import annotations

import math
import os
import threading
import time

from .errors import ConfigError

__all__ = ["WORKERS_ENV", "available_cpus", "idle_cpus", "load_average", "local_workers",
           "others_load", "own_load", "threads_per_worker", "workers_sharing"]

#: environment variable: number of engine processes sharing this process's CPUs (a sweep's
#: workers); each process then uses at most ``cpus // workers`` threads
WORKERS_ENV = "VOIDFABRIC_WORKERS"


def available_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def workers_sharing() -> int:
    """Engine processes sharing the CPUs, from ``VOIDFABRIC_WORKERS`` (default 1)."""
    raw = os.environ.get(WORKERS_ENV, "").strip()
    if not raw:
        return 1
    try:
        value = int(raw)
    except ValueError:
        raise ConfigError(f"{WORKERS_ENV} = {raw!r} must be a whole number >= 1") from None
    if value < 1:
        raise ConfigError(f"{WORKERS_ENV} = {raw!r} must be a whole number >= 1")
    return value


def load_average() -> float:
    """The 1-minute load average (0 where the OS has none)."""
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):  # pragma: no cover - not Unix
        return 0.0


#: time constant of the kernel's 1-minute load average (s)
LOAD_TIME_CONSTANT = 60.0


class _OwnLoad:
    """This process's CPU use smoothed like the 1-minute load average: between two samples
    the process ran ``d cpu / d wall`` threads on average, and the average decays with
    :data:`LOAD_TIME_CONSTANT` as the kernel's does. Starts at zero with the process (this
    module is imported when the package is)."""

    def __init__(self, clock=time.monotonic, cpu=time.process_time) -> None:
        self._clock = clock
        self._cpu = cpu
        self._lock = threading.Lock()
        self.wall = clock()
        self.used = cpu()
        self.value = 0.0

    def sample(self) -> float:
        with self._lock:
            now, used = self._clock(), self._cpu()
            dt = now - self.wall
            if dt > 0.0:
                rate = max(0.0, used - self.used) / dt
                keep = math.exp(-dt / LOAD_TIME_CONSTANT)
                self.value = keep * self.value + (1.0 - keep) * rate
                self.wall, self.used = now, used
            return self.value


_OWN_LOAD = _OwnLoad()


def own_load() -> float:
    """This process's share of the 1-minute load average (its threads running, averaged the
    way the kernel averages the load)."""
    return _OWN_LOAD.sample()


def others_load() -> float:
    """The 1-minute load average less this process's own share (:func:`own_load`), at least
    0: the load of the other programs."""
    return max(0.0, load_average() - own_load())


def idle_cpus(limit: int | None = None, cpus: int | None = None,
              load: float | None = None) -> int:
    """Processes worth starting now: ``ceil(cpus - load - 0.25)``, at least 1, at most
    ``cpus`` (and ``limit``). A second process only pays where a CPU is idle: where other
    programs keep the CPUs busy, the scheduler gives this program about the same CPU time
    however many processes it starts. ``cpus`` and ``load`` default to this machine's."""
    cpus = available_cpus() if cpus is None else int(cpus)
    load = load_average() if load is None else float(load)
    top = cpus if limit is None else min(cpus, int(limit))
    return int(max(1, min(top, math.ceil(cpus - load - 0.25))))


def threads_per_worker(workers: int, cores: int | None = None) -> int:
    """Engine threads per run when ``workers`` runs share ``cores`` CPUs (default: this
    process's): ``max(1, cores // workers)``, never more threads than there are CPUs."""
    cores = available_cpus() if cores is None else int(cores)
    return max(1, cores // max(1, int(workers)))


def local_workers(n_tasks: int, requested: int | None = None) -> int:
    """Worker processes of a local cluster: ``requested``, else one per task up to the CPUs
    this process may use."""
    if requested is not None:
        return max(1, int(requested))
    return max(1, min(int(n_tasks), available_cpus()))
