"""Cyclic loading on the tiny prepared samples, through the whole run (controller + writers):
tau sign, constant area, reversals, liquefaction, records, snapshots, unphysical states."""

from __future__ import annotations

import json

import numpy as np
import pytest

from voidfabric.protocols.cyclic import ShearController, UnphysicalState
from voidfabric.protocols.runner import run_test


@pytest.fixture(scope="module")
def cycled(tiny_cfg, tiny_prepared, tmp_path_factory):
    """The dense tiny sample through max_cycles = 4 cycles."""
    return run_test(tiny_cfg, tmp_path_factory.mktemp("cycled") / "run")


@pytest.fixture(scope="module")
def liquefied(loose_cfg, loose_prepared, tmp_path_factory):
    """The loose tiny sample sheared until initial liquefaction (post_cycles = 0)."""
    return run_test(loose_cfg, tmp_path_factory.mktemp("liq") / "run")


def test_tau_sign(tiny_cfg, tiny_prepared):
    """Loading from rest at gamma_dot > 0: tau and gamma both positive (the method's sign, the
    engine's Measurement.tau; the series' sigma_xy is the Cauchy component, -tau)."""
    sim = tiny_prepared.simulation()
    sim.L = [[0.0, tiny_cfg.shear_rate], [0.0, 0.0]]
    tau0 = sim.measure().tau
    sim.run(400)
    m = sim.measure()
    assert sim.H[0, 1] > 0
    assert m.tau > tau0 + 100.0  # Pa
    assert m.stress_tensor[0, 1] == pytest.approx(-m.tau)


def test_area_constant_during_shear(cycled, liquefied):
    for run in (cycled, liquefied):
        s = run.series
        area = np.abs(s.H_xx * s.H_yy - s.H_xy * s.H_yx).to_numpy()
        assert len(area) > 10
        assert np.max(np.abs(area / area[0] - 1)) < 1e-12
        assert np.allclose(s.sigma_xy, -s.tau, rtol=0, atol=1e-9 * s.p.abs().max())


def test_reversals_at_tau_cyc(cycled, tiny_cfg):
    tau_cyc = tiny_cfg.tau_cyc
    revs = [e for e in cycled.events if e["kind"] == "reversal"]
    assert len(revs) == 2 * tiny_cfg.test.max_cycles
    assert cycled.status["reason"] == "max_cycles"
    for k, ev in enumerate(revs):
        sign = 1 if k % 2 == 0 else -1  # first reversal at +tau_cyc
        assert sign * ev["tau"] >= tau_cyc
        # stated bound: one step's stress increment; generous numeric check (1 % of tau_cyc)
        assert sign * ev["tau"] - tau_cyc < 0.01 * tau_cyc
        assert ev["direction_after"] == -sign
        assert ev["half_cycle"] == k + 1
        row = cycled.series.iloc[ev["record"]]
        assert row["step"] == ev["step"] and row["reason"] == "reversal"
        assert row["direction"] == -sign  # the record opens the new half cycle
    assert cycled.status["max_reversal_overshoot"] < 0.01 * tau_cyc


def test_liquefies_within_a_few_cycles(liquefied, loose_cfg):
    liq = [e for e in liquefied.events if e["kind"] == "initial_liquefaction"]
    assert len(liq) == 1
    assert liq[0]["sigma_yy"] < loose_cfg.test.liquefaction_threshold
    assert liq[0]["cycle"] <= 3
    assert liquefied.status["reason"] == "post_cycles"  # post_cycles = 0: stop at liquefaction
    s = liquefied.series
    before = s[~s.liquefied]
    assert (before.sigma_yy >= loose_cfg.test.liquefaction_threshold).all()
    assert s.iloc[liq[0]["record"]]["reason"] == "liquefaction"
    assert any(r.step == liq[0]["step"] for r in liquefied.snapshots)


def test_records_and_counters(cycled, tiny_cfg):
    s = cycled.series
    assert s.phase.iloc[0] == "consolidated" and s.gamma.iloc[0] == 0.0
    assert (np.diff(s.step) > 0).all()  # one record per step, in order
    assert np.isfinite(s.E_d).all() and np.isfinite(s.A_d).all()
    # segments end with a measurement without rattler removal; every record completes it
    assert np.isfinite(s.Z_no_rattlers).all() and (s.Z_no_rattlers >= 0).all()
    assert set(s.direction) <= {1, -1}
    ends = s[s.reason == "cycle_end"]
    assert len(ends) == tiny_cfg.test.max_cycles
    assert list(ends.half_cycle) == [2 * k for k in range(1, len(ends) + 1)]
    assert (ends.tau >= 0).all() and (ends.tau < 0.05 * tiny_cfg.tau_cyc).all()
    # records per full loading cycle before liquefaction (at least 50)
    per_cycle = s[s.cycle.between(2, tiny_cfg.test.max_cycles)].groupby("cycle").size()
    assert (per_cycle >= 50).all(), per_cycle.to_dict()
    # snapshots: consolidated, every reversal, each cycle end before liquefaction; each points
    # at the record of its step
    reasons = [r.reason for r in cycled.snapshots]
    assert reasons[0] == "consolidated"
    assert reasons.count("reversal") == 2 * tiny_cfg.test.max_cycles
    assert reasons.count("cycle_end") == len(ends)
    for ref in cycled.snapshots:
        assert s.step.iloc[ref.record] == ref.step
    snap = cycled.snapshots[1].load()
    assert snap.contacts is not None and snap.contact_forces is not None
    last = s.iloc[-1]
    assert last.gamma == pytest.approx(last.H_xy / last.H_yy - s.H_xy.iloc[0] / s.H_yy.iloc[0],
                                       abs=1e-15)
    schedule = cycled.config["records"]["schedule"]  # declarative, in config.json
    assert set(schedule) == {"series", "snapshots", "events", "checkpoint"}
    assert json.loads(json.dumps(schedule)) == schedule


