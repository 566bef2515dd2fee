"""Writers attached to a run, each acting when its trigger fires (HOOMD-blue's writers in spirit).

The run loop (:func:`voidfabric.protocols.runner.run_test`) ends each engine segment at the
smallest horizon of the writers' triggers or at an event of the controller, builds a
:class:`Frame` of that state, and calls, in order, every writer whose trigger is true:

* :class:`SeriesWriter`: one row of the series (``series.h5``) per frame, with the columns of
  :data:`SERIES_SCHEMA` (name, HDF5 type, unit, meaning). Sources: the engine's
  ``Measurement`` (stresses, Z, energies, void ratio, inertial number), the controller's state
  (strain, counters, direction), the cell, and the fabric compute
  :func:`voidfabric.fabric.describe` (E_d, A_d, Theta_d). A description that fails raises
  :class:`RecordError` naming the record's step (the run stops "failed"): never a NaN.
* :class:`SnapshotWriter`: the full particle state with contacts and forces.
* :class:`EventWriter`: the controller's reversal and initial-liquefaction events
  (``events.json``), each pointing at its record.
* :class:`CheckpointWriter`: a checkpoint of the engine, the controller and every writer's
  trigger state, all plain data.

Snapshots and events refer to the series row of their step: writing one makes the series writer
write that row first (:meth:`Frame.record_index`), whatever its own trigger says. A frame computes
the engine measurement, the snapshot and the description at most once, when a writer asks.

The default record schedule (:func:`default_schedule`) is declarative data (triggers'
``to_data()``), written into the run's resolved configuration under ``records.schedule``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .cyclic import RunFailed, ShearController
from .triggers import (
    And,
    Liquefied,
    Not,
    OnEvent,
    Or,
    PerHalfCycle,
    Tick,
    Trigger,
    WallClock,
    trigger_from_data,
)

__all__ = ["Column", "SERIES_SCHEMA", "SERIES_COLUMNS", "RecordError", "Frame", "Writer",
           "SeriesWriter", "SnapshotWriter", "EventWriter", "CheckpointWriter",
           "default_schedule", "resolve_schedule", "schedule_triggers", "POST_MARGIN"]


@dataclass(frozen=True)
class Column:
    """One series column: name, HDF5/numpy type, unit ("-" dimensionless, "" a label), meaning."""

    name: str
    dtype: str
    unit: str
    doc: str


#: the series' columns (SI units)
SERIES_SCHEMA: tuple[Column, ...] = (
    Column("t", "f8", "s", "time since the start of shearing"),
    Column("step", "i8", "", "engine step count"),
    Column("phase", "S12", "", "phase label: 'consolidated', 'shear'"),
    Column("gamma", "f8", "-", "shear strain H_xy/H_yy change since shearing began"),
    Column("gamma_dot", "f8", "1/s", "imposed shear rate L_xy"),
    Column("tau", "f8", "Pa", "shear stress, positive when resisting positive gamma_dot "
                              "(the engine's Measurement.tau)"),
    Column("sigma_xx", "f8", "Pa", "horizontal effective stress, compression positive"),
    Column("sigma_yy", "f8", "Pa", "vertical effective stress sigma'_v, compression positive"),
    Column("sigma_xy", "f8", "Pa", "Cauchy contact stress xy, compression positive (= -tau)"),
    Column("p", "f8", "Pa", "mean stress (sigma_xx + sigma_yy)/2"),
    Column("Z", "f8", "-", "coordination number 2 N_c / N_p"),
    Column("Z_no_rattlers", "f8", "-", "coordination number without rattlers"),
    Column("n_contacts", "i8", "", "number of contacts"),
    Column("E_d", "f8", "-", "mean particle-void shape factor"),
    Column("A_d", "f8", "-", "signed void-orientation anisotropy"),
    Column("Theta_d", "f8", "rad", "principal void orientation, [0, pi)"),
    Column("void_ratio", "f8", "-", "2D void ratio"),
    Column("inertial_number", "f8", "-", "gamma_dot d50 sqrt(rho/p) at the current p"),
    Column("unbalanced_force", "f8", "-", "unbalanced-force ratio"),
    Column("kinetic_energy", "f8", "J", "kinetic energy of the fluctuations"),
    Column("elastic_energy", "f8", "J", "elastic energy in the contacts"),
    Column("dt", "f8", "s", "timestep"),
    Column("H_xx", "f8", "m", "cell matrix"),
    Column("H_xy", "f8", "m", "cell matrix"),
    Column("H_yx", "f8", "m", "cell matrix"),
    Column("H_yy", "f8", "m", "cell matrix"),
    Column("cycle", "i8", "", "1-based index of the current loading cycle"),
    Column("post_cycle", "i8", "", "cycle - cycle of initial liquefaction; -1 before"),
    Column("half_cycle", "i8", "", "number of reversals so far"),
    Column("direction", "i8", "", "sign of gamma_dot (+1 / -1)"),
    Column("liquefied", "i1", "", "1 from initial liquefaction on"),
    Column("reason", "S16", "", "why this record: 'consolidated', 'spacing', 'reversal', "
                                "'cycle_end', 'liquefaction', 'final'"),
)

#: the schema as the run store takes it: (name, type, "meaning (unit)")
SERIES_COLUMNS: list[tuple[str, str, str]] = [
    (c.name, c.dtype, f"{c.doc} ({c.unit})" if c.unit else c.doc) for c in SERIES_SCHEMA]

#: after liquefaction the spacing targets this many more records than asked per half cycle,
#: so a half cycle shorter than the previous one still gets the number asked
POST_MARGIN = 1.2

#: record reason of a frame by its events, highest priority first
_REASONS = (("initial_liquefaction", "liquefaction"), ("reversal", "reversal"),
            ("cycle_end", "cycle_end"), ("stop", "final"), ("start", "consolidated"))


class RecordError(RunFailed):
    """A record could not be computed (the fabric description failed); names the step."""


class Frame:
    """The run's state at one segment end, computed lazily and at most once per quantity."""

    def __init__(self, tick: Tick, controller: ShearController, events: Sequence[dict[str, Any]],
                 describe: Callable[..., Any]) -> None:
        self.tick = tick
        self.controller = controller
        self.events = list(events)
        self._describe = describe
        self._snapshot: Any = None
        self._description: Any = None
        self.record: int | None = None  # index of this frame's series row, once written
        self.row: dict[str, Any] | None = None
        self.ensure_record: Callable[[Frame], int] | None = None

    @property
    def sim(self) -> Any:
        return self.controller.sim

    @property
    def step(self) -> int:
        return self.tick.step

    @property
    def measurement(self) -> Any:
        """The engine Measurement (the controller took it at the end of the segment)."""
        return self.controller.measurement

    @property
    def snapshot(self) -> Any:
        """The full particle state (contacts, forces)."""
        if self._snapshot is None:
            self._snapshot = self.sim.to_snapshot()
        return self._snapshot

    @property
    def geometry(self) -> Any:
        """The positions, radii and cell (the full snapshot when it was built already)."""
        if self._snapshot is not None:
            return self._snapshot
        return self.sim.to_snapshot(contacts=False)

    @property
    def description(self) -> Any:
        """The fabric description of the state; RecordError naming the step if it fails.
        It uses as many threads as the engine does at the moment (the same bits for any)."""
        if self._description is None:
            try:
                self._description = self._describe(self.geometry,
                                                   threads=self.sim.threads_in_use)
            except Exception as exc:  # noqa: BLE001 - any failure stops the run, with its step
                msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise RecordError(f"record at step {self.step}: the fabric description "
                                  f"failed: {msg}") from exc
        return self._description

    @property
    def reason(self) -> str:
        kinds = {e["kind"] for e in self.events}
        for kind, label in _REASONS:
            if kind in kinds:
                return label
        return "spacing"

    def record_index(self) -> int:
        """The index of this frame's series row, writing it first if needed."""
        if self.record is None:
            if self.ensure_record is None:
                raise RuntimeError("Frame.record_index: no series writer attached")
            self.ensure_record(self)
        assert self.record is not None
        return self.record


