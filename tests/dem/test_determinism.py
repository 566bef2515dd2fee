"""Bit-exact results: any thread count, any chunking of run(), restarts from get_state."""

from __future__ import annotations

import json

import numba
import numpy as np
import pytest

from voidfabric.dem import Material, Simulation, StressServo
from voidfabric.errors import DataError

from .conftest import load_dense200

MAT = Material(friction=0.5, local_damping=0.05, viscous_damping=0.02)


def _sim(threads):
    sim = Simulation(load_dense200(), MAT, dt=2e-8, threads=threads, skin=2e-5)
    sim.L = [[0.0, 300.0], [0.0, 0.0]]
    return sim


def _fingerprint(sim):
    st = sim.get_state()
    return {k: v for k, v in st.items() if isinstance(v, np.ndarray)}


def _plain_round_trip(state, folder):
    """Store the state as arrays (npz without pickle) plus JSON, and read it back: only
    plain data survives this."""
    arrays = {k: v for k, v in state.items() if isinstance(v, np.ndarray)}
    rest = {k: v for k, v in state.items() if k not in arrays}
    np.savez(folder / "state.npz", **arrays)
    (folder / "state.json").write_text(json.dumps(rest))
    with np.load(folder / "state.npz", allow_pickle=False) as z:
        back = {k: z[k] for k in z.files}
    back.update(json.loads((folder / "state.json").read_text()))
    return back


def test_state_is_plain_data():
    """get_state holds numpy arrays of numbers, numbers, bools, strings and dicts of those:
    what the versioned data files store (no objects, no pickle)."""
    def plain(v):
        if isinstance(v, np.ndarray):
            return v.dtype.kind in "biuf"
        if isinstance(v, dict):
            return all(isinstance(k, str) and plain(x) for k, x in v.items())
        return isinstance(v, (bool, int, float, str)) or v is None

    st = _sim(1).get_state()
    bad = [k for k, v in st.items() if not plain(v)]
    assert not bad


def _same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].shape == b[k].shape, k
        assert np.array_equal(a[k], b[k]), k


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_identical_bits_with_one_and_two_threads():
    s1 = _sim(1)
    s2 = _sim(2)
    s1.run(6000)
    s2.run(6000)
    assert s1.n_rebuilds > 0
    _same(_fingerprint(s1), _fingerprint(s2))


def test_chunked_runs_and_restarts_are_bit_identical(tmp_path):
    a = _sim(None)
    a.run(5000)
    b = _sim(None)
    for k in (1, 999, 1, 1500, 2499):
        b.run(k)
    _same(_fingerprint(a), _fingerprint(b))
    # restart from a saved state (through plain data files, no pickle) and continue
    state = _plain_round_trip(a.get_state(), tmp_path)
    c = Simulation.from_state(state, threads=1)
    servo = StressServo(110e3, 90e3, max_rate=50.0)
    na = a.run(3000, servo=servo)
    nc = c.run(3000, servo=servo)
    assert na == nc
    _same(_fingerprint(a), _fingerprint(c))
    ma, mc = a.measure(), c.measure()
    assert np.array_equal(ma.stress, mc.stress)
    assert ma.work_on_cell == mc.work_on_cell


def test_snapshot_round_trip_keeps_forces():
    mat = MAT.replace(viscous_damping=0.0)  # contact forces are then elastic + friction
    a = Simulation(load_dense200(), mat, dt=2e-8, skin=2e-5)
    a.L = [[0.0, 300.0], [0.0, 0.0]]
    a.run(3000)
    snap = a.to_snapshot()
    b = Simulation(snap, mat, dt=2e-8, skin=2e-5)
    ma, mb = a.measure(), b.measure()
    assert ma.n_contacts == mb.n_contacts
    assert np.allclose(mb.stress, ma.stress, rtol=1e-8, atol=1e-6)
    assert np.isclose(mb.elastic_tangential, ma.elastic_tangential, rtol=1e-8)
    # snapshot velocities are full velocities (u + L x); the new simulation has L = 0
    assert np.allclose(snap.velocities, a.velocities + snap.positions @ a.L.T)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_serial_and_parallel_kernels_mix_bit_for_bit():
    """One thread runs the fused serial kernel (net forces summed in the pair pass, slots
    written only when a caller can read them), two threads the parallel one (slots gathered):
    handing the state from one to the other between blocks, with and without a stop test
    and across rebuilds, changes no bit."""
    ref = _sim(2)
    mixed = _sim(1)
    stop = ("xy", 1e12, 1)  # never reached: every step writes its slots
    for k, (threads, stop_when) in enumerate([(1, None), (2, stop), (1, stop), (2, None),
                                              (1, None), (1, stop)]):
        if k > 0:
            mixed = Simulation.from_state(mixed.get_state(), threads=threads)
        steps = 700 + 113 * k
        assert ref.run(steps, stop_when=stop_when) == steps
        assert mixed.run(steps, stop_when=stop_when) == steps
        _same(_fingerprint(ref), _fingerprint(mixed))
    assert ref.n_rebuilds > 0
    ma, mb = ref.measure(), mixed.measure()
    assert np.array_equal(ma.stress, mb.stress)
    assert ma.unbalanced_force == mb.unbalanced_force
    assert np.array_equal(ref.net_forces(), mixed.net_forces())


def test_a_state_of_another_slot_layout_is_refused():
    """A state whose force slots are not in pair order (no ``slot_order`` key, or another
    one) is refused in one line, never loaded with its slot values misplaced."""
    a = _sim(1)
    a.run(300)
    state = a.get_state()
    assert state["slot_order"] == "pair"
    for bad in ({k: v for k, v in state.items() if k != "slot_order"},
                dict(state, slot_order="by-colour"),
                {k: v for k, v in state.items() if k != "dt_floor_overlap"}):
        with pytest.raises(DataError, match="another engine layout.*prepare the sample again"):
            Simulation.from_state(bad)
    Simulation.from_state(state)  # the engine's own state loads
