"""Analysis of run records: events, flow / hardening strains, the hardening state line, fits.

Pure functions of a run's records (METHOD.md sections 3-4):

* :mod:`voidfabric.analysis.events` -- reversals, initial liquefaction, cycle counting, jamming
  transitions, per-half-cycle flow strain gamma_0 and hardening strain gamma_d;
* :mod:`voidfabric.analysis.fits` -- the HSL and its classifier, gamma_0 versus |A_d| (the gamma
  fit of e_d / E_d and f(theta_d) are :mod:`voidfabric.fabric.descriptors` results);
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
    HSLFit,
    classify_records,
    fit_flow_strain,
    fit_hsl,
)

__all__ = [
    "LIQUEFACTION_THRESHOLD",
    "Classification",
    "Events",
    "FlowStrainFit",
    "HSLFit",
    "HalfCycle",
    "JammingPoint",
    "Liquefaction",
    "Reversal",
    "classify_records",
    "continuous_cycles",
    "cycle_numbers",
    "detect_events",
    "find_jamming",
    "find_liquefaction",
    "find_reversals",
    "fit_flow_strain",
    "fit_hsl",
]
