"""Every report figure from a small real run (engine + protocol + store), end to end.

Slow: it prepares and shears a few hundred disks (minutes on a 2-core machine). Set
VOIDFABRIC_TEST_RUN to an existing run folder to report that one instead of making a new one.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

pytestmark = pytest.mark.slow


@pytest.fixture(scope="session")
def real_run(tmp_path_factory) -> Path:
    given = os.environ.get("VOIDFABRIC_TEST_RUN")
    if given:
        return Path(given)
    from voidfabric.protocols import run_test

    out = tmp_path_factory.mktemp("real") / "quick_small"
    # a loose miniature (the earlier quick sample) that liquefies in a few cycles
    run_test(None, out=out, quick=True, particles=150, post_cycles=2,
             **{"sample.target_dr": 0.5, "test.csr": 0.22, "test.rate_factor": 1.0,
                "test.max_strain": 0.2})
    return out


def test_report_of_a_real_run(real_run, tmp_path):
    from voidfabric.cli import main
    from voidfabric.plots.report import FIGURES

    out = tmp_path / "report"
    assert main(["report", str(real_run), "--out", str(out), "--dpi", "60"]) == 0
    s = json.loads((out / "summary.json").read_text())
    for key in ("initial_liquefaction_cycle", "events", "hsl", "flow_strains", "gamma_fit",
                "units"):
        assert key in s
    for stem in FIGURES:
        assert (out / "figures" / f"{stem}.png").is_file(), stem
        assert (out / "figures" / f"{stem}.pdf").is_file(), stem
    assert s["gamma_fit"], "the run saved snapshots: the stages must be described"
    md = (out / "report.md").read_text()
    assert "## Key numbers" in md


def test_compare_of_a_real_run(real_run, tmp_path):
    from voidfabric.cli import main

    assert main(["compare", str(real_run), str(real_run), "--out", str(tmp_path),
                 "--no-pdf", "--dpi", "40"]) == 0
    assert (tmp_path / "comparison.csv").is_file()
