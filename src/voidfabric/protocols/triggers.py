"""Triggers: when a writer attached to a run acts.

A trigger is a boolean function of a :class:`Tick`, the state of the run at the end of a
segment (engine step, strain travelled, the events the controller emitted at that step, ...),
in the spirit of HOOMD-blue's ``hoomd.trigger``. Two differences follow from the engine running
compiled segments of many steps rather than one step at a time:

* the run loop evaluates triggers only at segment ends, so every trigger also states a
  *horizon*, ``horizon(tick)``: the number of steps after ``tick.step`` before which it cannot
  become true on its own. The loop ends the next segment no later than the smallest horizon of
  all writers' triggers (and at every event the controller detects). ``None`` means "no bound of
  my own": event and state triggers are true or false at segment ends chosen by others.
* some triggers keep state (the next strain mark of :class:`EveryStrain`); it is plain data
  (:meth:`Trigger.state` / :meth:`Trigger.load_state`) and travels in the run's checkpoints, so
  a resumed run fires at exactly the same steps.

A trigger is evaluated at most once per tick (the value is cached on ``Tick.serial``), so one
trigger object may serve several writers. Composites (:class:`And`, :class:`Or`, :class:`Not`)
evaluate all their children (no short-circuit), so stateful children see every tick.

Triggers are declarative data: :meth:`Trigger.to_data` gives a JSON-able dict
(``{"kind": "or", "of": [...]}``) and :func:`trigger_from_data` rebuilds it; the run writes its
record schedule in that form into its resolved configuration.

Strain: ``Tick.strain_path`` is the shear strain travelled since shearing began,
sum |d gamma| (-). At a constant rate it is ``gamma_dot`` x time, so a spacing in strain is a
spacing in steps at a fixed dt.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, ClassVar

from ..errors import ConfigError

__all__ = [
    "Tick", "Trigger", "EverySteps", "EveryStrain", "PerHalfCycle", "OnEvent", "Liquefied",
    "WallClock", "And", "Or", "Not", "trigger_from_data", "EVENT_KINDS",
]

#: the event kinds the shear controller emits (see :mod:`.cyclic`)
EVENT_KINDS = ("start", "reversal", "cycle_end", "initial_liquefaction", "stop")


@dataclass(frozen=True)
class Tick:
    """The run's state at the end of a segment, as triggers see it.

    serial : increases by one per tick (triggers cache their value on it).
    step : engine step count. strain_path : shear strain travelled since shearing began (-).
    strain_per_step : |gamma_dot| dt, strain per engine step now (-).
    events : kinds of the events emitted at this step, in order.
    half_cycle : reversals so far. half_path : strain travelled in the half cycle that the
    reversal at this step closed (-), 0 when no reversal is in ``events``.
    liquefied : initial liquefaction has happened (at this step or before).
    wall : wall-clock seconds of the run so far (only :class:`WallClock` reads it).
    """

    serial: int
    step: int
    strain_path: float = 0.0
    strain_per_step: float = 0.0
    events: tuple[str, ...] = ()
    half_cycle: int = 0
    half_path: float = 0.0
    liquefied: bool = False
    wall: float = 0.0


class Trigger:
    """Base class. Subclasses implement :meth:`compute`, and :meth:`horizon` if they bound the
    segment length."""

    kind: ClassVar[str] = ""

    def __init__(self) -> None:
        self._cache: tuple[int, bool] | None = None

    def __call__(self, tick: Tick) -> bool:
        """Whether the trigger is active at ``tick`` (computed once per ``tick.serial``)."""
        if self._cache is not None and self._cache[0] == tick.serial:
            return self._cache[1]
        value = bool(self.compute(tick))
        self._cache = (tick.serial, value)
        return value

    def compute(self, tick: Tick) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError

    def horizon(self, tick: Tick) -> int | None:
        """Steps after ``tick.step`` before which this trigger cannot fire on its own; None =
        no bound. Call after evaluating the trigger at ``tick``."""
        return None

    def to_data(self) -> dict[str, Any]:
        """The declarative form (JSON-able)."""
        return {"kind": self.kind}

    def state(self) -> dict[str, Any]:
        """Plain-data state for checkpoints ({} when stateless)."""
        return {}

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state` output."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.to_data()!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Trigger) and self.to_data() == other.to_data()

    def __hash__(self) -> int:
        return hash(repr(self.to_data()))


class EverySteps(Trigger):
    """True at every step with ``(step - phase) % period == 0`` (stateless)."""

    kind = "every_steps"

    def __init__(self, period: int, phase: int = 0) -> None:
        super().__init__()
        if int(period) < 1:
            raise ConfigError(f"every_steps: period = {period!r} must be >= 1")
        self.period, self.phase = int(period), int(phase)

    def compute(self, tick: Tick) -> bool:
        return (tick.step - self.phase) % self.period == 0

    def horizon(self, tick: Tick) -> int | None:
        return self.period - (tick.step - self.phase) % self.period

    def to_data(self) -> dict[str, Any]:
        return {"kind": self.kind, "period": self.period, "phase": self.phase}


def _steps_to(strain: float, tick: Tick) -> int | None:
    """Steps needed to travel ``strain`` at the tick's strain per step (at least 1)."""
    if tick.strain_per_step <= 0 or not math.isfinite(strain):
        return None
    return max(1, math.ceil(strain / tick.strain_per_step * (1 - 1e-9)))


