"""Thread policy of the engine: which numba threading layer, and how many threads.

Results never depend on the thread count (fixed chunks, fixed summation order), so the policy
only decides speed:

* **Layer.** Each step has two short parallel regions (a few tens of microseconds each at
  4,000 disks), so the cost of starting a region and of waiting at its end decides whether two
  threads pay. numba's ``omp`` layer (GNU OpenMP) does both fastest; its ``tbb`` and
  ``workqueue`` layers cost several times more per region. numba's own default picks ``tbb``
  whenever a TBB library happens to be installed, so the engine asks for the order
  ``omp, tbb, workqueue`` (unless the user chose a layer with ``NUMBA_THREADING_LAYER`` or
  ``NUMBA_THREADING_LAYER_PRIORITY``). OpenMP's waiting policy is left at its default, spin
  for a while, then sleep: short waits between the regions of one step stay cheap, and an
  idle worker does not take a busy machine's core for long.
* **Count** (``threads=None``): at most the CPUs this process may run on
  (``os.sched_getaffinity``) divided by the number of engine processes sharing them
  (``VOIDFABRIC_WORKERS``, set by a sweep that runs several cases at once; default 1); one
  thread for small packings (:data:`MIN_PARTICLES_PER_THREAD`) and while other programs
  already fill the CPUs (:func:`machine_busy`); otherwise a short timed trial of each
  candidate count, repeated every :data:`RECALIBRATE_SECONDS` of wall time, picks the fastest
  (two threads win on an idle machine and lose when the other core is busy). The trial
  (:class:`ThreadChooser`) times blocks of :data:`TRIAL_BLOCK_STEPS` and gives up on a
  candidate as soon as it has taken longer than the best one so far needed for the whole
  trial: a count that has lost costs little (two threads sharing a busy core can be ten
  times slower than one).
"""

from __future__ import annotations

import numbers
import time
from collections.abc import Callable

import numba

from .._jit import (
    WORKERS_ENV,
    available_cpus,
    max_threads,
    prefer_omp_layer,
    workers_sharing,
)
from ..errors import ConfigError
from ..parallel import others_load

__all__ = ["WORKERS_ENV", "MIN_PARTICLES_PER_THREAD", "RECALIBRATE_SECONDS", "CALIBRATION_STEPS",
           "TRIAL_BLOCK_STEPS", "available_cpus", "machine_busy", "workers_sharing",
           "max_threads", "candidate_threads", "prefer_omp_layer", "threading_layer",
           "ThreadChooser"]

#: below this many particles per thread, a step is too short for a parallel region to pay
MIN_PARTICLES_PER_THREAD = 1000
#: wall-clock seconds between two timed trials of the thread counts (the load changes)
RECALIBRATE_SECONDS = 20.0
#: steps timed per candidate thread count in a trial
CALIBRATION_STEPS = 40
#: steps per timed block of a trial (a candidate that has lost stops after its block)
TRIAL_BLOCK_STEPS = 10

def threading_layer() -> str:
    """The layer numba loaded, or ``"not loaded yet"`` before the first parallel call."""
    try:
        return str(numba.threading_layer())
    except ValueError:
        return "not loaded yet"


def machine_busy() -> bool:
    """True when other programs already fill this process's CPUs (their load, the 1-minute
    load average less this process's own share, is within half a CPU of them): a trial of
    more threads would only cost time then. This process's own threads are not counted: two
    engine threads raise the load by two on an otherwise idle machine."""
    return others_load() >= available_cpus() - 0.5