class Writer:
    """Base class: a trigger and an action. ``state`` / ``load_state`` are plain data."""

    name = "writer"

    def __init__(self, trigger: Trigger) -> None:
        self.trigger = trigger

    def write(self, frame: Frame) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def state(self) -> dict[str, Any]:
        return {"trigger": self.trigger.state()}

    def load_state(self, state: dict[str, Any]) -> None:
        self.trigger.load_state(state.get("trigger", {}))

    def flush(self) -> None:
        """Write out anything buffered."""

    def close(self) -> None:
        self.flush()


def _finite(x: float, name: str, step: int) -> float:
    x = float(x)
    if not math.isfinite(x):
        raise RecordError(f"record at step {step}: {name} = {x!r} from the fabric "
                          "description is not finite")
    return x


class SeriesWriter(Writer):
    """One series row per frame it writes; rows are buffered (``buffer`` rows) and appended to
    the store with ``append(structured_array)``."""

    name = "series"

    def __init__(self, trigger: Trigger, append: Callable[[np.ndarray], None], *,
                 n_records: int = 0, buffer: int = 64) -> None:
        super().__init__(trigger)
        self.append = append
        self.n_records = n_records  # rows written (buffered included)
        self.buffer: list[dict[str, Any]] = []
        self.buffer_size = buffer
        self.dtype = np.dtype([(c.name, c.dtype) for c in SERIES_SCHEMA])

    def row(self, frame: Frame) -> dict[str, Any]:
        """The row of ``frame`` (every column of SERIES_SCHEMA)."""
        ctl, sim, m = frame.controller, frame.sim, frame.measurement
        st = ctl.state
        step = frame.step
        d = frame.description
        H = np.asarray(sim.H, dtype=float)
        start = any(e["kind"] == "start" for e in frame.events)
        return {
            "t": float(sim.time) - st.t0, "step": step,
            "phase": "consolidated" if start else "shear",
            "gamma": st.gamma, "gamma_dot": st.direction * ctl.rate, "tau": m.tau,
            "sigma_xx": m.sigma_xx, "sigma_yy": m.sigma_yy,
            "sigma_xy": float(m.stress_tensor[0, 1]), "p": m.pressure,
            "Z": m.Z, "Z_no_rattlers": m.Z_no_rattlers, "n_contacts": m.n_contacts,
            "E_d": _finite(d.E_d, "E_d", step), "A_d": _finite(d.A_d, "A_d", step),
            "Theta_d": float(d.Theta_d),  # NaN by convention when no orientation is defined
            "void_ratio": m.void_ratio, "inertial_number": m.inertial_number,
            "unbalanced_force": m.unbalanced_force, "kinetic_energy": m.kinetic_energy,
            "elastic_energy": m.elastic_energy, "dt": float(sim.dt),
            "H_xx": H[0, 0], "H_xy": H[0, 1], "H_yx": H[1, 0], "H_yy": H[1, 1],
            "cycle": st.cycle, "post_cycle": st.post_cycle, "half_cycle": st.half_cycle,
            "direction": st.direction, "liquefied": int(st.liquefied), "reason": frame.reason,
        }

    def write(self, frame: Frame) -> None:
        if frame.record is not None:
            return
        row = self.row(frame)
        frame.row = row
        frame.record = self.n_records
        self.buffer.append(row)
        self.n_records += 1
        if len(self.buffer) >= self.buffer_size:
            self.flush()

    def to_array(self, rows: Sequence[dict[str, Any]]) -> np.ndarray:
        arr = np.zeros(len(rows), dtype=self.dtype)
        for c in SERIES_SCHEMA:
            if c.dtype.startswith("S"):
                arr[c.name] = [str(r[c.name]).encode("ascii") for r in rows]
            else:
                arr[c.name] = [r[c.name] for r in rows]
        return arr

    def flush(self) -> None:
        if self.buffer:
            arr = self.to_array(self.buffer)
            self.buffer = []
            self.append(arr)


