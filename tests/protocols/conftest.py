"""Shared fixtures of the protocol tests: a private cache and two tiny prepared samples.

The tiny case (40 disks, dense, CSR 0.4, a fast and loosely converged preparation: cycles with
reversals) and its loose variant (Dr 0.3, CSR 0.35: flow liquefaction in the first cycle) are
prepared once per session. The cache folder is a session temporary directory (or
``$VOIDFABRIC_TEST_CACHE`` when set, to reuse prepared samples across sessions), exported as
VOIDFABRIC_CACHE so that subprocesses share it.
"""

from __future__ import annotations

import pytest
import tinycase

from voidfabric.config import RunConfig

TINY = dict(tinycase.TINY, **{"name": "tiny", "test.max_cycles": 4})


#: a loose variant: flow liquefaction within the first cycle
LOOSE = dict(TINY, **{"name": "tiny_loose", "sample.target_dr": 0.3, "test.csr": 0.35,
                      "test.max_cycles": 6})


@pytest.fixture(scope="session", autouse=True)
def private_cache(tmp_path_factory):
    yield from tinycase.private_cache(tmp_path_factory)


@pytest.fixture(scope="session")
def tiny_cfg() -> RunConfig:
    return RunConfig.from_preset(quick=True, **TINY)


@pytest.fixture(scope="session")
def tiny_prepared(tiny_cfg, private_cache):
    from voidfabric.protocols.prepare import prepare_sample

    return prepare_sample(tiny_cfg)


@pytest.fixture(scope="session")
def loose_cfg() -> RunConfig:
    return RunConfig.from_preset(quick=True, **LOOSE)


@pytest.fixture(scope="session")
def loose_prepared(loose_cfg, private_cache):
    from voidfabric.protocols.prepare import prepare_sample

    return prepare_sample(loose_cfg)


@pytest.fixture(autouse=True)
def _limits_one_after_the_other(monkeypatch):
    """The preparation tests follow the stages in order: e_max, then e_min (the concurrent
    pair has tests of its own, test_prepare_together.py; its results are the same bits)."""
    from voidfabric.protocols import prepare

    monkeypatch.setattr(prepare, "CONCURRENT_LIMITS", False)