def candidate_threads(n_particles: int) -> list[int]:
    """Thread counts worth a trial for ``n_particles``: ``[1]`` when only one can pay, else
    ``[1, max]`` (the trial decides)."""
    top = min(max_threads(), max(1, n_particles // MIN_PARTICLES_PER_THREAD))
    return [1] if top <= 1 else [1, top]


def check_threads(threads: int | None) -> int | None:
    """Validate a user's thread count (None = the automatic policy)."""
    if threads is None:
        return None
    if isinstance(threads, bool) or not isinstance(threads, numbers.Integral):
        raise ConfigError(f"Simulation: threads = {threads!r} must be a whole number or None")
    threads = int(threads)
    if threads < 1 or threads > numba.config.NUMBA_NUM_THREADS:
        raise ConfigError(f"Simulation: threads = {threads!r} must lie in 1.."
                          f"{numba.config.NUMBA_NUM_THREADS}")
    return threads


class ThreadChooser:
    """The automatic thread count of one simulation (``threads=None``).

    :meth:`block` says whether the next block of steps is a timed trial block (and how many
    threads and steps it gets); the caller times it and reports with :meth:`record`.
    :attr:`current` is the count for every other step: the candidate under trial while a
    trial runs, else :attr:`choice`. A trial times each candidate of
    :func:`candidate_threads` (fewest threads first) for :data:`CALIBRATION_STEPS` steps in
    blocks of :data:`TRIAL_BLOCK_STEPS`, after one untimed block (the first parallel call
    starts the threading layer's pool, and the other threads' caches are cold: timed, it
    would make two threads lose every first trial). Every step between the blocks runs on
    the candidate too: a caller whose runs are short (25 steps between the liquefaction checks
    of the cyclic test) would otherwise switch counts around each block, and every block of
    the larger count would start cold (two threads would then lose to one at 16,000 disks).
    A candidate whose time already exceeds what the best earlier one needed for all the
    steps is dropped at once; a trial not finished within :data:`RECALIBRATE_SECONDS` (runs
    too short to time) is given up. The fastest wins (ties: fewer threads); the next trial
    starts :data:`RECALIBRATE_SECONDS` later. ``clock``: seconds, monotonic (a parameter for
    tests).
    """

    def __init__(self, n_particles: int, clock: Callable[[], float] = time.monotonic) -> None:
        self.n_particles = int(n_particles)
        self.choice = 1
        self._trial_started = 0.0
        self.rates: dict[int, float] = {}  # steps per second of the last trial's candidates
        self._clock = clock
        self._queue: list[int] = []
        self._next_trial = 0.0
        self._steps = 0
        self._seconds = 0.0
        self._warm = False  # the current candidate has had its untimed first block

    @property
    def current(self) -> int:
        """The thread count for steps outside timed blocks: the candidate under trial while a
        trial runs (every step of a trial stays on it, so its timed blocks find its threads
        started and the data in their caches, however short the caller's runs), else
        :attr:`choice`."""
        return self._queue[0] if self._queue else self.choice

    def block(self, steps_left: int) -> tuple[int, int] | None:
        """``(threads, steps)`` if the next block is a trial block, else None (use
        :attr:`current`)."""
        if self._queue and self._clock() - self._trial_started > RECALIBRATE_SECONDS:
            self._queue = []  # the caller's runs were too short to time: keep the choice
            self._next_trial = self._clock() + RECALIBRATE_SECONDS
        if not self._queue:
            if self._clock() < self._next_trial:
                return None
            candidates = candidate_threads(self.n_particles)
            if len(candidates) == 1 or machine_busy():
                self.choice = candidates[0]
                self._next_trial = self._clock() + RECALIBRATE_SECONDS
                return None
            self._queue = list(candidates)
            self._trial_started = self._clock()
            self.rates = {}
            self._steps = 0
            self._seconds = 0.0
            self._warm = False
        steps = min(TRIAL_BLOCK_STEPS, CALIBRATION_STEPS - self._steps)
        if steps_left < steps:
            return None  # too short to time: run on the candidate, untimed
        return self._queue[0], steps

    def record(self, threads: int, steps: int, requested: int, seconds: float) -> None:
        """Report a trial block: ``steps`` done of ``requested`` in ``seconds`` (wall)."""
        if not self._queue or threads != self._queue[0]:
            return
        if steps < requested:  # cut short by a neighbour-list rebuild: time it again
            return
        if not self._warm:  # each candidate's first block is not timed: it may start the
            self._warm = True  # threading layer's pool or switch the kernels' data in cache
            return
        self._steps += steps
        self._seconds += seconds
        best = max(self.rates.values()) if self.rates else None
        lost = best is not None and self._seconds * best > CALIBRATION_STEPS
        if self._steps < CALIBRATION_STEPS and not lost:
            return
        self.rates[threads] = self._steps / max(self._seconds, 1e-12)
        self._queue.pop(0)
        self._steps = 0
        self._seconds = 0.0
        self._warm = False
        if not self._queue:
            self.choice = max(self.rates, key=lambda t: (self.rates[t], -t))
            self._next_trial = self._clock() + RECALIBRATE_SECONDS
