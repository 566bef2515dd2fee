"""One sweep or study per folder, live writers' case folders never renamed, the engine's own
thread choice, a lost scheduler in one line."""

from __future__ import annotations

from dataclasses import asdict

import pytest

from voidfabric.errors import RunLockedError, SweepError
from voidfabric.store import RunLock
from voidfabric.sweep import Case, case_config, run_case


def test_a_live_writers_folder_without_config_is_never_renamed(tmp_path):
    case = Case("Dr62", 0.25, 1)
    folder = tmp_path / case.name
    folder.mkdir()
    lock = RunLock(folder)
    lock.acquire()  # a writer that has not written config.json yet
    try:
        called = []
        res = run_case(asdict(case), str(tmp_path), runner=lambda *a, **k: called.append(a))
    finally:
        lock.release()
    assert res.state == "skipped" and "being written by PID" in res.reason
    assert called == [] and folder.is_dir()
    assert [p.name for p in tmp_path.iterdir()] == [case.name]  # nothing moved aside


def test_a_second_sweep_on_one_folder_is_refused_in_one_line(tmp_path):
    pytest.importorskip("distributed")
    from voidfabric.sweep import run_sweep

    holder = RunLock(tmp_path, "sweep.lock")
    holder.acquire()  # the first study
    try:
        with pytest.raises(RunLockedError, match=r"already being written by PID .*sweep\.lock"):
            run_sweep([Case("Dr62", 0.25, 1)], tmp_path, workers=1, progress=False)
    finally:
        holder.release()


def test_cases_leave_the_thread_count_to_the_engine():
    cfg = case_config(Case("Dr62", 0.25, 1))
    assert cfg.numerics.threads is None  # the engine's timed choice, 1 on a busy machine
    assert case_config(Case("Dr62", 0.25, 1), {"threads": 2}).numerics.threads == 2


def test_a_lost_scheduler_is_one_line_and_sweep_json(tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    from voidfabric import sweep as S

    def lost(*a, **k):
        from distributed.client import (
            CancelledFuturesGroup,
            FutureCancelledError,
            FuturesCancelledError,
        )

        why = "scheduler-connection-lost"
        raise FuturesCancelledError([CancelledFuturesGroup(
            errors=[FutureCancelledError("vf-case-x", why)], reason=why)])

    monkeypatch.setattr(distributed, "wait", lost)
    victim = tmp_path.parent / f"{tmp_path.name}-victim.json"
    victim.write_text("precious")
    (tmp_path / "sweep.json").symlink_to(victim)  # planted in the study folder
    with pytest.raises(SweepError, match="scheduler was lost.*run the sweep again") as info:
        S.run_sweep([Case("Dr62", 0.25, 1)], tmp_path, workers=1, progress=False,
                    compare=False, prepare=False, runner=lambda *a, **k: None)
    assert "\n" not in str(info.value)
    assert (tmp_path / "sweep.json").is_file() and not (tmp_path / "sweep.json").is_symlink()
    assert victim.read_text() == "precious"  # replaced the link, never wrote through it
