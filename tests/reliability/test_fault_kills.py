"""SIGKILL at seeded random moments in preparation and shear, concurrent resumes, write faults
inside a real run: every sequence ends in a run equal bit for bit to the undisturbed reference.

Every kill asserts that it hit a live process in the intended phase (the status the run wrote
just before, and the process still running). These are subprocess runs of the tiny case: a
few CPU seconds each, minutes of wall time on a loaded machine, hence ``slow``.
"""

from __future__ import annotations

import errno
import random
import time

import faultlib
import pytest

from voidfabric.errors import WriteError
from voidfabric.store import load_run, lock_holder

pytestmark = pytest.mark.slow


def test_sigkill_at_random_moments_in_shear(reference, tiny_toml, tmp_path):
    rng = random.Random(20261215)
    out = tmp_path / "killed"
    proc = faultlib.start_run(tiny_toml, out)
    kills = 0
    for _ in range(3):
        if not faultlib.wait_until(faultlib.shearing(out, proc), proc):
            break  # finished before this kill
        time.sleep(rng.uniform(0.0, 1.2))
        if faultlib.status_of(out).get("state") == "finished":
            break
        assert lock_holder(out)["pid"] == proc.pid  # the kill hits the live writer
        if faultlib.kill_now(proc):
            kills += 1
            assert load_run(out).status["state"] == "interrupted"  # never "running"
        proc = faultlib.start_resume(out)
    rc, _o, err = faultlib.finish(proc)
    assert rc == 0, err
    assert kills >= 2, f"only {kills} kills hit a running process"
    faultlib.resume_to_end(out)
    faultlib.same_run(reference, load_run(out))


def test_sigkill_in_preparation(reference, tiny_toml, tmp_path):
    """A cold cache (its own folder), so the preparation really runs; two kills inside it."""
    rng = random.Random(7)
    env = {"VOIDFABRIC_CACHE": str(tmp_path / "cold-cache")}
    out = tmp_path / "prep-killed"
    proc = faultlib.start_run(tiny_toml, out, env)
    kills = 0
    for _ in range(2):
        inside = faultlib.preparing(out, proc)
        assert faultlib.wait_until(inside, proc)
        time.sleep(rng.uniform(0.05, 0.4))  # the tiny preparation lasts about a second
        if not inside():
            break  # the preparation ended before this kill
        assert faultlib.kill_now(proc), "the kill did not hit a running preparation"
        kills += 1
        assert inside(), "the kill came after the preparation"
        proc = faultlib.start_resume(out, env)
    rc, _o, err = faultlib.finish(proc)
    assert rc == 0, err
    assert kills >= 1
    faultlib.same_run(reference, load_run(out))


def test_concurrent_resumes_one_runs_the_others_refuse(reference, tiny_toml, tmp_path):
    out = tmp_path / "contended"
    proc = faultlib.start_run(tiny_toml, out)
    assert faultlib.wait_until(faultlib.shearing(out, proc), proc)
    assert faultlib.kill_now(proc)
    resumes = [faultlib.start_resume(out) for _ in range(3)]
    results = [faultlib.finish(p) for p in resumes]
    ran = [r for r in results if r[0] == 0 and "already finished" not in r[1] + r[2]]
    refused = [r for r in results if r[0] == 2]
    assert len(ran) == 1, [r[0] for r in results]
    assert all("already being written by PID" in r[2] for r in refused)
    assert len(ran) + len(refused) + sum("already finished" in r[1] + r[2]
                                         for r in results) == 3
    faultlib.same_run(reference, load_run(out))


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EACCES])
def test_write_error_inside_a_run_then_resume(reference, tiny_cfg, tmp_path, monkeypatch, code):
    """The 12th atomic write of the run (a series, snapshot, event or checkpoint file) fails:
    run_test raises WriteError (one line), the folder is consistent; resume finishes it."""
    from voidfabric.io import datafile
    from voidfabric.protocols.runner import run_test

    real = datafile.os.replace
    calls = {"n": 0}

    def flaky(src, dst):
        calls["n"] += 1
        if calls["n"] == 12:
            raise OSError(code, "injected")
        return real(src, dst)

    monkeypatch.setattr(datafile.os, "replace", flaky)
    out = tmp_path / "faulty"
    with pytest.raises(WriteError, match="cannot write") as e:
        run_test(tiny_cfg, out)
    assert "\n" not in str(e.value)
    monkeypatch.setattr(datafile.os, "replace", real)
    partial = load_run(out)
    assert partial.status["state"] == "failed" and not partial.live
    assert "cannot write" in partial.status["reason"]
    resumed = run_test(out=out, resume=True)
    faultlib.same_run(reference, resumed)


def test_full_tmpfs_run_then_resume(reference, tiny_toml, mount):
    import shutil

    where = mount("2m")
    filler = where / "filler"
    filler.write_bytes(b"0" * (shutil.disk_usage(where).free - 420_000))
    out = where / "run"
    rc, _o, err = faultlib.finish(faultlib.start_run(tiny_toml, out))
    lines = [line for line in err.splitlines() if "error" in line]
    assert rc == 2, err
    assert len(lines) == 1 and "free space" in lines[0] and str(out) in lines[0], err
    partial = load_run(out)  # consistent, and says it did not finish
    assert partial.status["state"] != "finished"
    filler.unlink()
    faultlib.resume_to_end(out)
    faultlib.same_run(reference, load_run(out))


def test_unwritable_cache_is_not_fatal(tiny_cfg, reference, mount, monkeypatch):
    """The cache folder is read-only: e_max / e_min and the sample are computed, a warning
    says the cache is not written, and the prepared state equals the cached one bit for bit."""
    import numpy as np

    from voidfabric.cache import CacheWarning
    from voidfabric.protocols.prepare import prepare_sample

    ro = mount("1m", ro=True)
    cached = prepare_sample(tiny_cfg)  # from the session cache
    monkeypatch.setenv("VOIDFABRIC_CACHE", str(ro))
    with pytest.warns(CacheWarning, match="read-only file system.*without caching"):
        fresh = prepare_sample(tiny_cfg)
    for k, v in cached.state.items():
        if isinstance(v, np.ndarray):
            assert v.tobytes() == fresh.state[k].tobytes(), k
