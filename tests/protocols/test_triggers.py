"""Triggers on a fake stream of segment ends (no engine): exactly which steps fire."""

from __future__ import annotations

import json
import math

import pytest

from voidfabric.errors import ConfigError
from voidfabric.protocols.triggers import (
    And,
    EverySteps,
    EveryStrain,
    Liquefied,
    Not,
    OnEvent,
    Or,
    PerHalfCycle,
    Tick,
    WallClock,
    trigger_from_data,
)

DG = 1e-6  # strain per step of the fake stream


def drive(trigger, events_at, end, *, liquefied_from=None, chunk=10_000, start=0, state=None,
          serial0=0):
    """Mimic the run loop: segments end at the trigger's horizon, at an event step, or after
    ``chunk`` steps. ``events_at``: step -> tuple of event kinds (reversals close half cycles).
    Returns (fired steps, all segment-end steps, the trigger)."""
    if state is not None:
        trigger.load_state(state)
    ev_steps = sorted(s for s in events_at if s > start)
    step, serial, last_rev = start, serial0, 0
    half_cycle = sum(1 for s, k in events_at.items() if s <= start and "reversal" in k)
    fired, ends = [], []

    def tick(step, kinds):
        nonlocal serial, half_cycle, last_rev
        serial += 1
        half_path = 0.0
        if "reversal" in kinds:
            half_cycle += 1
            half_path = (step - last_rev) * DG
            last_rev = step
        return Tick(serial=serial, step=step, strain_path=step * DG, strain_per_step=DG,
                    events=kinds, half_cycle=half_cycle, half_path=half_path,
                    liquefied=liquefied_from is not None and step >= liquefied_from)

    if start == 0:
        t = tick(0, events_at.get(0, ()))
        if trigger(t):
            fired.append(0)
    else:
        last_rev = max([s for s, k in events_at.items() if s <= start and "reversal" in k],
                       default=0)
        t = tick(start, ())
    while step < end:
        h = trigger.horizon(t)
        nxt = min([step + (h if h is not None else chunk), step + chunk, end]
                  + [s for s in ev_steps if s > step][:1])
        step = nxt
        t = tick(step, events_at.get(step, ()))
        ends.append(step)
        if trigger(t):
            fired.append(step)
    return fired, ends, trigger


def test_every_steps_fires_at_exact_multiples_despite_events():
    fired, ends, _ = drive(EverySteps(300, phase=100), {250: ("reversal",), 777: ("stop",)},
                           2000)
    assert fired == [100, 400, 700, 1000, 1300, 1600, 1900]
    assert 250 in ends and 777 in ends  # the events did end segments


def test_every_strain_marks_in_strain():
    fired, _, _ = drive(EveryStrain(2.5e-4), {}, 1000)  # 250 steps per mark at DG
    assert fired == [250, 500, 750, 1000]


def test_on_event_and_composites():
    events = {0: ("start",), 400: ("reversal",), 900: ("cycle_end",), 1200: ("reversal",),
              1500: ("initial_liquefaction",)}
    fired, _, _ = drive(OnEvent("reversal", "start"), events, 2000)
    assert fired == [0, 400, 1200]
    trig = Or([OnEvent("cycle_end"), And([EverySteps(500), Not(Liquefied())])])
    fired, _, _ = drive(trig, events, 3000, liquefied_from=1500)
    assert fired == [0, 500, 900, 1000]  # every 500 steps only before liquefaction
    trig = And([EverySteps(1000), Liquefied()])
    fired, _, _ = drive(trig, events, 4000, liquefied_from=1500)
    assert fired == [2000, 3000, 4000]


