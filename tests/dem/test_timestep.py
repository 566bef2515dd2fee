"""A fixed timestep above the critical estimate is refused (it would blow up)."""

from __future__ import annotations

import pytest

from voidfabric.dem import Material, Simulation
from voidfabric.errors import ConfigError

from .conftest import load_dense200


def test_fixed_dt_above_the_critical_estimate_is_refused_with_one_line():
    snap = load_dense200()
    crit = Simulation(snap, Material(), dt=None).critical_timestep()
    with pytest.raises(ConfigError) as err:
        Simulation(snap, Material(), dt=1.01 * crit)
    msg = str(err.value)
    assert "\n" not in msg and "critical" in msg and f"{crit:.4g}" in msg
    sim = Simulation(snap, Material(), dt=0.99 * crit)  # just below: accepted
    assert sim.dt == 0.99 * crit