def test_energy_blow_up_stops_with_a_clear_error(tiny_cfg, tiny_prepared, monkeypatch):
    """A timestep far above the critical one: the energy balance breaks within a few hundred
    steps and the controller says so (status "failed" in a run). The engine refuses such a dt
    itself; the fault is injected past that guard, as if its critical estimate were wrong."""
    from voidfabric.dem import Simulation

    sim = tiny_prepared.simulation()
    monkeypatch.setattr(Simulation, "_check_fixed_dt", lambda self, value: None)
    sim.dt = 4.0 * sim.critical_timestep()
    ctl = ShearController(tiny_cfg, sim)
    ctl.start()
    with pytest.raises(UnphysicalState, match=r"^step \d+: energy balance broken"):
        for _ in range(100):
            ctl.advance(50)


@pytest.mark.parametrize("change, needle", [
    ({"void_ratio": -0.93}, r"void ratio e = -0.9300 < 0"),
    ({"kinetic_energy": float("nan")}, r"the stress or energy is not finite"),
    ({"energy_residual": 0.2}, r"energy balance broken: .* 20.0% of the energy turnover"),
])
def test_unphysical_states(change, needle):
    from types import SimpleNamespace

    m = dict(sigma_xx=1e5, sigma_yy=1e5, tau=0.0, kinetic_energy=0.1, elastic_energy=0.5,
             energy_residual=1e-4, work_on_cell=0.4, dissipated_friction=0.0,
             dissipated_damping=0.0, void_ratio=0.2)
    # a resumed controller: start() checks the state it resumes from and emits nothing more
    ctl = ShearController.__new__(ShearController)
    ctl.sim = SimpleNamespace(step_count=1234)
    ctl.state = SimpleNamespace(started=True)
    ctl.measurement = SimpleNamespace(**m)
    assert ctl.start() == []  # the unchanged state passes (residual 0.01 % of turnover 1 J)
    ctl.measurement = SimpleNamespace(**dict(m, **change))
    with pytest.raises(UnphysicalState, match="^step 1234: " + needle):
        ctl.start()


def test_failed_description_stops_the_run_failed(tiny_cfg, tiny_prepared, tmp_path,
                                                 monkeypatch, capsys):
    """A tessellation failing inside a record: the run stops, status "failed" with one line
    naming the record's step, the CLI prints that line and exits 2; no NaN row is written."""
    import re

    import voidfabric.fabric as fabric
    from voidfabric.cli import main
    from voidfabric.errors import DataError
    from voidfabric.protocols.writers import RecordError
    from voidfabric.store import load_run

    real = fabric.describe
    calls = {"n": 0}

    def flaky(snap, **kw):
        calls["n"] += 1
        if calls["n"] == 3:
            raise DataError("power tessellation: particle 5 lies outside its own cell")
        return real(snap, **kw)

    monkeypatch.setattr(fabric, "describe", flaky)
    with pytest.raises(RecordError) as info:
        run_test(tiny_cfg, tmp_path / "api")
    msg = str(info.value)
    assert re.fullmatch(r"record at step \d+: the fabric description failed: power "
                        r"tessellation: particle 5 lies outside its own cell", msg)
    status = json.loads((tmp_path / "api" / "status.json").read_text())
    assert status["state"] == "failed" and status["reason"] == msg
    run = load_run(tmp_path / "api")
    assert len(run.series) == 2 and np.isfinite(run.series.E_d).all()
    step = int(msg.split()[3].rstrip(":"))
    assert step > run.series.step.iloc[-1]  # the failing record's step, after the last row

    calls["n"] = 0
    toml = tmp_path / "tiny.toml"
    toml.write_text(tiny_cfg.to_toml())
    capsys.readouterr()
    code = main(["run", "--config", str(toml), "--out", str(tmp_path / "cli"), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err[-1] == f"voidfabric: error: {msg}"  # one line, same step: deterministic
