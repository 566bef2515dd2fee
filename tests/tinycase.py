"""The tiny test case shared by the protocol and fault-injection suites.

``TINY`` overrides the quick preset: 40 disks, dense, CSR 0.4, a fast and loosely converged
preparation (a few CPU seconds once prepared); each suite sets its own name and cycle count.
``private_cache`` points ``VOIDFABRIC_CACHE`` (which child processes inherit) at a session
folder, or at ``$VOIDFABRIC_TEST_CACHE`` to reuse prepared samples across sessions.
``start_cli`` runs ``python -m voidfabric.cli ARGS`` as a child process; ``same_run`` asserts two
runs are equal bit for bit.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from voidfabric.config import PREP_DT_SAFETY, SEARCH_SHAPE, NumericsConfig

TINY: dict[str, Any] = {
    "sample.n_particles": 40,
    "sample.target_dr": 0.8,
    "sample.seed": 3,
    "sample.prep_strain_rate": 300.0,
    "sample.unbalanced_tolerance": 1e-2,
    "sample.e_tolerance": 0.005,
    "sample.max_search_iterations": 8,
    "test.csr": 0.4,
    "test.post_cycles": 0,
    "test.rate_factor": 1.0,
    "test.max_strain": 0.2,
    # the package's preparation schedule (the quick preset keeps the one before)
    "sample.prep_dt_safety": PREP_DT_SAFETY,
    "sample.search_shape": SEARCH_SHAPE,
    # and the package's shear timestep floor (the quick preset keeps 1e-3)
    "numerics.dt_floor_overlap": NumericsConfig.model_fields["dt_floor_overlap"].default,
    "numerics.chunk_steps": 500,
    "checkpoint_every": 0.2,
}


def private_cache(tmp_path_factory: Any) -> Iterator[Path]:
    """Body of a session fixture: set VOIDFABRIC_CACHE for the session, restore it after."""
    old = os.environ.get("VOIDFABRIC_CACHE")
    path = Path(os.environ.get("VOIDFABRIC_TEST_CACHE") or tmp_path_factory.mktemp("vfcache"))
    os.environ["VOIDFABRIC_CACHE"] = str(path)
    yield path
    if old is None:
        os.environ.pop("VOIDFABRIC_CACHE", None)
    else:
        os.environ["VOIDFABRIC_CACHE"] = old


def start_cli(*args: str, env: dict[str, str] | None = None) -> subprocess.Popen:
    """``python -m voidfabric.cli ARGS`` as a child process (stdout/stderr piped, text)."""
    return subprocess.Popen([sys.executable, "-m", "voidfabric.cli", *args],
                            env=dict(os.environ, **(env or {})), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def same_series(a: Any, b: Any) -> None:
    """Assert two series DataFrames are equal bit for bit (floats compared as integers)."""
    assert list(a.columns) == list(b.columns)
    assert len(a) == len(b), (len(a), len(b))
    for col in a.columns:
        x, y = a[col].to_numpy(), b[col].to_numpy()
        if x.dtype.kind == "f":
            assert np.array_equal(x.view(np.int64), y.view(np.int64)), col
        else:
            assert np.array_equal(x, y), col


def same_run(a: Any, b: Any) -> None:
    """Two finished runs are the same: series, events, snapshot index and last snapshot."""
    same_series(a.series, b.series)
    assert a.events == b.events
    assert [(r.label, r.step, r.reason, r.record) for r in a.snapshots] == \
        [(r.label, r.step, r.reason, r.record) for r in b.snapshots]
    fa, fb = a.snapshots[-1].load(), b.snapshots[-1].load()
    for name in ("cell", "positions", "velocities", "angular_velocities", "contacts",
                 "contact_forces"):
        assert np.array_equal(getattr(fa, name), getattr(fb, name)), name


def wait_for(path: Path, proc: subprocess.Popen, timeout: float = 300.0) -> bool:
    """Wait until ``path`` exists (True) or ``proc`` has ended (False); AssertionError after
    ``timeout`` seconds."""
    import time

    t0 = time.monotonic()
    while not path.exists():
        if proc.poll() is not None:
            return False
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"{path} did not appear")
        time.sleep(0.02)
    return True


def sigkill_then_resume(toml: Path, out: Path, reference: Any, max_wait: float) -> None:
    """Run ``toml`` into ``out`` as a child process, SIGKILL it at a random moment (up to
    ``max_wait`` s) after its first checkpoint, resume it here, and assert that it finishes
    with the same records as ``reference``, bit for bit."""
    import random
    import signal
    import time

    from voidfabric.protocols.runner import run_test

    proc = start_cli("run", "--config", str(toml), "--out", str(out), "--no-progress")
    if wait_for(out / "checkpoint.vfdata", proc):
        time.sleep(random.uniform(0.0, max_wait))
        proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=120)
    resumed = run_test(out=out, resume=True)
    assert resumed.status["state"] == "finished"
    same_run(reference, resumed)


def datafile_sha256(members) -> str:
    """The data file's content checksum as the format states it (module docstring of
    voidfabric.io.datafile), computed independently of the package: SHA-256 over each
    (name, bytes) member in order, each preceded by its name in UTF-8 and its length as 8
    bytes, little-endian."""
    import hashlib

    h = hashlib.sha256()
    for name, data in members:
        h.update(name.encode("utf-8") + len(data).to_bytes(8, "little") + data)
    return h.hexdigest()
