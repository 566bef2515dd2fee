"""The progress line: what a person reads while a run goes on."""

import io

from voidfabric.protocols.progress import ProgressEvent, Reporter


def _line(**info):
    base = {"phase": "post-liquefaction", "cycle": 30, "gamma": 0.05, "sigma_yy": 1e3,
            "tau": 2e2, "Z": 1.5, "post_cycles": 10}
    base.update(info)
    out = io.StringIO()  # not a terminal: the first event is printed as one line
    Reporter(stream=out).update(ProgressEvent(**base))
    (line,) = out.getvalue().splitlines()
    return line


def test_post_cycle_counter_shown_against_target():
    line = _line(post_cycle=3)
    assert "post   3/10" in line
    assert "gamma   +5.000 %" in line
    assert "sigma'v    1.000 kPa" in line


def test_before_liquefaction_shows_no_post_cycle():
    assert "post      -" in _line(phase="shear", post_cycle=-1)


def test_final_record_does_not_overcount_post_cycles():
    # the record closing the last cycle carries the next cycle's number (post_cycle 11)
    line = _line(phase="finished", cycle=35, post_cycle=11)
    assert "post  10/10" in line
    assert "11/10" not in line


def test_progress_event_round_trips_whole():
    """What a sweep's queue carries comes back as the same event, the nested stages of the
    limits pair included; numpy scalars become Python numbers on the way in."""
    import numpy as np

    stage = ProgressEvent(phase="e_max", steps=np.int64(500), void_ratio=np.float64(0.31),
                          sigma_yy=1e5, unbalanced=2e-3, Z=3.1)
    assert type(stage.steps) is int and type(stage.void_ratio) is float
    pair = ProgressEvent(phase="e_max + e_min", steps=1000,
                         stages=(stage, stage.with_(phase="e_min")))
    shear = ProgressEvent(phase="shear", cycle=3, post_cycle=-1, half_cycle=6, gamma=0.01,
                          liquefied=False, elapsed=12.5, state="running")
    for ev in (stage, pair, shear):
        d = ev.to_dict()
        assert all(v is not None for v in d.values())
        assert ProgressEvent.from_dict(d) == ev
    assert pair.to_dict()["stages"][1]["phase"] == "e_min"


def test_progress_event_refuses_what_it_cannot_carry():
    import numpy as np
    import pytest

    with pytest.raises(TypeError, match="ProgressEvent.gamma"):
        ProgressEvent(phase="shear", gamma=np.zeros(2))
    with pytest.raises(TypeError, match="stages"):
        ProgressEvent(phase="pair", stages=({"phase": "e_max"},))
    with pytest.raises(ValueError, match="unknown field.*colour"):
        ProgressEvent.from_dict({"phase": "shear", "colour": "red"})


def test_sweep_publisher_sends_every_field(monkeypatch):
    """The worker's progress callback puts the whole event on the queue (nothing dropped),
    and every "finished" event even within the throttling period."""
    distributed = __import__("pytest").importorskip("distributed")
    from voidfabric import sweep

    sent = []

    class Queue:
        def __init__(self, name):
            self.name = name

        def put(self, item, timeout=None):
            sent.append(item)

    monkeypatch.setattr(distributed, "Queue", Queue)
    send = sweep._publisher("q", "Dr62_CSR0.25_s1", period=1e9)
    pair = ProgressEvent(phase="e_max + e_min", steps=4,
                         stages=(ProgressEvent(phase="e_max", steps=2),
                                 ProgressEvent(phase="e_min", steps=2)))
    send(pair)
    send(ProgressEvent(phase="shear", cycle=1))  # within the period: not sent
    send(ProgressEvent(phase="finished", cycle=9))
    assert [s["case"] for s in sent] == ["Dr62_CSR0.25_s1"] * 2
    assert [ProgressEvent.from_dict(s["event"]) for s in sent] == [
        pair, ProgressEvent(phase="finished", cycle=9)]
