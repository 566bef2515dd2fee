"""The DEM engine: 2D disks (spheres confined to the plane) in a deforming periodic cell.

Public API (docs/CONTRACTS.md, "Engine")::

    from voidfabric.dem import Material, Simulation, StressServo
    sim = Simulation(snapshot, Material(), dt=1.46e-8)       # dt=None: automatic timestep
    sim.run(100_000, servo=StressServo(100e3, 100e3, max_rate=10.0))   # consolidation
    sim.L = [[0.0, 10.0], [0.0, 0.0]]                        # simple shear, 1/s
    sim.run(10**7, stop_when=("xy", 20e3, +1))               # until tau >= 20 kPa
    m = sim.measure()                                        # stress, Z, energies, ...
    state = sim.get_state(); Simulation.from_state(state)    # bit-exact continuation

Modules: :mod:`.simulation` (state, run loop, measurements, snapshots, checkpoints),
:mod:`.material`, :mod:`._kernels` (compiled step loop; the documented order of work in a
step is in :func:`._kernels.run_steps`), :mod:`.neighbors` (cell lists in a sheared cell,
brute-force reference), :mod:`.threads` (threading layer and thread count), :mod:`._measure`,
:mod:`.compare_lammps` (optional LAMMPS run of the same shear). Clouds and servo
consolidation: :mod:`voidfabric.protocols`. Units are SI throughout; the stress sign
convention is stated in :mod:`.simulation`.
"""

from .threads import prefer_omp_layer

prefer_omp_layer()  # before any parallel kernel runs (see .threads)

from .material import Material  # noqa: E402
from .simulation import Measurement, Simulation, StressServo  # noqa: E402

__all__ = ["Material", "Simulation", "StressServo", "Measurement"]
