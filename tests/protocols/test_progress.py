"""The progress line: what a person reads while a run goes on."""

import io

from voidfabric.protocols.progress import Reporter


def _line(**info):
    base = {"phase": "post-liquefaction", "cycle": 30, "gamma": 0.05, "sigma_yy": 1e3,
            "tau": 2e2, "Z": 1.5, "post_cycles": 10}
    base.update(info)
    return Reporter(stream=io.StringIO())._text(base, None)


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
