"""The fabric row of one described frame: the one definition of the descriptor columns that a
run's fabric series (:class:`voidfabric.analysis.frames.FabricSeries`) and a trajectory's
(:func:`voidfabric.io.trajectory.describe_trajectory`) share, with their units.

Units follow the run records' convention: ``"-"`` for a dimensionless number, ``"rad"`` for
an angle.
"""

from __future__ import annotations

import math
from typing import Any

from ..snapshot import Snapshot
from .descriptors import Description

__all__ = ["FABRIC_COLUMNS", "FABRIC_UNITS", "coordination_number", "fabric_row"]

#: column -> (unit, meaning), in column order
FABRIC_UNITS: dict[str, tuple[str, str]] = {
    "n_particles": ("-", "particles"),
    "void_ratio": ("-", "(cell area - disk area) / disk area"),
    "E_d": ("-", "mean of the per-particle shape factor e_d"),
    "A_d": ("-", "signed anisotropy of the orientation fabric"),
    "abs_A_d": ("-", "|A_d|"),
    "Theta_d": ("rad", "principal direction of the orientation fabric (NaN if undefined)"),
    "e_L_mean": ("-", "mean local void ratio"),
    "Z": ("-", "coordination number 2 N_c / N_p (NaN without a contact list)"),
}
FABRIC_COLUMNS: tuple[str, ...] = tuple(FABRIC_UNITS)


def coordination_number(snapshot: Snapshot) -> float:
    """Z = 2 N_c / N_p over all particles (docs/explanation/method.md), from the snapshot's
    contacts (-); NaN when the snapshot carries no contact list."""
    if snapshot.contacts is None:
        return math.nan
    return 2.0 * snapshot.contacts.shape[0] / snapshot.n


def fabric_row(snapshot: Snapshot, d: Description) -> dict[str, Any]:
    """The :data:`FABRIC_COLUMNS` of ``snapshot`` described as ``d``."""
    return {"n_particles": d.n, "void_ratio": d.void_ratio, "E_d": d.E_d, "A_d": d.A_d,
            "abs_A_d": d.abs_A_d, "Theta_d": d.Theta_d, "e_L_mean": d.e_L_mean,
            "Z": coordination_number(snapshot)}