class _StrainMarks(Trigger):
    """A trigger that fires when the strain travelled passes its next mark (-).

    Holds ``next_mark`` (None before the first tick); the steps to the mark are its horizon,
    and the mark is part of its state (subclasses add their own fields to it).
    """

    next_mark: float | None = None

    def horizon(self, tick: Tick) -> int | None:
        if self.next_mark is None:
            return None
        return _steps_to(self.next_mark - tick.strain_path, tick)

    def state(self) -> dict[str, Any]:
        return {"next_mark": self.next_mark}

    def load_state(self, state: dict[str, Any]) -> None:
        mark = state.get("next_mark")
        self.next_mark = None if mark is None else float(mark)


class EveryStrain(_StrainMarks):
    """True each time the strain travelled passes the next multiple of ``delta`` (-).

    State: the next mark. A mark counts as passed when ``strain_path >= mark`` within a
    relative 1e-9 (the segment lengths are whole steps).
    """

    kind = "every_strain"

    def __init__(self, delta: float) -> None:
        super().__init__()
        if not (float(delta) > 0 and math.isfinite(delta)):
            raise ConfigError(f"every_strain: delta = {delta!r} must be a positive strain")
        self.delta = float(delta)
        self.next_mark: float | None = None

    def _passed(self, tick: Tick) -> bool:
        assert self.next_mark is not None
        return tick.strain_path >= self.next_mark * (1 - 1e-9)

    def _advance(self, tick: Tick) -> None:
        """The next mark after the current strain."""
        self.next_mark = (math.floor(tick.strain_path / self.delta + 1e-9) + 1) * self.delta

    def compute(self, tick: Tick) -> bool:
        if self.next_mark is None:  # first tick: start the grid here
            self._advance(tick)
            return False
        if self._passed(tick):
            self._advance(tick)
            return True
        return False

    def to_data(self) -> dict[str, Any]:
        return {"kind": self.kind, "delta": self.delta}


class PerHalfCycle(_StrainMarks):
    """About ``n`` firings per half cycle, evenly spaced in strain.

    The spacing is the strain travelled in the previous half cycle divided by ``n``, set at
    each reversal (the first reversal closes the quarter cycle 0 -> +tau_cyc, whose length is
    doubled); before the first reversal the spacing is ``initial`` (-). The marks restart at
    each reversal, so the k-th firing of a half cycle lies k spacings after its reversal.
    Half cycles grow before liquefaction and after it, so a half cycle usually gets n or more.
    """

    kind = "per_half_cycle"

    def __init__(self, n: int, initial: float = 2e-5) -> None:
        super().__init__()
        if int(n) < 1:
            raise ConfigError(f"per_half_cycle: n = {n!r} must be >= 1")
        if not (float(initial) > 0 and math.isfinite(initial)):
            raise ConfigError(f"per_half_cycle: initial = {initial!r} must be a positive strain")
        self.n, self.initial = int(n), float(initial)
        self.spacing = self.initial
        self.next_mark: float | None = None

    def compute(self, tick: Tick) -> bool:
        if self.next_mark is None:
            self.next_mark = tick.strain_path + self.spacing
            return False
        if "reversal" in tick.events and tick.half_path > 0:
            length = tick.half_path * (2.0 if tick.half_cycle == 1 else 1.0)
            self.spacing = length / self.n
            self.next_mark = tick.strain_path + self.spacing
            return False  # the reversal itself is an event: record it with OnEvent
        if tick.strain_path >= self.next_mark * (1 - 1e-9):
            k = max(0, math.floor((tick.strain_path - self.next_mark) / self.spacing + 1e-9))
            self.next_mark += (k + 1) * self.spacing
            return True
        return False

    def to_data(self) -> dict[str, Any]:
        return {"kind": self.kind, "n": self.n, "initial": self.initial}

    def state(self) -> dict[str, Any]:
        return {"spacing": self.spacing, **super().state()}

    def load_state(self, state: dict[str, Any]) -> None:
        self.spacing = float(state.get("spacing", self.initial))
        super().load_state(state)


class OnEvent(Trigger):
    """True at a tick that carries any of the given event kinds."""

    kind = "on_event"

    def __init__(self, *events: str) -> None:
        super().__init__()
        bad = [e for e in events if e not in EVENT_KINDS]
        if bad or not events:
            raise ConfigError(f"on_event: events = {list(events)!r}: expected some of "
                              f"{list(EVENT_KINDS)}")
        self.events = tuple(events)

    def compute(self, tick: Tick) -> bool:
        return any(e in self.events for e in tick.events)

    def to_data(self) -> dict[str, Any]:
        return {"kind": self.kind, "events": list(self.events)}


