"""Writers on triggers, driven by the run loop with a scripted controller (no engine, no
tessellation): exactly which records, snapshots, events and checkpoints are written."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from voidfabric.config import RunConfig
from voidfabric.errors import DataError
from voidfabric.protocols import runner
from voidfabric.protocols.cyclic import ShearController, ShearState
from voidfabric.protocols.triggers import EverySteps, OnEvent, Or
from voidfabric.protocols.writers import (
    SERIES_SCHEMA,
    RecordError,
    default_schedule,
)

RATE = 1.0  # 1/s
DT = 1e-6  # s: strain per step = 1e-6


class FakeSim:
    def __init__(self):
        self.step_count = 0
        self.dt = DT
        self.L = np.zeros((2, 2))

    @property
    def time(self):
        return self.step_count * DT

    @property
    def H(self):
        return np.array([[1.0, 0.0], [0.0, 1.0]])

    threads_in_use = 1

    def to_snapshot(self, contacts=True):
        return SimpleNamespace(step=self.step_count, contacts=contacts)

    def get_state(self):
        return {"step": self.step_count, "x": np.arange(3.0)}


def _measurement(step):
    return SimpleNamespace(tau=float(step), sigma_xx=1e5, sigma_yy=9e4, pressure=9.5e4,
                           stress_tensor=np.array([[1e5, -float(step)], [-float(step), 9e4]]),
                           Z=4.0, Z_no_rattlers=4.1, n_contacts=10, void_ratio=0.2,
                           inertial_number=1e-4, unbalanced_force=1e-3, kinetic_energy=1e-9,
                           elastic_energy=1e-6, energy_residual=0.0, work_on_cell=1e-6,
                           dissipated_friction=0.0, dissipated_damping=0.0)


class ScriptedShear(ShearController):
    """A controller whose events come from a script ``{step: [kinds]}`` (reversals at the
    listed steps, liquefaction, stop); strain travelled = step x 1e-6."""

    def __init__(self, cfg, script, chunk=5000):
        self.cfg, self.sim, self.rate, self.tau_cyc = cfg, FakeSim(), RATE, 1.0
        self.state = ShearState()
        self.half_path = 0.0
        self.script = script
        self.chunk = chunk
        self.measurement = _measurement(0)
        self.calls = []

    def advance(self, max_steps=None):
        st, step = self.state, self.sim.step_count
        nxt = min([step + self.chunk] + [s for s in self.script if s > step][:1])
        if max_steps is not None:
            nxt = min(nxt, step + max_steps)
        self.calls.append(nxt - step)
        self.sim.step_count = nxt
        st.strain_path = st.gamma = nxt * 1e-6
        self.measurement = _measurement(nxt)
        events, self.half_path = [], 0.0
        for kind in self.script.get(nxt, []):
            if kind == "reversal":
                self.half_path = st.strain_path - st.half_start_path
                st.half_start_path = st.strain_path
                st.half_cycle += 1
                st.direction = -st.direction
                events.append({"kind": "reversal", "direction_after": st.direction})
            elif kind == "cycle_end":
                st.cycle += 1
                events.append({"kind": "cycle_end"})
            elif kind == "initial_liquefaction":
                st.liquefied, st.cycle_liq = True, st.cycle
                events.append({"kind": kind})
            elif kind == "stop":
                st.done, st.stop_reason = True, "max_cycles"
                events.append({"kind": "stop", "reason": "max_cycles"})
        return events


class FakeStore:
    def __init__(self):
        self.n_records = 0
        self.rows = []
        self.snapshots = []
        self.events = []
        self.checkpoints = []
        self.log = []  # order of operations

    def append_records(self, arr):
        self.rows.extend(arr.tolist())
        self.n_records += len(arr)
        self.log.append(("rows", len(self.rows)))

    def add_snapshot(self, snap, **kw):
        assert kw["record"] < len(self.rows), "snapshot written before its record"
        self.snapshots.append(kw)
        self.log.append(("snapshot", kw["record"]))

    def add_event(self, ev):
        assert ev["record"] < len(self.rows), "event written before its record"
        self.events.append(ev)

    def write_checkpoint(self, payload):
        self.checkpoints.append(json.loads(json.dumps(payload, default=_plain)))

    def set_status(self, state, reason, **extra):
        self.status = (state, reason)

    @property
    def path(self):
        return "fake"


def _plain(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not plain data: {type(obj).__name__}")


def _fabric(snap, threads=1):
    return SimpleNamespace(E_d=0.3 + 1e-6 * snap.step, A_d=0.01, Theta_d=1.0)


@pytest.fixture()
def cfg():
    return RunConfig.from_preset(quick=True)


def _session(cfg, script, schedule, monkeypatch, fabric=_fabric):
    monkeypatch.setattr("voidfabric.fabric.describe", fabric)
    store = FakeStore()
    sess = runner._Session(store, cfg, schedule, None)
    sess.controller = ScriptedShear(cfg, script)
    sess.controller.state.started = False
    return sess, store


def _col(store, name):
    k = [c.name for c in SERIES_SCHEMA].index(name)
    return [r[k] for r in store.rows]


def test_exact_records_snapshots_events(cfg, monkeypatch):
    script = {2500: ["reversal"], 5200: ["reversal"], 6000: ["cycle_end", "stop"]}
    schedule = {
        "series": Or([OnEvent("start", "reversal", "cycle_end", "stop"),
                      EverySteps(1000)]).to_data(),
        "snapshots": OnEvent("start", "reversal").to_data(),
        "events": OnEvent("reversal").to_data(),
        "checkpoint": OnEvent("start").to_data(),
    }
    sess, store = _session(cfg, script, schedule, monkeypatch)
    sess.loop(lambda: None)
    steps = _col(store, "step")
    assert steps == [0, 1000, 2000, 2500, 3000, 4000, 5000, 5200, 6000]
    reasons = [r.decode() for r in _col(store, "reason")]
    assert reasons == ["consolidated", "spacing", "spacing", "reversal", "spacing", "spacing",
                       "spacing", "reversal", "cycle_end"]
    assert [s["record"] for s in store.snapshots] == [0, 3, 7]
    assert [steps[s["record"]] for s in store.snapshots] == [s["step"] for s in store.snapshots]
    assert [(e["step"], e["record"], e["direction_after"]) for e in store.events] == \
        [(2500, 3, -1), (5200, 7, 1)]
    assert len(store.checkpoints) == 1 and store.checkpoints[0]["engine"]["step"] == 0
    # the engine ran exactly to the trigger and event steps (no step beyond 1000-multiples)
    assert sum(sess.controller.calls) == 6000
    e_d = _col(store, "E_d")
    assert e_d == [pytest.approx(0.3 + 1e-6 * s) for s in steps]  # describe of that frame


def test_checkpoint_payload_is_plain_data_with_trigger_states(cfg, monkeypatch):
    script = {1000: ["reversal"], 3000: ["reversal"], 5000: ["stop"]}
    schedule = default_schedule(cfg.records, 1e9)
    schedule["checkpoint"] = OnEvent("start", "reversal").to_data()
    sess, store = _session(cfg, script, schedule, monkeypatch)
    sess.loop(lambda: None)
    last = store.checkpoints[-1]
    assert set(last) == {"engine", "shear", "writers", "wall_elapsed", "preparation"}
    assert last["shear"]["half_cycle"] == 2
    marks = last["writers"]["series"]["trigger"]
    assert marks and json.dumps(marks)  # the series trigger's strain marks travel along


def test_default_schedule_records_per_cycle(cfg, monkeypatch):
    """>= 50 records per loading cycle before liquefaction with steady half cycles, and
    >= per_half_cycle_post per half cycle after it as they grow."""
    half = 4000  # steps per half cycle before liquefaction; the first quarter is half / 2
    revs = [half // 2 + k * half for k in range(6)]
    script = {s: ["reversal"] for s in revs}
    for k in range(1, 6, 2):
        script[revs[k] + half // 4] = ["cycle_end"]
    liq = revs[5] + 1000
    script[liq] = ["initial_liquefaction"]
    post = [revs[5] + half]
    for k in range(1, 5):  # growing post-liquefaction half cycles
        post.append(post[-1] + half + 1500 * k)
    for s in post:
        script[s] = ["reversal"]
    script[post[-1] + 10] = ["stop"]
    sess, store = _session(cfg, script, default_schedule(cfg.records, 1e9), monkeypatch)
    sess.loop(lambda: None)
    steps = np.array(_col(store, "step"))
    cycles = np.array(_col(store, "cycle"))
    for c in (2, 3):  # full cycles before liquefaction
        assert np.sum(cycles == c) >= 50, c
    n_post = cfg.records.per_half_cycle_post
    for a, b in zip(post[:-1], post[1:], strict=False):
        assert np.sum((steps > a) & (steps < b)) >= n_post
    snaps = [s["step"] for s in store.snapshots]
    assert set(revs + post) <= set(snaps) and liq in snaps and 0 in snaps


def test_failed_description_is_an_error_naming_the_step(cfg, monkeypatch):
    def fabric(snap, threads=1):
        if snap.step >= 2000:
            raise DataError("tessellation: particle 7 lies outside its power cell")
        return _fabric(snap)

    script = {5000: ["stop"]}
    schedule = {"series": Or([OnEvent("start"), EverySteps(1000)]).to_data(),
                "snapshots": OnEvent("start").to_data(), "events": OnEvent("reversal").to_data(),
                "checkpoint": OnEvent("start").to_data()}
    sess, store = _session(cfg, script, schedule, monkeypatch, fabric)
    with pytest.raises(RecordError, match=r"^record at step 2000: the fabric description "
                                          r"failed: tessellation: particle 7"):
        sess.loop(lambda: None)
    sess.series.flush()
    assert _col(store, "step") == [0, 1000]  # the rows before it, no NaN row


def test_nan_descriptor_is_an_error(cfg, monkeypatch):
    def fabric(snap, threads=1):
        return SimpleNamespace(E_d=math.nan if snap.step == 1000 else 0.3, A_d=0.0,
                               Theta_d=math.nan)

    schedule = {"series": Or([OnEvent("start"), EverySteps(1000)]).to_data(),
                "snapshots": OnEvent("start").to_data(), "events": OnEvent("reversal").to_data(),
                "checkpoint": OnEvent("start").to_data()}
    sess, store = _session(cfg, {3000: ["stop"]}, schedule, monkeypatch, fabric)
    with pytest.raises(RecordError, match="record at step 1000: E_d"):
        sess.loop(lambda: None)


def test_interrupt_checkpoints_and_raises(cfg, monkeypatch):
    import signal

    schedule = default_schedule(cfg.records, 1e9)
    sess, store = _session(cfg, {10_000: ["stop"]}, schedule, monkeypatch)
    calls = iter([None, None, signal.SIGTERM])
    with pytest.raises(runner.RunInterrupted) as info:
        sess.loop(lambda: next(calls))
    assert info.value.exit_code == 143 and info.value.checkpoint
    assert store.status == ("interrupted", "SIGTERM")
    assert len(store.checkpoints) == 2  # the start, and the one at the interrupt
    assert store.checkpoints[-1]["engine"]["step"] == sess.controller.sim.step_count
    assert len(store.rows) == sess.series.n_records  # everything flushed


def test_schedule_from_the_configuration(tmp_path):
    """records.schedule in a TOML file replaces the named writers' triggers; the full schedule
    survives config.json (resolved -> JSON -> from_resolved); a bad entry is a ConfigError."""
    from voidfabric.errors import ConfigError
    from voidfabric.protocols.writers import resolve_schedule

    toml = tmp_path / "c.toml"
    toml.write_text('[records.schedule.series]\nkind = "or"\n'
                    'of = [{kind = "on_event", events = ["start", "stop"]}, '
                    '{kind = "every_steps", period = 500}]\n')
    cfg = RunConfig.from_toml(toml)
    sched = resolve_schedule(cfg.records, cfg.checkpoint_every)
    assert sched["series"] == {"kind": "or", "of": [
        {"kind": "on_event", "events": ["start", "stop"]},
        {"kind": "every_steps", "period": 500, "phase": 0}]}
    default = default_schedule(cfg.records, cfg.checkpoint_every)
    assert sched["snapshots"] == default["snapshots"] and sched["events"] == default["events"]
    resolved = cfg.resolved()
    resolved["records"]["schedule"] = sched
    again = RunConfig.from_resolved(json.loads(json.dumps(resolved)))
    assert resolve_schedule(again.records, again.checkpoint_every) == sched
    toml.write_text('[records.schedule.snapshots]\nkind = "sometimes"\n')
    with pytest.raises(ConfigError, match="records.schedule.snapshots"):
        resolve_schedule(RunConfig.from_toml(toml).records, 300.0)


def test_records_describe_the_geometry_with_the_engines_threads(cfg, monkeypatch):
    """A record's description gets the positions-only snapshot (no contacts: cheaper) and the
    thread count the engine runs with at that moment."""
    seen = []

    def fabric(snap, threads=1):
        seen.append((snap.contacts, threads))
        return _fabric(snap)

    schedule = {"series": Or([OnEvent("start"), EverySteps(1000)]).to_data(),
                "snapshots": OnEvent("start").to_data(), "events": OnEvent("reversal").to_data(),
                "checkpoint": OnEvent("start").to_data()}
    sess, store = _session(cfg, {3000: ["stop"]}, schedule, monkeypatch, fabric)
    sess.controller.sim.threads_in_use = 2
    sess.loop(lambda: None)
    assert len(seen) == len(_col(store, "step")) >= 3
    assert set(seen) == {(False, 2)}
