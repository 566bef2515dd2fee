"""Fixtures of the fault-injection suite: a private cache with the tiny sample prepared once,
its TOML file, and the tiny run done once without any disturbance (the reference every faulty
run must equal bit for bit)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import tinycase

sys.path.insert(0, str(Path(__file__).parent))  # faultlib, in any pytest import mode
import faultlib  # noqa: E402


@pytest.fixture(scope="session")
def reliability_cache(tmp_path_factory):
    yield from tinycase.private_cache(tmp_path_factory)  # children (CLI runs) share it


@pytest.fixture(scope="session")
def tiny_cfg():
    return faultlib.tiny_config()


@pytest.fixture(scope="session")
def tiny_toml(tiny_cfg, tmp_path_factory):
    p = tmp_path_factory.mktemp("cfg") / "tiny.toml"
    p.write_text(tiny_cfg.to_toml())
    return p


@pytest.fixture(scope="session")
def reference(tiny_cfg, reliability_cache, tmp_path_factory):
    """The tiny case, run once in this process, undisturbed."""
    from voidfabric.protocols.runner import run_test

    run = run_test(tiny_cfg, tmp_path_factory.mktemp("ref") / "run")
    assert run.status["state"] == "finished"
    assert len(run.series) > 20 and run.reversals
    return run


@pytest.fixture
def mount(tmp_path):
    """mount(size, ro=False) -> a fresh tmpfs folder (skips when mounting is refused)."""
    mounted = []

    def make(size: str = "2m", ro: bool = False):
        where = tmp_path / f"mnt{len(mounted)}"
        where.mkdir()
        opts = f"size={size}" + (",ro" if ro else "")
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(where)],
                           capture_output=True, text=True)
        if r.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip() or r.returncode})")
        mounted.append(where)
        return where

    yield make
    for where in reversed(mounted):
        subprocess.run(["umount", "-l", str(where)], capture_output=True)