class SnapshotWriter(Writer):
    """Saves the frame's snapshot with ``add(snapshot, step=, t=, gamma=, reason=, record=)``."""

    name = "snapshots"

    def __init__(self, trigger: Trigger, add: Callable[..., Any], series: SeriesWriter) -> None:
        super().__init__(trigger)
        self.add = add
        self.series = series

    def write(self, frame: Frame) -> None:
        record = frame.record_index()
        self.series.flush()  # the snapshot's record is on disk before the snapshot
        row = frame.row
        assert row is not None
        self.add(frame.snapshot, step=frame.step, t=row["t"], gamma=row["gamma"],
                 reason=frame.reason, record=record)


class EventWriter(Writer):
    """Logs the frame's events of ``kinds`` with ``add(event_dict)``, each with its record."""

    name = "events"

    def __init__(self, trigger: Trigger, add: Callable[[dict[str, Any]], None],
                 series: SeriesWriter, kinds: Sequence[str] = ("reversal",
                                                               "initial_liquefaction")) -> None:
        super().__init__(trigger)
        self.add = add
        self.series = series
        self.kinds = tuple(kinds)

    def write(self, frame: Frame) -> None:
        chosen = [e for e in frame.events if e["kind"] in self.kinds]
        if not chosen:
            return
        record = frame.record_index()
        self.series.flush()
        row = frame.row
        assert row is not None
        for e in chosen:
            ev = {"kind": e["kind"], "step": row["step"], "t": row["t"], "gamma": row["gamma"],
                  "tau": row["tau"], "sigma_yy": row["sigma_yy"], "cycle": row["cycle"],
                  "post_cycle": row["post_cycle"], "half_cycle": row["half_cycle"],
                  "record": record}
            if e["kind"] == "reversal":
                ev["direction_after"] = int(e["direction_after"])
            self.add(ev)


