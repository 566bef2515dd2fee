"""Synthetic study folders with known answers: one synthetic run per case and seed.

Built on :func:`voidfabric.testing.synthetic.synthetic_run`: each case gets the study's case
configuration (sample name, nominal Dr, CSR, seed, cycle limit), a chosen number of
pre-liquefaction half cycles (which fixes its cycles to initial liquefaction), a chosen
hardening state line E_d = E_0 - k |A_d| and optionally a per-half-cycle offset of E_d after
liquefaction (``jam_noise``, standard deviation; the jamming points then scatter about the
line by exactly those offsets, returned in ``truth["jam_offsets"]``). A case with
``liquefy=False`` never liquefies and gets a cycle limit equal to the cycles it ran.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..protocols.progress import ProgressEvent
from .synthetic import SyntheticRun, synthetic_run, write_synthetic_run

__all__ = ["SyntheticCase", "resistance_half_cycles", "synthetic_case_run", "synthetic_runner",
           "write_synthetic_study"]


@dataclass(frozen=True)
class SyntheticCase:
    """What to build for one case and seed (see the module docstring). Dr as a fraction."""

    sample: str
    dr: float
    csr: float
    seed: int = 1
    n_pre_half: int = 5
    n_post_half: int = 8
    E_0: float = 0.32
    k: float = 0.12
    jam_noise: float = 0.0
    liquefy: bool = True
    flow_fit: tuple[tuple[float, float], tuple[float, float]] = ((0.01, 0.30), (0.005, 0.20))
    records_per_half: int = 40
    snapshots_every: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """The case folder name, as :class:`voidfabric.sweep.Case` makes it."""
        return f"{self.sample}_CSR{self.csr:g}_s{self.seed}"


def synthetic_case_run(case: SyntheticCase) -> SyntheticRun:
    """The synthetic run of one case (module docstring); ``truth`` gains ``jam_offsets``
    (E_d offset of each post-liquefaction half cycle, by the series' ``half_cycle`` value)."""
    run = synthetic_run(n_pre_half=case.n_pre_half, n_post_half=case.n_post_half,
                        records_per_half=case.records_per_half, tau_cyc=case.csr * 100e3,
                        E_0=case.E_0, k=case.k, flow_fit=case.flow_fit,
                        seed=1000 * case.seed + int(round(case.csr * 1000)),
                        liquefy=case.liquefy, snapshots_every=case.snapshots_every,
                        **case.extra)
    s = run.series
    offsets: dict[int, float] = {}
    if case.jam_noise > 0 and case.liquefy:
        rng = np.random.default_rng([case.seed, int(round(case.csr * 1e4)),
                                     int(round(case.dr * 1e4))])
        post = s["liquefied"].to_numpy(dtype=bool)
        hcs = s["half_cycle"].to_numpy()
        for h in np.unique(hcs[post]):
            offsets[int(h)] = float(rng.normal(0.0, case.jam_noise))
        shift = np.array([offsets.get(int(h), 0.0) if p else 0.0
                          for h, p in zip(hcs, post, strict=True)])
        s["E_d"] = s["E_d"].to_numpy(dtype=float) + shift
    cycles_run = int(s["cycle"].max()) if len(s) else 1
    run.config = {
        "name": case.name,
        "sample": {"name": case.sample, "target_dr": case.dr, "seed": case.seed,
                   "n_particles": 0},
        "test": {"csr": case.csr, "tau_cyc": case.csr * 100e3, "sigma_v0": 100e3,
                 "liquefaction_threshold": 500.0,
                 "max_cycles": 200 if case.liquefy else cycles_run},
    }
    run.status = {"state": "finished",
                  "reason": "synthetic" if case.liquefy else "cycle limit reached"}
    run.truth["jam_offsets"] = offsets
    return run


def write_synthetic_study(folder: str | Path, cases: Iterable[SyntheticCase]
                          ) -> dict[str, SyntheticRun]:
    """Write every case as a run folder ``folder/<case name>``; {case name: its run}."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = {}
    for c in cases:
        run = synthetic_case_run(c)
        write_synthetic_run(folder / c.name, run)
        out[c.name] = run
    return out


def resistance_half_cycles(csr: float, dr: float) -> int:
    """The pre-liquefaction half cycles :func:`synthetic_runner` gives a case: a resistance
    curve that falls with CSR and rises with Dr, n = round(2 (0.5 Dr / CSR)^4) (at least 1)."""
    return max(1, int(round(2.0 * (0.5 * dr / csr) ** 4)))


def synthetic_runner(config: Any = None, out: Any = None, *, resume: bool = False,
                     progress: Any = False, delay: float = 0.15, **_: Any) -> Any:
    """A stand-in for :func:`voidfabric.protocols.run_test` (same call) that writes the
    synthetic run of the configured case (sample, Dr, CSR, seed; its pre-liquefaction half
    cycles from :func:`resistance_half_cycles`) after ``delay`` seconds per half cycle, calling
    ``progress`` as it goes; for sweeps and studies in tests. Nothing is written until the end,
    so an interrupted case starts again; ``resume`` of a partial folder rewrites it."""
    from ..store import load_run

    folder = Path(out)
    if resume:
        cfg_d = json.loads((folder / "config.json").read_text())
        shutil.rmtree(folder)
        sample, dr = cfg_d["sample"]["name"], float(cfg_d["sample"]["target_dr"])
        csr, seed = float(cfg_d["test"]["csr"]), int(cfg_d["sample"]["seed"])
    else:
        sample, dr = config.sample.name, float(config.sample.target_dr)
        csr, seed = float(config.test.csr), int(config.sample.seed)
    n_pre = resistance_half_cycles(csr, dr)
    for k in range(n_pre):
        time.sleep(delay)
        if callable(progress):
            progress(ProgressEvent(phase="shear", cycle=1 + k // 2, gamma=0.0))
    case = SyntheticCase(sample, dr, csr, seed, n_pre_half=n_pre, n_post_half=6,
                         records_per_half=25)
    write_synthetic_run(folder, synthetic_case_run(case))
    return load_run(folder, check_snapshots=False)
