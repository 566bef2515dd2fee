"""Event detection and strain splitting on synthetic series with known answers."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from voidfabric.analysis import cycle_numbers, detect_events, find_jamming, find_reversals
from voidfabric.testing.synthetic import synthetic_run


@pytest.fixture(scope="module")
def run():
    return synthetic_run(seed=3)


def test_reversals_from_events_and_from_series_agree(run):
    a = find_reversals(run.series, run.events)
    b = find_reversals(run.series)
    # the last event is the reversal at the very last record: no turning point in the series yet
    assert len(a) == len(b) + 1
    assert [r.index for r in a[:-1]] == [r.index for r in b]
    assert [r.sign for r in b][:4] == [1, -1, 1, -1]
    assert all(abs(abs(r.tau) - 25e3) < 1e-6 for r in a)


def test_liquefaction_state_and_cycle(run):
    ev = detect_events(run.series, run.events)
    liq = ev.liquefaction
    assert liq is not None and liq.index == run.truth["liquefaction_row"]
    assert liq.sigma_yy < 500.0
    assert run.series["sigma_yy"].iloc[: liq.index].min() >= 500.0
    # 6 reversals before it (+,-,+,-,+,-) and tau still negative: cycle 3 (0->+->-->+ counting)
    assert liq.reversals_before == 6
    assert liq.cycle == 3
    assert 2.75 < liq.cycles < 3.25
    # the same without the events list
    ev2 = detect_events(run.series)
    assert ev2.liquefaction.index == liq.index


def test_cycle_numbers_simple_triangle():
    # 0 -> + -> - -> + -> - -> +: reversals at rows 2, 6, 10, 14
    g = np.array([0, 1, 2, 1, 0, -1, -2, -1, 0, 1, 2, 1, 0, -1, -2, -1, 0, 1], float)
    s = pd.DataFrame({"gamma": g, "tau": g * 10.0})
    revs = find_reversals(s)
    assert [r.index for r in revs] == [2, 6, 10, 14]
    cyc = cycle_numbers(s, revs)
    # cycle 2 begins at the first positive tau after reversal 2 (row 9)
    assert list(cyc) == [1] * 9 + [2] * 8 + [3]


def test_flow_and_hardening_strains_exact(run):
    ev = detect_events(run.series, run.events)
    hc = ev.half_cycles_frame()
    truth = pd.DataFrame(run.truth["half_cycles"])
    done = hc[hc["complete"]]
    assert len(done) == len(truth)
    np.testing.assert_allclose(done["gamma_0"], truth["gamma_0"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(done["gamma_d"], truth["gamma_d"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(done["A_d_at_unloading"], truth["A_d_at_unloading"], rtol=1e-12)
    assert list(done["sign"]) == list(truth["sign"])
    assert list(done["post_cycle"]) == [(h + 1) // 2 for h in done["half_cycle"]]


def test_jamming_points_interpolated_exactly(run):
    ev = detect_events(run.series, run.events)
    jf = ev.jamming_frame()
    tj = pd.DataFrame(run.truth["jamming"])
    assert list(jf["half_cycle"]) == list(tj["half_cycle"])
    np.testing.assert_allclose(jf["gamma"], tj["gamma"], atol=1e-12)
    np.testing.assert_allclose(jf["A_d"], tj["A_d"], atol=1e-12)
    np.testing.assert_allclose(jf["E_d"], tj["E_d"], atol=1e-12)


def test_noisy_z_one_jamming_point_per_half_cycle_near_truth():
    run = synthetic_run(seed=5, z_noise=0.12)
    ev = detect_events(run.series, run.events, band=0.4, min_records=4)
    tj = pd.DataFrame(run.truth["jamming"])
    jf = ev.jamming_frame()
    assert list(jf["half_cycle"]) == list(tj["half_cycle"])
    # record spacing is U / 60 ~ 0.022 gamma_0; noise moves the crossing a few records at most
    hc = ev.half_cycles_frame()
    truth = pd.DataFrame(run.truth["half_cycles"])
    done = hc[hc["complete"]].reset_index(drop=True)
    np.testing.assert_allclose(done["gamma_0"], truth["gamma_0"], rtol=0.12)


def test_spurious_upward_spike_is_rejected():
    # flow state with a one-record spike above 2, then a real jamming transition
    z = np.array([3.0, 1.0, 0.3, 0.2, 2.6, 0.2, 0.3, 1.0, 1.6, 2.2, 2.8, 3.0, 3.1, 3.2])
    g = np.linspace(0.0, 0.13, z.size)
    s = pd.DataFrame({"Z": z, "gamma": g, "tau": 0.0, "t": g, "sigma_yy": 100.0,
                      "E_d": 0.3, "A_d": 0.1})
    j = find_jamming(s, 0, z.size - 1, min_records=3)
    assert len(j) == 1
    assert j[0].index_before == 8
    w = (2.0 - 1.6) / (2.2 - 1.6)
    assert math.isclose(j[0].gamma, g[8] + w * (g[9] - g[8]))
    # with min_records = 1 the spike would count: the persistence rule is what rejects it
    j1 = find_jamming(s, 0, z.size - 1, min_records=1, band=0.0)
    assert j1[0].index_before == 3


def test_hysteresis_ignores_dither_around_two_before_flow():
    # right after unloading Z dithers around 2 (still jammed), then really flows
    z = np.array([2.3, 1.95, 2.05, 1.97, 2.1, 1.0, 0.4, 0.5, 1.2, 2.4, 2.9, 3.1, 3.3])
    g = np.linspace(0.0, 0.12, z.size)
    s = pd.DataFrame({"Z": z, "gamma": g, "tau": 0.0, "t": g, "sigma_yy": 100.0,
                      "E_d": 0.3, "A_d": 0.1})
    j = find_jamming(s, 0, z.size - 1, band=0.2, min_records=3)
    assert len(j) == 1 and j[0].index_before == 8


def test_never_liquefies():
    run = synthetic_run(liquefy=False)
    ev = detect_events(run.series, run.events)
    assert ev.liquefaction is None and not ev.liquefied
    assert ev.half_cycles == [] and ev.jamming == []
    assert any("never liquefied" in n for n in ev.notes)
    assert len(ev.reversals) > 5
    assert not ev.post_mask.any()


def test_partial_run_in_progress():
    full = synthetic_run(seed=2)
    liq = full.truth["liquefaction_row"]
    # cut in the middle of the third post-liquefaction half cycle
    revs = [e["record"] for e in full.events if e["kind"] == "reversal" and e["record"] > liq]
    cut = revs[2] + 10
    run = synthetic_run(seed=2, truncate_at=cut)
    ev = detect_events(run.series, run.events)
    assert ev.liquefied
    last = ev.half_cycles[-1]
    assert last.end_index is None and not last.complete
    assert math.isnan(last.gamma_d)
    assert "in progress" in last.note
    assert [h.complete for h in ev.half_cycles[:-1]] == [True, True]


def test_liquefied_without_reversal_after():
    full = synthetic_run(seed=2)
    liq = full.truth["liquefaction_row"]
    run = synthetic_run(seed=2, truncate_at=liq + 3)
    ev = detect_events(run.series, run.events)
    assert ev.liquefied and ev.half_cycles == []
    assert any("no stress reversal after" in n for n in ev.notes)


def test_empty_series():
    cols = ["t", "gamma", "tau", "sigma_yy", "Z", "E_d", "A_d"]
    ev = detect_events(pd.DataFrame({c: [] for c in cols}))
    assert ev.liquefaction is None and ev.reversals == []


def test_event_list_is_jsonable(run):
    import json

    ev = detect_events(run.series, run.events)
    lst = ev.event_list()
    kinds = {e["kind"] for e in lst}
    assert kinds == {"reversal", "initial_liquefaction", "jamming"}
    json.dumps(lst, allow_nan=False)
    assert [e["t"] for e in lst] == sorted(e["t"] for e in lst)


def test_continuous_cycles_at_reversals_and_capped_after_the_last():
    from voidfabric.analysis import continuous_cycles

    run = synthetic_run(seed=2)
    revs = find_reversals(run.series, run.events)
    N = continuous_cycles(run.series, revs)
    np.testing.assert_allclose(N[[r.index for r in revs]],
                               [(2 * k - 1) / 4 for k in range(1, len(revs) + 1)])
    assert np.all(np.diff(N) >= 0)
    # a very long last half cycle (flow that never reverses) adds at most half a cycle
    s = run.series.copy()
    last = revs[-2].index
    s.loc[last + 1:, "t"] = s["t"].iloc[last] + 50.0 * (s["t"].iloc[last + 1:] - s["t"].iloc[last])
    cut = s.iloc[: revs[-1].index].reset_index(drop=True)
    N2 = continuous_cycles(cut, revs[:-1])
    assert N2[-1] <= N2[last] + 0.5 + 1e-12


def test_a_runs_software_record_reads_as_one_line():
    from voidfabric.analysis.study import _software_text

    assert _software_text({}) is None
    sw = {"voidfabric": "0.1.0", "engine": "ab12", "commit": "0123456789ab", "dirty": False}
    assert _software_text(sw) == "voidfabric 0.1.0, engine ab12, commit 0123456789ab"
    assert _software_text(dict(sw, dirty=True)).endswith("commit 0123456789ab+changes")
    assert _software_text(dict(sw, commit=None)) == "voidfabric 0.1.0, engine ab12"