class CheckpointWriter(Writer):
    """Writes ``save(payload())`` after flushing the series (the payload is plain data)."""

    name = "checkpoint"

    def __init__(self, trigger: Trigger, save: Callable[[dict[str, Any]], None],
                 payload: Callable[[], dict[str, Any]], series: SeriesWriter) -> None:
        super().__init__(trigger)
        self.save = save
        self.payload = payload
        self.series = series

    def write(self, frame: Frame | None = None) -> None:
        self.series.flush()
        self.save(self.payload())

    def state(self) -> dict[str, Any]:
        return {}  # the wall clock restarts on resume


# --------------------------------------------------------------------------------------------
# the record schedule
# --------------------------------------------------------------------------------------------
def default_schedule(records: Any, checkpoint_every: float) -> dict[str, dict[str, Any]]:
    """The record schedule of a run as data: writer name -> trigger ``to_data()``.

    ``records``: the configuration's records section (``per_half_cycle_pre``,
    ``per_half_cycle_post``, ``snapshot_every_post``). Series: every event, and
    ``per_half_cycle_pre`` rows per half cycle before liquefaction, ``POST_MARGIN`` x
    ``per_half_cycle_post`` after it (both evenly spaced in strain, from the previous half
    cycle's length). Snapshots: the consolidated state, every reversal, each cycle end before
    liquefaction, the initial liquefaction, the final state, and after liquefaction about
    (post rows per half cycle) / ``snapshot_every_post`` per half cycle. Checkpoints: the
    consolidated state and every ``checkpoint_every`` wall-clock seconds.
    """
    n_pre = int(records.per_half_cycle_pre)
    n_post = math.ceil(POST_MARGIN * int(records.per_half_cycle_post))
    n_snap = max(1, math.ceil(n_post / int(records.snapshot_every_post)))
    liq = Liquefied()
    series = Or([
        OnEvent("start", "reversal", "cycle_end", "initial_liquefaction", "stop"),
        And([PerHalfCycle(n_pre), Not(liq)]),
        And([PerHalfCycle(n_post), liq]),
    ])
    snapshots = Or([
        OnEvent("start", "reversal", "initial_liquefaction", "stop"),
        And([OnEvent("cycle_end"), Not(liq)]),
        And([PerHalfCycle(n_snap), liq]),
    ])
    return {
        "series": series.to_data(),
        "snapshots": snapshots.to_data(),
        "events": OnEvent("reversal", "initial_liquefaction").to_data(),
        "checkpoint": Or([OnEvent("start"), WallClock(checkpoint_every)]).to_data(),
    }


def resolve_schedule(records: Any, checkpoint_every: float) -> dict[str, dict[str, Any]]:
    """The run's full schedule: :func:`default_schedule`, with the writers that
    ``records.schedule`` (a table writer -> trigger data, optional) names replaced; checked."""
    schedule = default_schedule(records, checkpoint_every)
    schedule.update(records.schedule or {})
    # checked (ConfigError naming records.schedule.<writer>) and written in full form
    return {name: t.to_data() for name, t in schedule_triggers(schedule).items()}


def schedule_triggers(schedule: dict[str, Any]) -> dict[str, Trigger]:
    """Triggers of a schedule (:func:`default_schedule`'s form); ConfigError on a bad entry."""
    from ..errors import ConfigError

    names = ("series", "snapshots", "events", "checkpoint")
    unknown = sorted(set(schedule) - set(names))
    if unknown:
        raise ConfigError(f"records.schedule: unknown writer(s) {unknown} (known: "
                          f"{list(names)})")
    missing = [n for n in names if n not in schedule]
    if missing:
        raise ConfigError(f"records.schedule: missing writer(s) {missing}")
    return {n: trigger_from_data(schedule[n], f"records.schedule.{n}") for n in names}
