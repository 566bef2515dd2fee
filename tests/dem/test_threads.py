"""Thread policy: the CPU share, the sweep's worker count, and the same bits whatever the
automatic policy chooses."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from voidfabric.dem import Material, Simulation
from voidfabric.dem import threads as policy
from voidfabric.errors import ConfigError

from .conftest import load_dense200


def test_workers_share_the_cpus(monkeypatch):
    from voidfabric import _jit  # where the CPU share is computed (dem.threads re-exports it)

    monkeypatch.setattr(_jit, "available_cpus", lambda: 8)
    monkeypatch.setattr(numba.config, "NUMBA_NUM_THREADS", 8)
    monkeypatch.delenv(policy.WORKERS_ENV, raising=False)
    assert policy.max_threads() == 8
    monkeypatch.setenv(policy.WORKERS_ENV, "3")
    assert policy.max_threads() == 2  # 8 // 3: never more threads than the share
    monkeypatch.setenv(policy.WORKERS_ENV, "16")
    assert policy.max_threads() == 1
    assert policy.candidate_threads(10**6) == [1]
    monkeypatch.setenv(policy.WORKERS_ENV, "2")
    assert policy.candidate_threads(10**6) == [1, 4]
    assert policy.candidate_threads(1500) == [1]  # too small for two threads


@pytest.mark.parametrize("raw", ["0", "two", "-1"])
def test_bad_worker_count_is_a_one_line_config_error(monkeypatch, raw):
    monkeypatch.setenv(policy.WORKERS_ENV, raw)
    with pytest.raises(ConfigError, match=policy.WORKERS_ENV) as err:
        policy.max_threads()
    assert "\n" not in str(err.value)


def test_explicit_threads_are_checked():
    with pytest.raises(ConfigError):
        Simulation(load_dense200(), Material(), threads=0)
    with pytest.raises(ConfigError):
        Simulation(load_dense200(), Material(), threads=numba.config.NUMBA_NUM_THREADS + 1)


def _state_arrays(sim):
    return {k: v for k, v in sim.get_state().items() if isinstance(v, np.ndarray)}


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_automatic_policy_switching_threads_mid_run_keeps_the_bits(monkeypatch):
    """Trials every call, 5 steps each, between 1 and 2 threads: the run is bit-identical
    to a one-thread run (the choice only decides speed)."""
    monkeypatch.setattr(policy, "MIN_PARTICLES_PER_THREAD", 10)
    monkeypatch.setattr(policy, "RECALIBRATE_SECONDS", 0.0)
    monkeypatch.setattr(policy, "CALIBRATION_STEPS", 5)
    monkeypatch.setattr(policy, "available_cpus", lambda: 2)
    monkeypatch.setattr(policy, "machine_busy", lambda: False)
    monkeypatch.delenv(policy.WORKERS_ENV, raising=False)
    mat = Material(friction=0.5, local_damping=0.05)
    auto = Simulation(load_dense200(), mat, dt=2e-8, skin=2e-5, threads=None)
    one = Simulation(load_dense200(), mat, dt=2e-8, skin=2e-5, threads=1)
    for sim in (auto, one):
        sim.L = [[0.0, 300.0], [0.0, 0.0]]
    used = set()
    for _ in range(40):
        auto.run(60)
        used.add(auto.threads_in_use)
        one.run(60)
    assert auto.n_rebuilds > 0
    a, b = _state_arrays(auto), _state_arrays(one)
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k
    assert used <= {1, 2}


def test_a_busy_machine_gets_one_thread_without_a_trial(monkeypatch):
    monkeypatch.setattr(policy, "MIN_PARTICLES_PER_THREAD", 10)
    monkeypatch.setattr(policy, "available_cpus", lambda: 2)
    monkeypatch.setattr(policy, "machine_busy", lambda: True)
    monkeypatch.delenv(policy.WORKERS_ENV, raising=False)
    sim = Simulation(load_dense200(), Material(), dt=2e-8, threads=None)
    sim.run(200)
    assert sim.threads_in_use == 1 and not sim._chooser.rates


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def _trial(chooser, seconds_per_step, clock, steps_left=10_000):
    """Drive one trial with synthetic timings; returns the steps each count was timed for."""
    timed = {}
    while (blk := chooser.block(steps_left)) is not None:
        threads, steps = blk
        timed[threads] = timed.get(threads, 0) + steps
        clock.now += 1e-3
        chooser.record(threads, steps, steps, steps * seconds_per_step[threads])
    return timed


def _idle_two_cpu_chooser(monkeypatch):
    """A chooser for 4,000 particles on an idle 2-CPU machine, with a controlled clock."""
    monkeypatch.setattr(policy, "MIN_PARTICLES_PER_THREAD", 10)
    monkeypatch.setattr(policy, "available_cpus", lambda: 2)
    monkeypatch.setattr(numba.config, "NUMBA_NUM_THREADS", 2)
    monkeypatch.setattr(policy, "machine_busy", lambda: False)
    monkeypatch.delenv(policy.WORKERS_ENV, raising=False)
    clock = _Clock()
    ch = policy.ThreadChooser(4000, clock=clock)
    return ch, clock


def test_thread_trial_picks_the_faster_count_and_drops_a_loser_early(monkeypatch):
    ch, clock = _idle_two_cpu_chooser(monkeypatch)
    # idle machine: two threads 1.7x faster -> both timed in full (after one untimed block
    # each), two chosen
    warm = policy.TRIAL_BLOCK_STEPS
    timed = _trial(ch, {1: 1e-3, 2: 1e-3 / 1.7}, clock)
    assert timed == {1: policy.CALIBRATION_STEPS + warm, 2: policy.CALIBRATION_STEPS + warm}
    assert ch.choice == 2
    assert ch.block(10_000) is None  # no new trial before RECALIBRATE_SECONDS
    # the other core busy: two threads 10x slower -> dropped after its first block
    clock.now += policy.RECALIBRATE_SECONDS
    timed = _trial(ch, {1: 1e-3, 2: 1e-2}, clock)
    assert timed == {1: policy.CALIBRATION_STEPS + warm, 2: policy.TRIAL_BLOCK_STEPS + warm}
    assert ch.choice == 1
    # a block cut short (rebuild) is timed again, not counted
    clock.now += policy.RECALIBRATE_SECONDS
    threads, steps = ch.block(10_000)
    ch.record(threads, steps - 3, steps, 1e-9)
    assert ch.block(10_000) == (1, policy.TRIAL_BLOCK_STEPS) and not ch.rates
    # equal speed: the fewer threads win
    timed = _trial(ch, {1: 1e-3, 2: 1e-3}, clock)
    assert ch.choice == 1
    # a call shorter than a block is not timed; it runs on the candidate under trial
    clock.now += policy.RECALIBRATE_SECONDS
    assert ch.block(policy.TRIAL_BLOCK_STEPS - 1) is None
    assert ch.current == 1 and ch.block(policy.TRIAL_BLOCK_STEPS) == (1, policy.TRIAL_BLOCK_STEPS)


def test_a_trial_of_short_runs_stays_on_its_candidate_and_finds_the_faster_count(monkeypatch):
    """A caller running 25 steps at a time (the cyclic test's liquefaction checks): every
    step of a candidate's trial runs on it, so its blocks find it warm. Synthetic costs:
    two threads twice as fast, but the first 10 steps after a switch of count three times
    slower (threads to wake, caches to fill); one thread is chosen otherwise."""
    ch, clock = _idle_two_cpu_chooser(monkeypatch)
    base = {1: 1e-3, 2: 0.5e-3}
    state = {"last": 1, "cold": 0}

    def step_cost(threads):
        if threads != state["last"]:
            state["last"], state["cold"] = threads, 10
        cold = state["cold"] > 0
        state["cold"] -= 1
        return base[threads] * (3.0 if cold else 1.0)

    used = {1: 0, 2: 0}
    for _ in range(200):  # calls of 25 steps, as Simulation.run makes its blocks
        left = 25
        while left:
            blk = ch.block(left)
            threads, steps = blk if blk is not None else (ch.current, left)
            seconds = sum(step_cost(threads) for _ in range(steps))
            clock.now += seconds
            if blk is not None:
                ch.record(threads, steps, steps, seconds)
            used[threads] += steps
            left -= steps
    assert ch.choice == 2 and ch.rates[2] > 1.5 * ch.rates[1]
    assert used[2] > 0.9 * sum(used.values())


def test_a_trial_that_cannot_be_timed_is_given_up(monkeypatch):
    """Runs always shorter than a block: after RECALIBRATE_SECONDS the trial ends without a
    verdict, and the steps go back to the choice."""
    ch, clock = _idle_two_cpu_chooser(monkeypatch)
    assert ch.block(policy.TRIAL_BLOCK_STEPS - 1) is None and ch.current == 1
    threads, steps = ch.block(100)
    ch.record(threads, steps, steps, 1e-3)  # the untimed first block of candidate 1
    for _ in range(4):
        ch.record(1, steps, steps, 1e-3)
    assert ch.current == 2  # on to the second candidate
    clock.now += policy.RECALIBRATE_SECONDS + 1.0
    assert ch.block(policy.TRIAL_BLOCK_STEPS - 1) is None
    assert ch.current == ch.choice == 1 and 2 not in ch.rates


def test_thread_trial_does_not_time_a_candidates_first_block(monkeypatch):
    """The first parallel call starts the threading layer's pool (slow, once): a trial whose
    two-thread candidate pays that in its first block must still choose two threads when they
    are faster afterwards."""
    ch, clock = _idle_two_cpu_chooser(monkeypatch)
    seen = {1: 0, 2: 0}
    while (blk := ch.block(10_000)) is not None:
        threads, steps = blk
        per_step = 1e-3 if threads == 1 else 1e-3 / 1.7
        if threads == 2 and seen[2] == 0:
            per_step = 1.0  # the pool starts: 1000x slower, once
        seen[threads] += 1
        clock.now += 1e-3
        ch.record(threads, steps, steps, steps * per_step)
    assert ch.choice == 2
    assert ch.rates[2] > ch.rates[1]


def test_own_load_follows_the_threads_this_process_runs():
    """Two threads busy for five minutes count about two in the load, as in the kernel's
    1-minute average; idle a minute, the share decays by e."""
    from voidfabric.parallel import LOAD_TIME_CONSTANT, _OwnLoad

    clock = _Clock()
    cpu = {"s": 0.0}
    own = _OwnLoad(clock=clock, cpu=lambda: cpu["s"])
    for _ in range(60):  # 5 s samples, two threads running
        clock.now += 5.0
        cpu["s"] += 10.0
        own.sample()
    assert abs(own.sample() - 2.0 * (1 - math.exp(-300 / LOAD_TIME_CONSTANT))) < 1e-9
    busy = own.sample()
    clock.now += LOAD_TIME_CONSTANT  # one sample after a minute without CPU use
    assert abs(own.sample() - busy / math.e) < 1e-12


@pytest.mark.parametrize(("load", "own", "busy"), [
    (2.3, 2.0, False),  # this process's own two threads: an idle machine
    (1.6, 0.0, True),  # other programs fill the two CPUs
    (3.6, 2.0, True),  # both: the others alone fill them
    (1.2, 0.0, False),  # one other program: a trial decides
])
def test_busy_machine_counts_only_the_other_programs(monkeypatch, load, own, busy):
    import voidfabric.parallel as P

    monkeypatch.setattr(policy, "available_cpus", lambda: 2)
    monkeypatch.setattr(P, "load_average", lambda: load)
    monkeypatch.setattr(P, "own_load", lambda: own)
    assert policy.machine_busy() is busy
