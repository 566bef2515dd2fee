"""Particle-void fabric of periodic 2D packings: the radical tessellation and its exact
descriptors (docs/explanation/method.md).

```python
from voidfabric.fabric import describe, tessellate, r_theta
d = describe(positions, radii, cell)        # or describe(snapshot); method="qhull" = reference
t = tessellate(positions, radii, cell)
r = r_theta(t, i, theta)                    # R_c(theta) / R_p of particle i
```
"""

from __future__ import annotations

from ..cell import reduce_basis
from .descriptors import (
    Description,
    GammaFit,
    OrientationHistogram,
    describe,
    describe_snapshot,
    describe_tessellation,
    r_theta,
)
from .series import FABRIC_COLUMNS, FABRIC_UNITS, coordination_number, fabric_row
from .tessellation import Tessellation, tessellate

__all__ = [
    "FABRIC_COLUMNS",
    "FABRIC_UNITS",
    "Description",
    "GammaFit",
    "OrientationHistogram",
    "Tessellation",
    "coordination_number",
    "describe",
    "describe_snapshot",
    "describe_tessellation",
    "fabric_row",
    "r_theta",
    "reduce_basis",
    "tessellate",
]
