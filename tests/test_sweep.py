"""The sweep: case parsing, and a local Dask cluster run of stub cases that is interrupted,
resumed (finished cases skipped, partial ones continued) and survives a failing case."""

from __future__ import annotations

import functools
import json
import os
import sys
import time
from pathlib import Path

import pytest

from voidfabric.errors import ConfigError
from voidfabric.protocols.progress import ProgressEvent
from voidfabric.sweep import Case, default_cases, parse_cases, run_case

distributed = pytest.importorskip("distributed")


def test_default_cases_are_table1():
    cases = default_cases()
    assert len(cases) == 9
    assert {(c.sample, c.csr) for c in cases} >= {("Dr46", 0.16), ("Dr62", 0.25), ("Dr74", 0.4)}
    assert len(default_cases(seeds=2)) == 18
    assert Case("Dr62", 0.25, 3).name == "Dr62_CSR0.25_s3"


def test_parse_cases():
    assert parse_cases(None) == default_cases()
    assert [c.csr for c in parse_cases("Dr46")] == [0.16, 0.18, 0.20]
    assert parse_cases(["Dr62:0.25, Dr74:0.3", "Dr62:0.25"], seeds=2) == [
        Case("Dr62", 0.25, 1), Case("Dr62", 0.25, 2), Case("Dr74", 0.3, 1), Case("Dr74", 0.3, 2)]
    assert len(parse_cases("all")) == 9
    for bad in ("Dr50:0.2", "Dr62:x", "Dr62:1.5"):
        with pytest.raises(ConfigError, match="--cases"):
            parse_cases(bad)


# ------------------------------------------------------------------ a stub protocol
class _StubRun:
    def __init__(self, status):
        self.status = status


