"""Cyclic loading on the tiny prepared sample: tau sign, constant area, reversals, liquefaction."""

from __future__ import annotations

import numpy as np
import pytest

from voidfabric.protocols import _engine as eng
from voidfabric.protocols.cyclic import ShearLoop


class Sink:
    def __init__(self):
        self.records, self.snapshots, self.events = [], [], []

    def __call__(self, kind, payload):
        {"record": self.records, "snapshot": self.snapshots, "event": self.events}[kind].append(
            payload)


def _shear(cfg, prepared):
    sim = prepared.simulation()
    sink = Sink()
    loop = ShearLoop(cfg, sim, None, sink)
    area0 = abs(np.linalg.det(sim.H))
    areas = []
    while not loop.state.done:
        loop.advance()
        areas.append(abs(np.linalg.det(sim.H)))
    loop.finish()
    return loop, sink, area0, np.array(areas)


@pytest.fixture(scope="module")
def cycled(tiny_cfg, tiny_prepared):
    """The dense tiny sample through max_cycles = 4 cycles."""
    return _shear(tiny_cfg, tiny_prepared)


@pytest.fixture(scope="module")
def liquefied(loose_cfg, loose_prepared):
    """The loose tiny sample sheared until initial liquefaction (post_cycles = 0)."""
    return _shear(loose_cfg, loose_prepared)


def test_tau_sign(tiny_cfg, tiny_prepared):
    """Loading from rest at gamma_dot > 0: tau and gamma both positive (METHOD.md sign)."""
    sim = tiny_prepared.simulation()
    sim.L = [[0.0, tiny_cfg.shear_rate], [0.0, 0.0]]
    tau0 = eng.measure(sim).tau
    sim.run(400)
    m = eng.measure(sim)
    assert sim.H[0, 1] > 0
    assert m.tau > tau0 + 100.0  # Pa
    assert m.sxy == pytest.approx(-m.tau)


def test_area_constant_during_shear(cycled, liquefied):
    for _, _, area0, areas in (cycled, liquefied):
        assert len(areas) > 10
        assert np.max(np.abs(areas / area0 - 1)) < 1e-12



def test_reversals_at_tau_cyc(cycled, tiny_cfg):
    loop, sink, _, _ = cycled
    tau_cyc = tiny_cfg.tau_cyc
    revs = [e for e in sink.events if e["kind"] == "reversal"]
    assert len(revs) == 2 * tiny_cfg.test.max_cycles
    assert loop.state.stop_reason == "max_cycles"
    for k, ev in enumerate(revs):
        sign = 1 if k % 2 == 0 else -1  # first reversal at +tau_cyc
        assert sign * ev["tau"] >= tau_cyc
        # stated bound: one step's stress increment; generous numeric check (1 % of tau_cyc)
        assert sign * ev["tau"] - tau_cyc < 0.01 * tau_cyc
        assert ev["direction_after"] == -sign
        assert ev["half_cycle"] == k + 1
    assert loop.state.max_abs_overshoot < 0.01 * tau_cyc


def test_liquefies_within_a_few_cycles(liquefied, loose_cfg):
    loop, sink, _, _ = liquefied
    liq = [e for e in sink.events if e["kind"] == "initial_liquefaction"]
    assert len(liq) == 1
    assert liq[0]["sigma_yy"] < loose_cfg.test.liquefaction_threshold
    assert liq[0]["cycle"] <= 3
    assert loop.state.stop_reason == "post_cycles"  # post_cycles = 0: stop at liquefaction
    # no earlier record below the threshold
    before = [r for r in sink.records if not r["liquefied"]]
    assert all(r["sigma_yy"] >= loose_cfg.test.liquefaction_threshold for r in before)
    reasons = [s["reason"] for s in sink.snapshots]
    assert "liquefaction" in reasons


def test_records_and_counters(cycled, tiny_cfg):
    loop, sink, _, _ = cycled
    rec = sink.records
    assert rec[0]["phase"] == "consolidated" and rec[0]["gamma"] == 0.0
    steps = [r["step"] for r in rec]
    assert steps == sorted(steps)
    for r in rec:
        assert np.isfinite(r["E_d"]) and np.isfinite(r["A_d"])
        assert r["direction"] in (1, -1)
    # at least one record per cycle before liquefaction (cycle ends are records)
    cycles = {r["cycle"] for r in rec}
    assert cycles == set(range(1, max(cycles) + 1))
    ends = [r for r in rec if r["reason"] == "cycle_end"]
    assert all(abs(r["tau"]) < 0.05 * tiny_cfg.tau_cyc or r["tau"] >= 0 for r in ends)
    assert len(ends) == tiny_cfg.test.max_cycles
    assert [r["half_cycle"] for r in ends] == [2 * k for k in range(1, len(ends) + 1)]
    # snapshots: consolidated, every reversal, each cycle end before liquefaction, final
    reasons = [s["reason"] for s in sink.snapshots]
    assert reasons[0] == "consolidated"
    assert reasons.count("reversal") == sum(e["kind"] == "reversal" for e in sink.events)
    assert reasons.count("cycle_end") == len(ends)
    assert reasons[-1] in ("final", "cycle_end")
    snap = sink.snapshots[1]["snapshot"]
    assert snap.contacts is not None and snap.contact_forces is not None
    # gamma is H_xy / H_yy since shearing began
    last = rec[-1]
    assert last["gamma"] == pytest.approx(last["H_xy"] / last["H_yy"] - rec[0]["H_xy"]
                                          / rec[0]["H_yy"], abs=1e-15)
