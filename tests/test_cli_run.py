"""``voidfabric run / resume / export-vtk``: options, defaults, and one-line errors (exit 2)."""

from __future__ import annotations

import numpy as np
import pytest

from voidfabric.cli import main
from voidfabric.config import RunConfig
from voidfabric.protocols.runner import default_out


def test_run_help_lists_the_options(capsys):
    assert main(["run", "--help"]) == 0
    out = capsys.readouterr().out
    for opt in ("--config", "--sample", "--csr", "--particles", "--post-cycles", "--seed",
                "--checkpoint-every", "--quick", "--out"):
        assert opt in out


@pytest.mark.parametrize("argv, needle", [
    (["run", "--csr", "1.5", "--out", "X"], "test.csr = 1.5"),
    (["run", "--particles", "1", "--out", "X"], "sample.n_particles = 1"),
    (["run", "--post-cycles", "-2", "--out", "X"], "test.post_cycles = -2"),
    (["run", "--checkpoint-every", "0", "--out", "X"], "checkpoint_every = 0"),
    (["run", "--sample", "Dr50"], "Dr50"),
    (["run", "--config", "nope.toml"], "nope.toml"),
    (["run", "--set", "sample.n_particles=1", "--out", "X"], "sample.n_particles = 1"),
    (["run", "--set", "sample.limits_partcles=8", "--out", "X"],
     "did you mean 'sample.limits_particles'"),
    (["run", "--set", "material.friction", "--out", "X"], "give KEY=VALUE"),
    (["study", "--set", "material.friction=abc", "--out", "X"], "material.friction = 'abc'"),
    (["sweep", "--set", "numerics.threads=0", "--out", "X"], "numerics.threads = 0"),
])
def test_bad_options_exit_2_with_one_line(argv, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err
    assert len([ln for ln in err.splitlines() if ln.strip()]) <= 3  # click: usage + message
    assert not (tmp_path / "X").exists()  # nothing created for a bad configuration


def test_bad_config_file(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    p = tmp_path / "bad.toml"
    p.write_text("[test]\ncrs = 0.3\n")
    assert main(["run", "--config", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "bad.toml" in err and "did you mean 'test.csr'" in err


def test_default_out_never_overwrites(tmp_path):
    cfg = RunConfig.from_preset()
    a = default_out(cfg, tmp_path)
    assert a == tmp_path / "Dr62_CSR0.25_N4000_s1"
    a.mkdir()
    b = default_out(cfg, tmp_path)
    assert b == tmp_path / "Dr62_CSR0.25_N4000_s1-2"


def test_resume_missing_folder(tmp_path, capsys):
    assert main(["resume", str(tmp_path / "missing")]) == 2
    assert "config.json" in capsys.readouterr().err


def test_export_vtk(tmp_path, capsys):
    from voidfabric import Snapshot
    from voidfabric.protocols.writers import SERIES_COLUMNS
    from voidfabric.store import RunWriter

    w = RunWriter.create(tmp_path / "run", {"name": "x"}, SERIES_COLUMNS)
    w.append_records([{"t": 0.0, "step": 0}])
    cell = np.eye(2) * 1e-2
    snap = Snapshot(cell, np.random.default_rng(0).uniform(0, 1e-2, (5, 2)), np.full(5, 1e-3))
    w.add_snapshot(snap, step=0, t=0.0, gamma=0.0, reason="consolidated", record=0)
    w.set_status("finished", "test")
    assert main(["export-vtk", str(w.path), "--out", str(tmp_path / "vtk")]) == 0
    assert (tmp_path / "vtk" / "snap_00000.vtp").exists()
    assert "snap_00000.vtp" in (tmp_path / "vtk" / "snapshots.pvd").read_text()


def test_set_reaches_the_configuration(tmp_path, monkeypatch):
    """--set values are TOML values (or bare text such as auto), applied after the other
    options, the later of two winning; run passes them into the run's configuration, and
    sweep and study into every case's."""
    import voidfabric.protocols.runner as runner
    from voidfabric.cli._settings import parse_settings
    from voidfabric.cli.sweepcmd import case_overrides
    from voidfabric.sweep import Case, case_config

    assert parse_settings(("a.b=16000", "c.d=0.5", "e.f=true", "g.h=auto", 'i.j="x y"',
                           "a.b=2")) == {"a.b": 2, "c.d": 0.5, "e.f": True, "g.h": "auto",
                                         "i.j": "x y"}
    seen = {}

    class Captured(Exception):
        pass

    def capture(cfg, path, progress=True):
        seen["cfg"] = cfg
        raise Captured

    monkeypatch.setattr(runner, "run_test", capture)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(Captured):
        main(["run", "--particles", "16000", "--set", "sample.limits_particles=16000",
              "--set", "material.friction=0.4", "--out", "X"])
    cfg = seen["cfg"]
    assert cfg.sample.n_particles == 16000 and cfg.limits_particles == 16000
    assert cfg.material.friction == 0.4
    ov = case_overrides(16000, None, False, settings=("sample.limits_particles=auto",),
                        cases=[Case("Dr46", 0.16)])
    assert case_config(Case("Dr46", 0.16, seed=3), ov).limits_particles == 4000
