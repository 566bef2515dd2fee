"""Helpers for numba kernels shared by the engine and the fabric (the lowest layer: they
import neither): a second compiled variant of a function, numba's threading layer and thread
count, and the most threads one process should use (from the CPU budget of
:mod:`voidfabric.parallel`; the policy built on them: :mod:`voidfabric.dem.threads`).
"""

from __future__ import annotations

import os
import threading
import types
from collections.abc import Callable
from typing import Any

import numba

from .parallel import WORKERS_ENV, available_cpus, workers_sharing

__all__ = ["BLAS_ENV", "WORKERS_ENV", "available_cpus", "call_with_threads", "copy_function",
           "limit_blas_threads", "max_threads", "prefer_omp_layer", "workers_sharing"]

#: environment variable: ``keep`` leaves the BLAS library's thread count as it is (see
#: :func:`limit_blas_threads`)
BLAS_ENV = "VOIDFABRIC_BLAS_THREADS"
_blas_limited = False
_blas_lock = threading.Lock()  # simulations are made in threads too (the limits' compactions)

_LAYER_ORDER = ["omp", "tbb", "workqueue"]


def prefer_omp_layer() -> None:
    """Ask numba for the layers in the order omp, tbb, workqueue (no effect once a parallel
    function has run, or when the user set ``NUMBA_THREADING_LAYER`` or a priority)."""
    if "NUMBA_THREADING_LAYER" in os.environ or "NUMBA_THREADING_LAYER_PRIORITY" in os.environ:
        return
    if numba.config.THREADING_LAYER not in ("default", None):
        return
    numba.config.THREADING_LAYER_PRIORITY = list(_LAYER_ORDER)


def limit_blas_threads(again: bool = False) -> None:
    """Keep the BLAS libraries (OpenBLAS, MKL, ...) loaded so far on one thread for the rest
    of the process: once, or with ``again`` once more for those loaded since (numpy's and
    scipy's each bring their own). No effect with ``VOIDFABRIC_BLAS_THREADS=keep`` or
    without ``threadpoolctl``.

    Why: numpy hands a dot product of more than 10,000 numbers (a measurement of 16,000 disks)
    to OpenBLAS's own threads, which then spin on the cores for a while. The engine's threads
    and the other engine processes of a study need those cores: left alone, the 25 steps
    between two measurements take about three times as long at 16,000 disks, and two threads
    lose their timed trial against one. voidfabric parallelises with numba, never through
    BLAS, and the values it records do not change (the engine state never passes through
    BLAS)."""
    global _blas_limited
    if _blas_limited and not again:
        return
    with _blas_lock:
        _blas_limited = True
        if os.environ.get(BLAS_ENV, "").strip().lower() == "keep":
            return
        try:
            from threadpoolctl import threadpool_limits
        except ImportError:  # pragma: no cover - a dependency; only its absence is handled
            return
        threadpool_limits(limits=1, user_api="blas")


def max_threads() -> int:
    """Most threads one engine process should use: its share of the CPUs, within numba's
    limit."""
    share = available_cpus() // workers_sharing()
    return max(1, min(share, numba.config.NUMBA_NUM_THREADS))


def call_with_threads(threads: int, fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)`` with numba's thread count set to ``threads`` (at most numba's own count)
    for the call, and restored after."""
    threads = min(int(threads), numba.config.NUMBA_NUM_THREADS)
    if threads > 1:
        limit_blas_threads()
    old = numba.get_num_threads()
    if threads == old:
        return fn(*args)
    numba.set_num_threads(threads)
    try:
        return fn(*args)
    finally:
        numba.set_num_threads(old)


def copy_function(fn: Callable[..., Any], name: str) -> Callable[..., Any]:
    """The same Python function under another name (numba caches by qualified name and line,
    so a second compiled variant of one function, e.g. serial beside parallel, needs its own
    name)."""
    out = types.FunctionType(fn.__code__, fn.__globals__, name, fn.__defaults__,
                             fn.__closure__)
    out.__qualname__ = name
    out.__doc__ = fn.__doc__
    return out
