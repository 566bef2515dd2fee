"""A study on a local Dask cluster, interrupted after its first case and resumed: finished
cases are skipped, the others run, and the report covers every case (synthetic runner)."""

from __future__ import annotations

import json

import pytest

from voidfabric.study import run_study
from voidfabric.sweep import Case
from voidfabric.testing.synthetic_study import resistance_half_cycles, synthetic_runner

distributed = pytest.importorskip("distributed")

CASES = [Case("Dr46", 0.16), Case("Dr46", 0.20), Case("Dr62", 0.25), Case("Dr62", 0.28)]


@pytest.mark.slow
def test_interrupted_study_resumes_and_reports(tmp_path):
    def interrupt(result):
        raise KeyboardInterrupt  # Ctrl-C as soon as the first case completes

    with pytest.raises(KeyboardInterrupt):
        run_study(CASES, tmp_path, workers=2, progress=False, runner=synthetic_runner,
                  on_result=interrupt)
    done_first = {c.name for c in CASES
                  if (tmp_path / c.name / "status.json").is_file()
                  and json.loads((tmp_path / c.name / "status.json").read_text())["state"]
                  == "finished"}
    assert 1 <= len(done_first) < len(CASES)
    assert not (tmp_path / "report").exists()  # no report of an interrupted study

    res = run_study(CASES, tmp_path, workers=2, progress=False, runner=synthetic_runner,
                    formats=("png",))
    actions = {r.case: r.action for r in res.sweep.results}
    for c in CASES:  # a folder killed while being created is set aside and restarted
        want = {"skipped"} if c.name in done_first else {"new", "restarted", "resumed"}
        assert actions[c.name] in want, actions
    assert res.report is not None, res.report_error
    doc = json.loads((tmp_path / "report" / "study.json").read_text())
    curve = {r["case"]: r for r in doc["resistance_curve"]}
    assert set(curve) == {"Dr46:0.16", "Dr46:0.2", "Dr62:0.25", "Dr62:0.28"}
    # the synthetic runner's resistance: liquefaction after reversal n + 1, at
    # N in [(2k - 1) / 4, (2k + 1) / 4] with k = n + 1
    for c in CASES:
        k = resistance_half_cycles(c.csr, {"Dr46": 0.46, "Dr62": 0.62}[c.sample]) + 1
        assert (2 * k - 1) / 4 <= curve[f"{c.sample}:{c.csr:g}"]["N_L"] <= (2 * k + 1) / 4
    assert (tmp_path / "report" / "resistance.png").is_file()