def _write(path, obj):
    """Atomic JSON write (as the run store does): a kill never leaves a truncated file."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj))
    os.replace(tmp, path)


def stub_run_test(config=None, out=None, *, resume=False, progress=False, **kw):
    """Mimics run_test: a folder with config.json/status.json and resumable 'work' steps.

    Case names with CSR 0.4 fail; the number of steps is in work.json ('target')."""
    folder = Path(out)
    name = folder.name
    if "CSR0.4" in name:
        raise RuntimeError("stub failure")
    work = folder / "work.json"
    if not resume:
        folder.mkdir(parents=True, exist_ok=False)
        _write(folder / "config.json", {"name": name})
        target = 2 if "CSR0.16" in name else 10
        _write(work, {"done": 0, "target": target, "starts": []})
    w = json.loads(work.read_text())
    w["starts"].append(w["done"])
    _write(work, w)
    _write(folder / "status.json", {"state": "running", "reason": ""})
    while w["done"] < w["target"]:
        time.sleep(0.3)
        w["done"] += 1
        _write(work, w)
        if progress:
            progress(ProgressEvent(phase="stub", cycle=w["done"], gamma=0.01 * w["done"]))
    st = {"state": "finished", "reason": "stub done"}
    _write(folder / "status.json", st)
    return _StubRun(st)


@pytest.fixture()
def by_value():
    import cloudpickle

    mod = sys.modules[__name__]
    cloudpickle.register_pickle_by_value(mod)
    yield
    cloudpickle.unregister_pickle_by_value(mod)


def test_run_case_skip_resume_restart(tmp_path):
    fn = functools.partial(run_case, runner=stub_run_test)  # the public CaseRunner hook
    c = {"sample": "Dr62", "csr": 0.25, "seed": 1}
    r = fn(c, str(tmp_path))
    assert (r.state, r.action) == ("finished", "new")
    assert fn(c, str(tmp_path)).state == "skipped"
    # a partial folder resumes where it stopped
    d = tmp_path / "Dr62_CSR0.25_s1"
    w = json.loads((d / "work.json").read_text())
    w["done"] = 4
    (d / "work.json").write_text(json.dumps(w))
    (d / "status.json").write_text(json.dumps({"state": "running"}))
    r = fn(c, str(tmp_path))
    assert (r.state, r.action) == ("finished", "resumed")
    assert json.loads((d / "work.json").read_text())["starts"] == [0, 4]
    # a folder without config.json is moved aside and the case restarts
    b = tmp_path / "Dr46_CSR0.18_s1"
    b.mkdir()
    (b / "junk").write_text("x")
    r = fn({"sample": "Dr46", "csr": 0.18, "seed": 1}, str(tmp_path))
    assert r.action == "restarted" and r.state == "finished"
    assert list(tmp_path.glob("Dr46_CSR0.18_s1.broken-*"))
    r = fn({"sample": "Dr74", "csr": 0.4, "seed": 1}, str(tmp_path))
    assert r.state == "failed" and "stub failure" in r.reason and r.error
    assert set(r.to_dict()) == {"case", "path", "state", "action", "reason", "wall_s", "error"}


def test_sweep_interrupted_then_resumed(tmp_path, by_value):
    from voidfabric.sweep import run_sweep

    cases = [Case("Dr46", 0.16), Case("Dr46", 0.18), Case("Dr62", 0.25), Case("Dr74", 0.4)]

    def interrupt(result):
        # Ctrl-C once the first case has completed and another has made progress (waited
        # for: on a loaded machine the second worker may start late)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            done = [json.loads((tmp_path / c.name / "work.json").read_text())["done"]
                    for c in cases[1:3] if (tmp_path / c.name / "work.json").exists()]
            if any(0 < n < 10 for n in done):
                break
            time.sleep(0.05)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(cases, tmp_path, workers=2, progress=False, compare=False,
                  runner=stub_run_test, on_result=interrupt)
    first = json.loads((tmp_path / "sweep.json").read_text())
    assert first["interrupted"] is True

    def snapshot():
        out = {}
        for c in cases[:3]:
            d = tmp_path / c.name
            # the stub writes work.json, then status.json: a case stopped between the two
            # (a worker that had just started it) has no state yet
            if (d / "work.json").exists():
                st = (json.loads((d / "status.json").read_text())["state"]
                      if (d / "status.json").exists() else None)
                out[c.name] = (st, json.loads((d / "work.json").read_text())["done"])
        return out

    before = snapshot()
    time.sleep(1.5)  # 5 stub steps: the interrupted cases must really have stopped
    assert snapshot() == before
    assert any(st == "running" and 0 < n for st, n in before.values()), before
    assert any(st == "finished" for st, _ in before.values()), before

    res = run_sweep(cases, tmp_path, workers=2, progress=False, compare=False,
                    runner=stub_run_test)
    states = {r.case: (r.state, r.action) for r in res.results}
    written = json.loads((tmp_path / "sweep.json").read_text())["results"]
    assert [r["case"] for r in written] == [c.name for c in cases]
    assert [(r["state"], r["action"]) for r in written] == [states[c.name] for c in cases]
    assert states["Dr74_CSR0.4_s1"][0] == "failed"  # reported, the others still ran
    for c in cases[:3]:
        w = json.loads((tmp_path / c.name / "work.json").read_text())
        assert w["done"] == w["target"]
        st, action = states[c.name]
        if c.name not in before:
            assert (st, action) == ("finished", "new")
        elif before[c.name][0] == "finished":
            assert (st, action) == ("skipped", "skipped")
        else:  # resumed where it had stopped, not restarted
            assert (st, action) == ("finished", "resumed")
            assert w["starts"] == [0, before[c.name][1]]
    assert not res.interrupted and len(res.failed) == 1


def test_missing_dask_is_one_line(monkeypatch, capsys):
    import voidfabric.sweep as sw
    from voidfabric.cli import main

    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(ConfigError, match=r"pip install 'voidfabric\[sweep\]'"):
        sw.run_sweep([Case("Dr62", 0.25)], "unused")
    assert main(["sweep", "--cases", "Dr62:0.25", "--out", "unused"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "dask[distributed]" in err[0]


def test_sweep_on_an_existing_scheduler(tmp_path, by_value):
    from voidfabric.sweep import run_sweep

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        res = run_sweep([Case("Dr46", 0.16)], tmp_path, scheduler=cluster.scheduler_address,
                        progress=False, compare=False, runner=stub_run_test)
        assert res.scheduler == cluster.scheduler_address and res.workers == 1
        assert [r.state for r in res.results] == ["finished"]
        # the cluster is not ours: it is still up after the sweep
        assert cluster.status.name == "running"
    with pytest.raises(ConfigError, match="--scheduler"):
        run_sweep([Case("Dr46", 0.16)], tmp_path, scheduler="tcp://127.0.0.1:9",
                  progress=False, compare=False, runner=stub_run_test, connect_timeout=2)


def test_sweep_cli_bad_cases_is_one_line(capsys):
    from voidfabric.cli import main

    assert main(["sweep", "--cases", "Dr99:0.2", "--out", "unused"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown sample" in err[-1]


def test_thread_policy_never_oversubscribes():
    from voidfabric.sweep import thread_policy

    assert thread_policy(2, cores=2) == 1
    assert thread_policy(1, cores=2) == 2
    assert thread_policy(3, cores=2) == 1
    assert thread_policy(4, cores=16) == 4
    for w in range(1, 9):
        for cores in range(1, 9):
            t = thread_policy(w, cores)
            assert t >= 1 and (w * t <= cores or t == 1)


def test_one_case_table():
    import voidfabric.sweep as sw
    from voidfabric.config import CASES

    assert not hasattr(sw, "TABLE1") and not hasattr(sw, "remove_case")
    assert [(c.sample, c.csr) for c in default_cases()] == [
        (s, c) for s, csrs in CASES.items() for c in csrs]


def test_preparation_tasks_split_the_limits(tmp_path):
    """Per seed: e_max and e_min as two tasks (two workers run them at the same time), the
    pair completed after both, each sample after that, each case after its sample."""
    from voidfabric import sweep

    class Client:
        def __init__(self):
            self.calls = []

        def submit(self, fn, kind, case, ov, qname, after=None, pure=False, key=""):
            self.calls.append((kind, case["sample"], case["seed"], after))
            return len(self.calls) - 1

    cases = [Case("Dr46", 0.16, 1), Case("Dr46", 0.18, 1), Case("Dr62", 0.25, 1),
             Case("Dr62", 0.25, 2)]
    client = Client()
    deps = sweep._submit_preparation(client, cases, tmp_path, {}, "q")
    kinds = [(k, s, seed) for k, s, seed, _ in client.calls]
    for seed in (1, 2):
        first = [i for i, (k, _, sd) in enumerate(kinds) if sd == seed]
        halves = [i for i in first if kinds[i][0] in ("limits/e_max", "limits/e_min")]
        (pair,) = [i for i in first if kinds[i][0] == "limits"]
        assert len(halves) == 2 and client.calls[pair][3] == halves
        for i in first:
            if kinds[i][0] == "sample":
                assert client.calls[i][3] == pair
    assert sum(k == "sample" for k, _, _ in kinds) == 3
    assert client.calls[deps[cases[0]]][:3] == ("sample", "Dr46", 1)
    assert deps[cases[0]] == deps[cases[1]] != deps[cases[2]]
