"""Analysis of run records: events, flow / hardening strains, the hardening state line, fits.

Pure functions of a run's records (METHOD.md sections 3-4):

* :mod:`voidfabric.analysis.events` -- reversals, initial liquefaction, cycle counting, jamming
  transitions, per-half-cycle flow strain gamma_0 and hardening strain gamma_d;
* :mod:`voidfabric.analysis.fits` -- the HSL and its classifier, gamma_0 versus |A_d|, the gamma
  fit of e_d / E_d, f(theta_d);
* :mod:`voidfabric.analysis.summary` -- everything for one run at once (:func:`analyze`), the
  JSON summary and the multi-run table.
"""

from __future__ import annotations

from .events import (
    LIQUEFACTION_THRESHOLD,
    Events,
    HalfCycle,
    JammingPoint,
    Liquefaction,
    Reversal,
    continuous_cycles,
    cycle_numbers,
    detect_events,
    find_jamming,
    find_liquefaction,
    find_reversals,
)
from .fits import (
    Classification,
    FlowStrainFit,
    GammaFitResult,
    HSLFit,
    RoseData,
    classify_records,
    fit_flow_strain,
    fit_gamma,
    fit_hsl,
    gamma_fit_of,
    orientation_histogram,
)

__all__ = [
    "LIQUEFACTION_THRESHOLD",
    "Classification",
    "Events",
    "FlowStrainFit",
    "GammaFitResult",
    "HSLFit",
    "HalfCycle",
    "JammingPoint",
    "Liquefaction",
    "Reversal",
    "RoseData",
    "classify_records",
    "continuous_cycles",
    "cycle_numbers",
    "detect_events",
    "find_jamming",
    "find_liquefaction",
    "find_reversals",
    "fit_flow_strain",
    "fit_gamma",
    "fit_hsl",
    "gamma_fit_of",
    "orientation_histogram",
]
