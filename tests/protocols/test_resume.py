"""Crash safety: SIGKILL at a random moment + resume gives the same records bit for bit;
SIGINT, SIGTERM and SIGHUP write a checkpoint, mark the run "interrupted" and exit with
128 + the signal number (130, 143, 129); the folder stays loadable and resumes bit for bit."""

from __future__ import annotations

import json
import random
import signal
import time

import pytest
import tinycase

from voidfabric.protocols.runner import run_test
from voidfabric.store import RunWriter, load_run


@pytest.fixture(scope="module")
def reference(tiny_cfg, tiny_prepared, tmp_path_factory):
    """The tiny case run once, uninterrupted."""
    out = tmp_path_factory.mktemp("ref") / "run"
    run = run_test(tiny_cfg, out)
    assert run.status["state"] == "finished"
    return run


@pytest.fixture(scope="module")
def tiny_toml(tiny_cfg, tmp_path_factory):
    p = tmp_path_factory.mktemp("cfg") / "tiny.toml"
    p.write_text(tiny_cfg.to_toml())
    return p


def _start(toml, out):
    return tinycase.start_cli("run", "--config", str(toml), "--out", str(out), "--no-progress")


def test_sigkill_then_resume_is_bit_identical(reference, tiny_toml, tmp_path):
    tinycase.sigkill_then_resume(tiny_toml, tmp_path / "killed", reference, max_wait=1.5)


def _interrupt_and_resume(reference, toml, out, signum):
    proc = _start(toml, out)
    assert tinycase.wait_for(out / "checkpoint.vfdata", proc), proc.communicate()
    # a random moment of the shear, which on a fast idle machine ends well within 0.5 s of
    # the first checkpoint
    time.sleep(random.uniform(0.0, 0.05))
    # hold the run where it is while the signal is sent, so that it arrives while the run is
    # still writing its folder (a run that has already written "finished" is left to end)
    proc.send_signal(signal.SIGSTOP)
    if json.loads((out / "status.json").read_text())["state"] != "finished":
        proc.send_signal(signum)
    proc.send_signal(signal.SIGCONT)
    _, err = proc.communicate(timeout=300)
    if proc.returncode == 0:  # finished before the signal was seen: nothing to test
        pytest.skip(f"the tiny run finished before {signum.name} arrived")
    assert proc.returncode == 128 + signum, err
    assert f"interrupted ({signum.name})" in err and "voidfabric resume" in err
    status = json.loads((out / "status.json").read_text())
    assert status["state"] == "interrupted" and status["reason"] == signum.name
    assert status["pid"] == proc.pid
    assert RunWriter.reopen(out).read_checkpoint() is not None
    partial = load_run(out)  # an interrupted run is a consistent, loadable folder
    assert 1 <= len(partial.series) < len(reference.series)
    resumed = run_test(out=out, resume=True)
    assert resumed.status["state"] == "finished"
    tinycase.same_run(reference, resumed)


def test_sigterm_checkpoints_exits_143_and_resumes_bit_identical(reference, tiny_toml, tmp_path):
    _interrupt_and_resume(reference, tiny_toml, tmp_path / "term", signal.SIGTERM)


@pytest.mark.slow  # more subprocess runs: minutes on a loaded 2-core machine
@pytest.mark.parametrize("signum", [signal.SIGHUP, signal.SIGINT])
def test_sighup_sigint_checkpoint_and_resume_bit_identical(reference, tiny_toml, tmp_path,
                                                           signum):
    _interrupt_and_resume(reference, tiny_toml, tmp_path / signum.name, signum)


def test_resume_cli_refuses_nothing_and_finished(reference, tmp_path):
    from voidfabric.cli import main

    assert main(["resume", str(tmp_path / "none")]) == 2
    assert main(["resume", str(reference.path), "--no-progress"]) == 0


def test_resume_of_a_finished_run_changes_nothing(reference, tmp_path):
    """A resume that reaches the lock after the run finished (the CLI's own 'already finished'
    check raced with the end of the run) must not restore the last checkpoint: that would
    take records back and run them again."""
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(reference.path, out)
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()
              and p.name != "writer.lock"}
    run = run_test(out=out, resume=True)
    assert run.status["state"] == "finished"
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()
             and p.name != "writer.lock"}
    assert after == before


def test_status_tells_the_shear_and_its_last_checkpoint(tiny_cfg, tiny_prepared, tmp_path):
    """While a run shears, status.json says so ("running", "shearing", not the preparation it
    came from) with the progress of its last checkpoint: a reader of the folder sees where the
    run is. Read at every progress report of a tiny run checkpointing twice a second."""
    out = tmp_path / "run"
    seen = []

    def progress(ev):
        if ev.phase != "finished" and (out / "checkpoint.vfdata").exists():
            seen.append(json.loads((out / "status.json").read_text()))

    run = run_test(tiny_cfg.with_overrides(checkpoint_every=0.5), out, progress=progress)
    assert run.status["state"] == "finished"
    assert seen and all((s["state"], s["reason"]) == ("running", "shearing") for s in seen)
    steps = [s["step"] for s in seen]
    assert steps == sorted(steps) and all(isinstance(s["cycle"], int) for s in seen)
    assert 0 <= steps[-1] <= run.status["step"]


def test_status_counts_the_shear_steps_by_engine_thread_count(tiny_cfg, tiny_prepared, tmp_path):
    """The finished status counts the shear steps of each engine thread count; they add up to
    the steps of the shear, and the CLI summary prints the shares."""
    from voidfabric.cli.runcmd import _summary
    from voidfabric.store import load_run

    out = tmp_path / "run"
    run = run_test(tiny_cfg, out)
    counts = run.status["engine_threads"]
    assert counts and all(int(k) >= 1 and v > 0 for k, v in counts.items())
    shear_steps = run.series["step"].iloc[-1] - run.series["step"].iloc[0]
    assert sum(counts.values()) == shear_steps
    assert "engine threads  " in _summary(load_run(out))
