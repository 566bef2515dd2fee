"""The quick demonstration (``voidfabric run --quick``) shows cyclic mobility in miniature:
post-liquefaction cycles with flow strains and a hardening state line from enough jamming
points that the flow/jammed classifier works. Slow: it runs the preset."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import fisher_exact

from voidfabric.analysis.summary import analyze
from voidfabric.protocols.runner import run_test


@pytest.mark.slow
def test_quick_preset_shows_cyclic_mobility(tmp_path, private_cache):
    run = run_test(None, tmp_path / "quick", quick=True)
    assert run.status["state"] == "finished"
    a = analyze(run, describe=False)
    ev = a.events
    assert ev.liquefied
    # at least 3 post-liquefaction cycles, each half cycle with a flow strain
    post = run.series[run.series["post_cycle"] >= 0]
    assert post["post_cycle"].max() >= 3
    hc = ev.half_cycles_frame()
    g0 = hc["gamma_0"].to_numpy(dtype=float)
    assert len(g0) >= 6 and np.all(np.isfinite(g0[:6])) and np.all(g0[:6] > 0)
    # cyclic mobility, not a one-way flow slide: the strain reverses in every half cycle
    assert run.status["reason"] != "max_strain"
    # a hardening state line from at least 6 jamming points, and the side of the line a record
    # lies on goes with its state (Z >= 2 or not): the odds of a jammed state above the line
    # are several times those below, far beyond chance (Fisher's exact test). Not the raw
    # accuracy: most post-liquefaction records flow, so always answering "flow" already
    # scores high, and the accuracy of a small sample moves with its last bits.
    assert a.hsl.n_points >= 6 and a.hsl.valid
    c = a.classification
    table = [[c.tp, c.fp], [c.fn, c.tn]]
    odds, p = fisher_exact(table, alternative="greater")
    assert c.n >= 200
    assert odds > 3.0 and p < 1e-9
    # and both classes are found more often than not
    assert c.tp / (c.tp + c.fn) > 0.5 and c.tn / (c.tn + c.fp) > 0.5
