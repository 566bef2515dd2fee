"""An engine process keeps the BLAS library on one thread: numpy's large dot products would
otherwise start BLAS threads that spin on the cores the engine's threads need."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

threadpoolctl = pytest.importorskip("threadpoolctl")

SCRIPT = """
import json
from threadpoolctl import threadpool_info
from voidfabric.dem import Simulation
from voidfabric.testing.packings import dense_packing
before = [d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"]
Simulation(dense_packing(50, seed=1), threads=1)
after = [d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"]
print(json.dumps({"before": before, "after": after}))
"""


def _threads(env_extra: dict) -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                        "VOIDFABRIC_BLAS_THREADS")}
    env.update(env_extra, OPENBLAS_NUM_THREADS="2")  # a BLAS with threads to start with
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                         env=env, check=True, timeout=300)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_simulation_puts_blas_on_one_thread():
    got = _threads({})
    if not got["before"]:
        pytest.skip("threadpoolctl finds no BLAS library in this numpy")
    assert max(got["before"]) == 2
    assert got["after"] and all(n == 1 for n in got["after"])  # scipy's own BLAS too


def test_keep_leaves_blas_as_it_is():
    got = _threads({"VOIDFABRIC_BLAS_THREADS": "keep"})
    if not got["before"]:
        pytest.skip("threadpoolctl finds no BLAS library in this numpy")
    assert got["after"] and all(n == 2 for n in got["after"])  # untouched, as loaded
