"""e_max and e_min compacted at the same time (two threads, one engine thread each): the same
bits as one after the other, through interruptions and failures."""

from __future__ import annotations

import io
import threading

import pytest

from voidfabric.protocols import prepare as prep
from voidfabric.protocols.prepare import void_ratio_limits
from voidfabric.protocols.progress import ProgressEvent, Reporter


class Stop(Exception):
    """Raised from a callback to interrupt the pair."""


@pytest.fixture()
def together(monkeypatch, tmp_path):
    """Concurrent limits, in a cache of the test's own."""
    monkeypatch.setenv("VOIDFABRIC_CACHE", str(tmp_path))
    monkeypatch.setattr(prep, "CONCURRENT_LIMITS", True)


@pytest.fixture(scope="module")
def apart(tiny_cfg):
    """The limits of the tiny sample, one compaction after the other, no cache."""
    return void_ratio_limits(tiny_cfg, use_cache=False)


def _same_limits(a, b) -> None:
    assert a.e_max_compaction == b.e_max_compaction
    assert a.e_min_compaction == b.e_min_compaction
    assert (a.e_max, a.e_min) == (b.e_max, b.e_min)
    assert a.e_max == a.e_max_compaction.void_ratio and a.e_min == a.e_min_compaction.void_ratio


def test_automatic_choice(monkeypatch):
    """Together only with the automatic thread count, two CPUs or more to this process (a
    sweep's share), a machine not already busy, and at most two threads for one compaction."""
    from voidfabric.config import RunConfig
    from voidfabric.dem import threads as policy

    monkeypatch.setattr(prep, "CONCURRENT_LIMITS", None)
    for n, cpus, busy, expected in ((4000, 2, False, True), (4000, 2, True, False),
                                    (4000, 1, False, False), (4000, 4, False, False),
                                    (2500, 4, False, True), (800, 16, False, True)):
        # 4,000 disks on 4 CPUs: one compaction takes 4 threads (one per 1,000 disks), and
        # more than two threads can beat the pair; 2,500 disks take at most 2
        cfg = RunConfig.from_preset(**{"sample.n_particles": n})
        assert cfg.numerics.threads is None
        monkeypatch.setattr(policy, "max_threads", lambda c=cpus: c)
        monkeypatch.setattr(policy, "machine_busy", lambda b=busy: b)
        assert prep._concurrent(cfg) is expected, (n, cpus, busy)
        for fixed in (1, 2):
            assert prep._concurrent(cfg.with_overrides(**{"numerics.threads": fixed})) is False


def test_together_gives_the_same_bits(tiny_cfg, apart, together, tmp_path):
    infos = []
    threads = set()

    def progress(info):
        infos.append(info)
        threads.add(threading.current_thread().name)

    got = void_ratio_limits(tiny_cfg, progress=progress)
    _same_limits(got, apart)
    assert not got.cached and not list(tmp_path.rglob("*.partial"))
    # both ran, each in its own thread, reported as one phase with both stages
    assert threads == {"voidfabric-e_max", "voidfabric-e_min"}
    assert {i.phase for i in infos} == {"e_max + e_min"}
    last = infos[-1]
    assert [s.phase for s in last.stages] == ["e_max", "e_min"]
    assert last.steps == sum(s.steps for s in last.stages)
    assert ProgressEvent.from_dict(last.to_dict()) == last  # what a sweep's queue carries
    assert {s.steps for s in last.stages} == {apart.e_max_compaction.steps,
                                                           apart.e_min_compaction.steps}
    out = io.StringIO()
    Reporter(stream=out).update(last.with_(elapsed=3.0))
    text = out.getvalue()
    assert text.startswith("e_max + e_min") and "e_max: e " in text and "e_min: e " in text
    # cached: the second call reads it
    assert void_ratio_limits(tiny_cfg).cached


def test_interrupted_pair_continues_to_the_same_bits(tiny_cfg, apart, together, tmp_path):
    """Interrupted every 5 progress reports (the pair takes ~60), both compactions continue
    from their own progress files; the result is the uninterrupted one."""
    calls = {"n": 0}
    firsts: dict[str, list[int]] = {"e_max": [], "e_min": []}  # first report of each try
    seen: set[str] = set()

    def progress(info):
        # the pair reports both; once one has finished, the other goes on alone
        for one in info.stages or (info,):
            if one.phase not in seen:
                seen.add(one.phase)
                firsts[one.phase].append(one.steps)
        calls["n"] += 1
        if calls["n"] % 5 == 0:
            raise Stop

    stops = 0
    for _ in range(200):
        seen.clear()
        try:
            got = void_ratio_limits(tiny_cfg, progress=progress, checkpoint_every=1e9)
            break
        except Stop:
            stops += 1
            assert sorted(p.name.split("-")[-1] for p in tmp_path.rglob("*.partial")) \
                == ["e_max.partial", "e_min.partial"]
    else:
        raise AssertionError("the limits never finished")
    assert stops >= 5
    # every restart of each compaction went on from where it had stopped
    for st, steps in firsts.items():
        assert len(steps) >= 3 and steps == sorted(steps) and steps[-1] > steps[0], st
    _same_limits(got, apart)
    assert not list(tmp_path.rglob("*.partial"))


