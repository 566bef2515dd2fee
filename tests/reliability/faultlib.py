"""Helpers of the fault-injection suite: a tiny, fast run configuration, subprocess runs and
resumes through the real command line, waiting on a run's state, and a bit-for-bit comparison
of two runs.

The tiny case (40 disks, 12 loading cycles, a checkpoint every 0.2 s of wall time) takes a few
CPU seconds once its sample is prepared; the session's private cache (``conftest.py``) prepares
it once.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import tinycase
from tinycase import same_run, same_series  # noqa: F401 - part of this helper module

#: the shared tiny case with 12 loading cycles: a shear of seconds even on a fast idle
#: machine, so the kills land inside it
TINY: dict[str, Any] = dict(tinycase.TINY, **{"name": "reliability", "test.max_cycles": 12})


def tiny_config() -> Any:
    from voidfabric.config import RunConfig

    return RunConfig.from_preset(quick=True, **TINY)


def cli(*args: str, env: dict[str, str] | None = None) -> subprocess.Popen:
    """``python -m voidfabric.cli ARGS`` as a child process (stdout/stderr piped)."""
    return tinycase.start_cli(*args, env=env)


def start_run(toml: Path, out: Path, env: dict[str, str] | None = None) -> subprocess.Popen:
    return cli("run", "--config", str(toml), "--out", str(out), "--no-progress", env=env)


def start_resume(out: Path, env: dict[str, str] | None = None) -> subprocess.Popen:
    return cli("resume", str(out), "--no-progress", env=env)


def status_of(out: Path) -> dict[str, Any]:
    """status.json as written (not as load_run reports it); {} while it does not exist."""
    try:
        return json.loads((out / "status.json").read_text())
    except (OSError, ValueError):
        return {}


def shearing(out: Path, proc: subprocess.Popen) -> Callable[[], bool]:
    """A condition: ``proc`` is the writer of ``out`` and is past the preparation (its first
    checkpoint is written, or it has resumed from one)."""
    def cond() -> bool:
        st = status_of(out)
        return (st.get("pid") == proc.pid and st.get("state") == "running"
                and (st.get("reason") == "resumed" or (out / "checkpoint.vfdata").exists()))
    return cond


def preparing(out: Path, proc: subprocess.Popen) -> Callable[[], bool]:
    """A condition: ``proc`` is the writer of ``out`` and inside the preparation (no checkpoint
    yet: the first one is written once the sample is prepared)."""
    def cond() -> bool:
        st = status_of(out)
        return (st.get("pid") == proc.pid and st.get("reason") == "preparation"
                and not (out / "checkpoint.vfdata").exists())
    return cond


def wait_until(cond: Callable[[], bool], proc: subprocess.Popen | None = None,
               timeout: float = 600.0, poll: float = 0.01) -> bool:
    """Wait until ``cond()``; False when ``proc`` ended first. AssertionError on timeout."""
    t0 = time.monotonic()
    while not cond():
        if proc is not None and proc.poll() is not None:
            return bool(cond())
        if time.monotonic() - t0 > timeout:
            raise AssertionError("timed out waiting for the run")
        time.sleep(poll)
    return True


def kill_now(proc: subprocess.Popen) -> bool:
    """SIGKILL ``proc`` if it is still running; True when the kill hit a live process."""
    if proc.poll() is not None:
        return False
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    return proc.returncode == -signal.SIGKILL


def finish(proc: subprocess.Popen, timeout: float = 900.0) -> tuple[int, str, str]:
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


def is_prefix(part: Any, full: Any) -> bool:
    """Whether the series ``part`` is the first rows of ``full``, bit for bit."""
    if len(part) > len(full) or list(part.columns) != list(full.columns):
        return False
    for col in part.columns:
        x, y = part[col].to_numpy(), full[col].to_numpy()[: len(part)]
        if x.dtype.kind == "f":
            if not np.array_equal(x.view(np.int64), y.view(np.int64)):
                return False
        elif not np.array_equal(x, y):
            return False
    return True


def resume_to_end(out: Path, env: dict[str, str] | None = None, tries: int = 5) -> None:
    """Resume ``out`` through the command line until it is finished."""
    for _ in range(tries):
        if status_of(out).get("state") == "finished":
            return
        rc, _o, err = finish(start_resume(out, env))
        assert rc == 0, err
    assert status_of(out).get("state") == "finished"
