"""`voidfabric report` and `voidfabric compare` on run-store folders (synthetic records written
through the run store, so no engine time is needed)."""

from __future__ import annotations

import json

import matplotlib
import pytest

from voidfabric.analysis.synthetic import synthetic_run, write_synthetic_run
from voidfabric.cli import main

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    full = write_synthetic_run(root / "Dr62_full", seed=3, snapshots_every=105,
                               snapshot_side=6)
    dry = write_synthetic_run(root / "Dr46_dry", liquefy=False, n_post_half=2)
    part = synthetic_run(seed=2, truncate_at=430, snapshots_every=200, snapshot_side=6)
    part.status = {"state": "running", "reason": "shearing"}
    running = write_synthetic_run(root / "Dr74_running", part)
    return {"full": full, "dry": dry, "running": running, "root": root}


def test_report_full(runs, tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["report", str(runs["full"]), "--out", str(out), "--no-pdf", "--dpi", "40"]) == 0
    txt = capsys.readouterr().out
    assert "initial liquefaction in cycle 3" in txt and "HSL: E_0 = 0.32" in txt
    s = json.loads((out / "summary.json").read_text())
    assert s["initial_liquefaction_cycle"] == 3
    assert s["hsl"]["n_points"] >= 8 and s["hsl"]["accuracy"] == 1.0
    assert s["units"]["tau"] == "Pa"
    assert len(s["flow_strains"]) >= 8 and s["gamma_fit"]
    assert (out / "report.md").is_file() and (out / "figures" / "trajectory.png").is_file()
    assert (out / "flow_strains.csv").is_file()


@pytest.mark.parametrize("which", ["dry", "running"])
def test_report_partial_runs_say_what_is_missing(runs, which, capsys):
    assert main(["report", str(runs[which]), "--no-pdf", "--dpi", "30", "--no-snapshots",
                 "--figures", "stress_strain,trajectory"]) == 0
    txt = capsys.readouterr().out
    assert "missing:" in txt
    s = json.loads((runs[which] / "report" / "summary.json").read_text())
    if which == "dry":
        assert "not liquefied" in txt and s["initial_liquefaction_cycle"] is None
    else:
        assert "still running" in txt


def test_compare(runs, tmp_path, capsys):
    out = tmp_path / "cmp"
    args = ["compare", str(runs["full"]), str(runs["dry"]), str(runs["running"]),
            str(runs["root"] / "nope"), "--out", str(out), "--no-pdf", "--dpi", "30"]
    assert main(args) == 0
    cap = capsys.readouterr()
    assert "skipping" in cap.err and "nope" in cap.err
    assert "Dr62_full" in cap.out
    csv = (out / "comparison.csv").read_text()
    assert csv.count("\n") == 4  # header + 3 runs
    assert (out / "figures" / "hsl_comparison.png").is_file()


def test_bad_run_folder_is_one_line(tmp_path, capsys):
    assert main(["report", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no such run folder" in err[0]
    assert main(["compare", str(tmp_path / "missing")]) == 2