def test_a_failure_in_one_stops_both_and_is_raised(tiny_cfg, apart, together, tmp_path):
    class Broken(Exception):
        pass

    seen = {"n": 0}

    def check():
        seen["n"] += 1
        if threading.current_thread().name == "voidfabric-e_min" and seen["n"] > 6:
            raise Broken("e_min went wrong")

    with pytest.raises(Broken, match="e_min went wrong"):
        void_ratio_limits(tiny_cfg, check=check)
    # both saved their progress; the next call finishes from there to the same bits
    assert len(list(tmp_path.rglob("*.partial"))) == 2
    _same_limits(void_ratio_limits(tiny_cfg), apart)


def test_each_compaction_alone_then_the_pair(tiny_cfg, apart, together, tmp_path):
    """A sweep's two workers run ``only="e_max"`` and ``only="e_min"``; the call after them
    only completes the pair (the cache entry), with the same bits."""
    got = {}
    for st in ("e_min", "e_max"):
        infos = []
        r = void_ratio_limits(tiny_cfg, only=st, progress=infos.append)
        assert r.stage == st and not r.cached and {i.phase for i in infos} == {st}
        got[st] = r.result
        assert not list(tmp_path.rglob("*.vfdata"))  # nothing cached yet
    assert (got["e_max"], got["e_min"]) == (apart.e_max_compaction, apart.e_min_compaction)
    infos = []
    both = void_ratio_limits(tiny_cfg, progress=infos.append)
    assert not infos and not both.cached  # no step taken: both were done
    _same_limits(both, apart)
    assert not list(tmp_path.rglob("*.partial"))
    again = void_ratio_limits(tiny_cfg, only="e_max")
    assert again.cached and again.result == apart.e_max_compaction
    with pytest.raises(ValueError, match="only = 'e_mid' must be one of"):
        void_ratio_limits(tiny_cfg, only="e_mid")


def test_sweep_preparation_stages_fill_the_cache(together, tmp_path):
    """The sweep's tasks on one worker after the other: e_max, e_min, the pair; then the
    cached limits are those of one call."""
    from dataclasses import asdict

    from tinycase import TINY

    from voidfabric.sweep import Case, case_config, prepare_stage

    ov = {**{k: v for k, v in TINY.items() if k != "name"}, "quick": True}
    case = asdict(Case("Dr62", 0.25, 3))
    res = [prepare_stage(kind, case, ov) for kind in ("limits/e_max", "limits/e_min", "limits")]
    assert [r.ok for r in res] == [True] * 3, res
    assert [r.label for r in res] == ["prep e_max s3", "prep e_min s3", "prep e_max/e_min s3"]
    cfg = case_config(Case("Dr62", 0.25, 3), ov)
    cached = void_ratio_limits(cfg)
    assert cached.cached
    _same_limits(cached, void_ratio_limits(cfg, use_cache=False))


def test_the_cache_entry_is_the_plain_form_of_the_limits(tiny_cfg, apart, together, tmp_path):
    """The entry on disk is :meth:`Limits.entry` (its two compactions under "emax" and
    "emin"), read back to the same Limits; an entry that is not one of limits is a miss
    (computed again and replaced), not an error."""
    from voidfabric import cache as vcache
    from voidfabric.io.datafile import read_data, write_data

    kind, version = "cache.limits", vcache.CACHE_VERSION
    first = void_ratio_limits(tiny_cfg)  # where the entry of these limits lives
    assert not first.cached
    planted = {"e_max": 0.3}  # in its place: no compactions
    write_data(first.cache_file, planted, kind=kind, version=version)
    assert read_data(first.cache_file, kind=kind, versions=version) == planted
    got = void_ratio_limits(tiny_cfg)
    assert not got.cached and got.cache_file == first.cache_file
    _same_limits(got, apart)
    raw = read_data(got.cache_file, kind=kind, versions=version)
    assert raw == got.entry() and set(raw) == {"e_max", "e_min", "emax", "emin", "key"}
    assert raw["emax"]["friction"] == tiny_cfg.sample.emax_friction
    again = void_ratio_limits(tiny_cfg)
    assert again.cached and again.cache_file == got.cache_file
    assert again == prep.Limits.from_entry(raw, cached=True, cache_file=got.cache_file)
    assert again.compaction("e_min") == apart.e_min_compaction
    with pytest.raises(ValueError, match="must be one of"):
        again.compaction("emin")
