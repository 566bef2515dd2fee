"""A live run beside a reader polling in a tight loop and rival writers.

Before the fix, a ``load_run`` loop held series.h5's HDF5 lock and the run died in
``append_records`` (BlockingIOError), and a resume beside a live run ran too, interleaving
appends. Now: the reader only ever sees a prefix of the records, bit for bit; every rival
writer is refused with one line naming the live writer; the run finishes equal to an
undisturbed one.
"""

from __future__ import annotations

import signal
import threading

import faultlib
import pytest

from voidfabric.errors import RunLockedError, RunStoreError
from voidfabric.protocols.writers import SERIES_SCHEMA
from voidfabric.store import RunWriter, load_run, lock_holder


def test_polling_reader_and_rival_writers_do_not_disturb_a_live_run(reference, tiny_toml,
                                                                     tmp_path):
    out = tmp_path / "live"
    proc = faultlib.start_run(tiny_toml, out)
    seen: list[int] = []
    live_reads: list[int] = []
    problems: list[str] = []
    stop = threading.Event()

    def poll() -> None:
        while not stop.is_set():
            complete = (out / "status.json").exists()  # written last by RunWriter.create
            try:
                run = load_run(out, check_snapshots=False)
            except RunStoreError as exc:
                if complete:
                    problems.append(str(exc))
                continue
            if not faultlib.is_prefix(run.series, reference.series):
                problems.append(f"not a prefix after {len(run.series)} records")
            seen.append(len(run.series))
            state = run.status["state"]
            if run.live:
                live_reads.append(len(run.series))
                if state not in ("running", "finished"):  # finished: just before close()
                    problems.append(f"live run reported as {state}")
            elif state == "running":
                problems.append("a run without a live writer reported as running")

    reader = threading.Thread(target=poll, daemon=True)
    reader.start()
    try:
        # wait until the run is shearing, with its lock held, and hold it there (stopped) while
        # the rivals try: the tiny run would otherwise finish before they start
        assert faultlib.wait_until(faultlib.shearing(out, proc), proc)
        proc.send_signal(signal.SIGSTOP)
        holder = lock_holder(out)
        assert holder is not None, "the run ended before it could be held"
        assert holder["pid"] == proc.pid
        rivals = [faultlib.start_resume(out), faultlib.start_resume(out)]
        with pytest.raises(RunLockedError, match=f"PID {proc.pid} on .* since ") as e:
            RunWriter.reopen(out)
        assert "\n" not in str(e.value)
        with pytest.raises(RunLockedError):
            RunWriter.create(out, {}, SERIES_SCHEMA)
        for rival in rivals:
            rc, _o, err = faultlib.finish(rival)
            lines = [line for line in err.splitlines() if "error" in line]
            if rc == 0:  # started after the run had finished: it says so and does nothing
                # (the run may still be closing its folder: finished is written before exit)
                assert faultlib.status_of(out).get("state") == "finished", err
                continue
            assert rc == 2, err
            # the holder it names is the run, or (once the run has ended) the other rival,
            # which took the lock to find the run finished
            holders = {proc.pid} | {r.pid for r in rivals if r is not rival}
            assert len(lines) == 1 and any(f"PID {pid} " in lines[0] for pid in holders), err
        proc.send_signal(signal.SIGCONT)
        rc, _o, err = faultlib.finish(proc)
        assert rc == 0, err
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGCONT)
        stop.set()
        reader.join(timeout=60)
        if proc.poll() is None:
            proc.kill()
    assert not problems, problems[:3]
    assert live_reads, "the reader never saw the run while it was being written"
    assert seen == sorted(seen)  # records only ever grow
    final = load_run(out)
    assert final.status["state"] == "finished" and not final.live
    faultlib.same_run(reference, final)
