"""The DEM engine: 2D disks (spheres confined to the plane) in a deforming periodic cell.

Public API (docs/CONTRACTS.md, "Engine")::

    from voidfabric.dem import Material, Simulation, StressServo
    sim = Simulation(snapshot, Material(), dt=1.46e-8)
    sim.L = [[0.0, 10.0], [0.0, 0.0]]
    sim.run(10_000, stop_when=("xy", 20e3, +1))
    m = sim.measure()
"""

from .material import Material
from .simulation import Measurement, Simulation, StressServo

__all__ = ["Material", "Simulation", "StressServo", "Measurement"]