class Liquefied(Trigger):
    """True from initial liquefaction on (a state, no horizon)."""

    kind = "liquefied"

    def compute(self, tick: Tick) -> bool:
        return tick.liquefied


class WallClock(Trigger):
    """True when ``seconds`` of wall-clock time have passed since it last fired (or since the
    first tick it saw). For checkpoints only: never for records, which must not depend on the
    wall clock. State is not checkpointed (a resumed run starts counting afresh)."""

    kind = "wall_clock"

    def __init__(self, seconds: float) -> None:
        super().__init__()
        if not float(seconds) >= 0:
            raise ConfigError(f"wall_clock: seconds = {seconds!r} must be >= 0")
        self.seconds = float(seconds)
        self.last: float | None = None

    def compute(self, tick: Tick) -> bool:
        if self.last is None:
            self.last = tick.wall
            return False
        if tick.wall - self.last >= self.seconds:
            self.last = tick.wall
            return True
        return False

    def to_data(self) -> dict[str, Any]:
        return {"kind": self.kind, "seconds": self.seconds}


class _Composite(Trigger):
    def __init__(self, triggers: Iterable[Trigger]) -> None:
        super().__init__()
        self.triggers = tuple(triggers)
        if not self.triggers or not all(isinstance(t, Trigger) for t in self.triggers):
            raise ConfigError(f"{self.kind}: needs one or more triggers")

    def to_data(self) -> dict[str, Any]:
        return {"kind": self.kind, "of": [t.to_data() for t in self.triggers]}

    def state(self) -> dict[str, Any]:
        return {"of": [t.state() for t in self.triggers]}

    def load_state(self, state: dict[str, Any]) -> None:
        for t, s in zip(self.triggers, state.get("of", []), strict=False):
            t.load_state(s)

    #: how the children's values combine (any/all) and how their horizons bound this one's
    combine: ClassVar[Callable[[Iterable[bool]], bool]]
    bound: ClassVar[Callable[[list[int]], int]]

    def compute(self, tick: Tick) -> bool:
        return type(self).combine([t(tick) for t in self.triggers])

    def horizon(self, tick: Tick) -> int | None:
        h = [h for h in (t.horizon(tick) for t in self.triggers) if h is not None]
        return type(self).bound(h) if h else None


class Or(_Composite):
    """True when any child is (all are evaluated). Horizon: the smallest child horizon."""

    kind = "or"
    combine = any
    bound = min


class And(_Composite):
    """True when every child is (all are evaluated). Horizon: the largest child horizon (every
    child must fire, so none can before the latest bound)."""

    kind = "and"
    combine = all
    bound = max


class Not(Trigger):
    """True when the child is not (no horizon)."""

    kind = "not"

    def __init__(self, trigger: Trigger) -> None:
        super().__init__()
        if not isinstance(trigger, Trigger):
            raise ConfigError("not: needs a trigger")
        self.trigger = trigger

    def compute(self, tick: Tick) -> bool:
        return not self.trigger(tick)

    def to_data(self) -> dict[str, Any]:
        return {"kind": self.kind, "of": self.trigger.to_data()}

    def state(self) -> dict[str, Any]:
        return {"of": self.trigger.state()}

    def load_state(self, state: dict[str, Any]) -> None:
        self.trigger.load_state(state.get("of", {}))


def trigger_from_data(data: Any, where: str = "trigger") -> Trigger:
    """Rebuild a trigger from :meth:`Trigger.to_data` output (ConfigError naming ``where``)."""
    if not isinstance(data, dict) or "kind" not in data:
        raise ConfigError(f"{where} = {data!r}: expected a table with a 'kind'")
    kind = data["kind"]
    args = {k: v for k, v in data.items() if k != "kind"}
    try:
        if kind == "every_steps":
            return EverySteps(**args)
        if kind == "every_strain":
            return EveryStrain(**args)
        if kind == "per_half_cycle":
            return PerHalfCycle(**args)
        if kind == "on_event":
            return OnEvent(*args.get("events", ()))
        if kind == "liquefied" and not args:
            return Liquefied()
        if kind == "wall_clock":
            return WallClock(**args)
        if kind in ("and", "or"):
            of = args.get("of")
            if not isinstance(of, list) or len(args) != 1:
                raise ConfigError(f"{where}: '{kind}' needs exactly 'of' = [triggers]")
            parts = [trigger_from_data(d, f"{where}.of[{k}]") for k, d in enumerate(of)]
            return And(parts) if kind == "and" else Or(parts)
        if kind == "not" and set(args) == {"of"}:
            return Not(trigger_from_data(args["of"], f"{where}.of"))
    except TypeError as exc:
        raise ConfigError(f"{where} = {data!r}: {exc}") from None
    known = ["every_steps", "every_strain", "per_half_cycle", "on_event", "liquefied",
             "wall_clock", "and", "or", "not"]
    raise ConfigError(f"{where} = {data!r}: unknown kind or arguments (kinds: {known})")
