"""The fast tessellation split between threads: the same cells, bit for bit, for any split."""

import numba
import numpy as np
import pytest
from fabric_helpers import hex_lattice

from voidfabric import ConfigError, DataError
from voidfabric.fabric import describe, tessellate
from voidfabric.fabric import tessellation as T

FIELDS = ("areas", "offsets", "vertices", "local", "neighbors", "shifts")


def _same(t1, t2) -> None:
    for name in FIELDS:
        a, b = getattr(t1, name), getattr(t2, name)
        assert a.dtype == b.dtype and np.array_equal(a, b), name


def _chunks(monkeypatch, k: int) -> None:
    """Make the fast route split any packing into k chunks (run on at most numba's threads)."""
    monkeypatch.setattr(T, "_thread_count", lambda threads, n: min(k, n))


@pytest.mark.parametrize("k", [2, 3, 7])
def test_any_split_gives_the_same_cells(any_packing, monkeypatch, k):
    pos, r, cell = any_packing
    one = tessellate(pos, r, cell)
    _chunks(monkeypatch, k)
    _same(tessellate(pos, r, cell, threads=k), one)


def test_a_short_first_buffer_is_grown_to_the_same_cells(any_packing, monkeypatch):
    pos, r, cell = any_packing
    one = tessellate(pos, r, cell)
    _chunks(monkeypatch, 3)
    monkeypatch.setattr(T, "SLOTS_PER_PARTICLE", 0)
    monkeypatch.setattr(T, "CHUNK_SLACK", 0.0)
    monkeypatch.setattr(T, "FIRST_SLACK", 1)
    _same(tessellate(pos, r, cell, threads=3), one)


def test_one_chunk_never_needs_more_than_six_slots_per_particle(any_packing, monkeypatch):
    # Euler's formula on the torus: at most 6 n vertices over n cells, so the first buffer
    # of a one-chunk pass is always large enough (no second pass)
    pos, r, cell = any_packing
    passes = []
    clip = T._clip_chunks
    monkeypatch.setattr(T, "_clip_chunks", lambda *a: passes.append(1) or clip(*a))
    t = tessellate(pos, r, cell, threads=1)
    assert t.offsets[-1] <= 6 * t.n and len(passes) == 1


def _jittered_hex(m: int, seed: int):
    """2 m^2 disks on a jittered hexagonal lattice (spacing 1 mm), radii 0.3-0.47 mm."""
    pos, cell = hex_lattice(m, 1e-3)
    rng = np.random.default_rng(seed)
    pos = pos + rng.uniform(-0.02e-3, 0.02e-3, pos.shape)
    radii = rng.uniform(0.3e-3, 0.47e-3, pos.shape[0])
    return pos, radii, cell


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_two_threads_on_a_large_packing():
    # 5,000 disks: split in two by the package's own rule (1,000 particles per thread)
    pos, r, cell = _jittered_hex(50, 3)
    assert T._thread_count(2, pos.shape[0]) == 2 and T._thread_count(None, 10) == 1
    d1 = describe(pos, r, cell)
    d2 = describe(pos, r, cell, threads=2)
    _same(d2.tessellation, d1.tessellation)
    for name in ("E_d", "A_d", "Theta_d"):
        assert getattr(d2, name) == getattr(d1, name)
    for name in ("e_d", "theta_d", "e_L", "cell_areas", "S0", "S2"):  # the cell moments too
        a, b = getattr(d2, name), getattr(d1, name)
        assert np.array_equal(a, b, equal_nan=True), name


def test_split_names_the_same_particle_outside_its_cell(monkeypatch):
    # the case of test_validation: particle 2 inside the larger disk of particle 0
    cell = np.eye(2) * 4e-3
    pos = [[1e-3, 1e-3], [3e-3, 3e-3], [1.2e-3, 1e-3], [3e-3, 1e-3]]
    r = [0.4e-3, 0.3e-3, 0.1e-3, 0.3e-3]
    _chunks(monkeypatch, 4)
    with pytest.raises(DataError, match=r"particle 2 .*outside its own power cell.*particle 0"):
        tessellate(pos, r, cell, threads=4)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_bad_thread_count_is_refused(bad):
    pos, r, cell = _jittered_hex(4, 0)
    with pytest.raises(ConfigError, match=r"threads = .* must be an integer >= 1"):
        describe(pos, r, cell, threads=bad)


def test_automatic_threads_split_only_large_packings(monkeypatch):
    """threads=None: one thread for packings below AUTO_PARTICLES_PER_THREAD per thread, the
    process's CPU share (here 2) for large ones; an explicit count is taken as given."""
    monkeypatch.setattr(T, "max_threads", lambda: 2)
    monkeypatch.setattr(T.numba.config, "NUMBA_NUM_THREADS", 4)
    auto = T.AUTO_PARTICLES_PER_THREAD
    assert T._thread_count(None, 4000) == 1
    assert T._thread_count(None, 2 * auto - 1) == 1
    assert T._thread_count(None, 2 * auto) == 2
    assert T._thread_count(None, 1_000_000) == 2  # never beyond the CPU share
    assert T._thread_count(2, 4000) == 2  # explicit: from MIN_PARTICLES_PER_THREAD each
