"""A run under the calibrated protocol: its values reach the run, are written into config.json,
and a SIGKILLed run resumes bit for bit."""

from __future__ import annotations

import json
import re

import pytest
import tinycase

from voidfabric.config import PROTOCOLS, QUICK, RunConfig
from voidfabric.protocols.runner import run_test

TINY = dict(tinycase.TINY, **{"name": "tiny_published", "test.max_cycles": 4})


@pytest.fixture(scope="module")
def published_cfg() -> RunConfig:
    # the tiny case states its own density; the protocol supplies everything it does not state
    stated = {k: v for k, v in TINY.items() if k not in PROTOCOLS["published"]}
    return RunConfig.from_preset(quick=True, protocol="published", **stated)


@pytest.fixture(scope="module")
def reference(published_cfg, tmp_path_factory):
    out = tmp_path_factory.mktemp("pub") / "run"
    run = run_test(published_cfg, out)
    assert run.status["state"] == "finished"
    return run


def test_protocol_values_reach_the_run_record(published_cfg, reference):
    cfg = json.loads((reference.path / "config.json").read_text())
    assert cfg["protocol"] == "published"
    for dotted, value in PROTOCOLS["published"].items():
        sec, name = dotted.split(".")
        # a value the quick preset states is kept over the protocol's
        assert cfg[sec][name] == QUICK.get(dotted, value), dotted
    # what made the run is recorded with it: the package and the engine's source
    from voidfabric import __version__
    from voidfabric.protocols.prepare.cache import _engine_fingerprint

    sw = reference.preparation["software"]
    assert sw["voidfabric"] == __version__ and sw["engine"] == _engine_fingerprint()
    assert sw["commit"] is None or re.fullmatch(r"[0-9a-f]{12}", sw["commit"])
    # and the shear ran with them
    mat = reference.preparation
    assert mat["shear_friction"] == published_cfg.material.friction


def test_published_run_resumes_bit_identical_after_sigkill(reference, published_cfg, tmp_path):
    toml = tmp_path / "pub.toml"
    toml.write_text(published_cfg.to_toml())
    assert 'protocol = "published"' in toml.read_text()
    tinycase.sigkill_then_resume(toml, tmp_path / "killed", reference, max_wait=1.0)