def _expected_per_half_cycle(n, initial, revs, end):
    """PerHalfCycle's rule stated independently, in steps: in the half cycle [a, b) the marks
    lie at a + k * spacing (k = 1, 2, ...), spacing = previous half cycle / n (the quarter cycle
    doubled; ``initial`` before the first reversal); each fires at the first step >= it."""
    out = []
    starts, stops = [0] + revs, revs + [end + 1]
    spacing = initial / DG
    for j, (a, b) in enumerate(zip(starts, stops, strict=True)):
        if j > 0:
            spacing = (a - starts[j - 1]) * (2 if j == 1 else 1) / n
        k = 1
        while (s := math.ceil(a + k * spacing - 1e-6)) < b and s <= end:
            out.append(s)
            k += 1
    return out


@pytest.mark.parametrize("n", [5, 7])
def test_per_half_cycle_spacing_from_previous_half_cycle(n):
    revs = [1000, 3100, 5000, 7600]  # the quarter cycle, then half cycles of 2100, 1900, 2600
    events = {s: ("reversal",) for s in revs}
    fired, _, _ = drive(PerHalfCycle(n, initial=2e-4), events, 9000)
    assert fired == _expected_per_half_cycle(n, 2e-4, revs, 9000)
    assert fired[:4] == [200, 400, 600, 800]  # the initial spacing, 2e-4 / DG steps
    counts = [sum(a < s < b for s in fired) for a, b in zip(revs, revs[1:], strict=False)]
    # n per half cycle when it is at least as long as the previous one (2100 >= 2 x 1000,
    # 2600 >= 1900), one fewer when it is shorter (1900 < 2100)
    assert counts[0] == n and counts[1] == n - 1 and counts[2] >= n


def test_trigger_state_round_trip_gives_the_same_firings():
    """A resumed run (trigger rebuilt from data, state loaded) fires at the same steps."""
    revs = {1000: ("reversal",), 3100: ("reversal",), 5000: ("reversal",)}

    def make():
        return Or([OnEvent("reversal"), And([PerHalfCycle(6, 1e-4), Not(Liquefied())]),
                   And([EveryStrain(3e-4), Liquefied()])])

    whole, ends, _ = drive(make(), revs, 7000, liquefied_from=4000)
    cut = next(s for s in ends if s > 3500)  # a segment end: where a checkpoint is taken
    first, _, trig = drive(make(), revs, cut, liquefied_from=4000)
    state = json.loads(json.dumps(trig.state()))  # plain data
    again = trigger_from_data(json.loads(json.dumps(trig.to_data())))
    rest, _, _ = drive(again, revs, 7000, liquefied_from=4000, start=cut, state=state,
                       serial0=10_000)
    assert first + rest == whole


def test_trigger_evaluated_once_per_tick():
    trig = EveryStrain(1e-4)
    t0 = Tick(serial=1, step=0, strain_path=0.0, strain_per_step=DG)
    t1 = Tick(serial=2, step=100, strain_path=1e-4, strain_per_step=DG)
    assert trig(t0) is False
    assert trig(t1) is True and trig(t1) is True  # cached: the mark is not consumed twice
    assert trig.next_mark == pytest.approx(2e-4)


def test_wall_clock():
    trig = WallClock(10.0)
    ticks = [Tick(serial=k, step=k, wall=w) for k, w in enumerate([0.0, 4.0, 10.5, 15.0, 21.0])]
    assert [trig(t) for t in ticks] == [False, False, True, False, True]
    assert trig.horizon(ticks[-1]) is None


def test_data_round_trip_and_errors():
    trig = Or([OnEvent("reversal"), And([PerHalfCycle(30), Not(Liquefied())]),
               EverySteps(10, 3), EveryStrain(1e-3), WallClock(5)])
    data = trig.to_data()
    assert json.loads(json.dumps(data)) == data
    assert trigger_from_data(data) == trig
    for bad in ({"kind": "sometimes"}, {"kind": "on_event", "events": ["lunch"]},
                {"kind": "every_steps", "period": 0}, {"kind": "or", "of": []},
                {"kind": "per_half_cycle", "n": 5, "colour": 1}, [1, 2]):
        with pytest.raises(ConfigError):
            trigger_from_data(bad)
