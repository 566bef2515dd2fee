"""The engine's Python face: :class:`Simulation` owns the state arrays and calls the kernels.

Units are SI throughout (m, kg, s, N, Pa, J).

Physics (docs/explanation/method.md): spheres confined to the plane (mass ``4/3 pi R^3 rho``,
moment of inertia ``2/5 m R^2``), Hertz–Mindlin contacts with Coulomb friction, a periodic
cell H (columns are the lattice vectors) deformed by a velocity gradient L: ``dH/dt = L H``.

Kinematics (as in the SLLOD / Yade "homothetic" periodic engines): each particle stores its
*fluctuating* velocity u; its velocity is ``u + L x``. Positions advance with ``u + L x``, the
fluctuating velocity with ``du/dt = F/m - L u``; the cell with ``H <- (I + dt L) H`` (the same
operator as the positions', so a particle without fluctuation keeps its fractional coordinates;
for simple shear this is the exact solution). Across the periodic boundary the image
``x_j + H n`` carries the mean-field velocity ``L (x_j + H n)``.

Stress sign convention (soil mechanics, docs/explanation/method.md): with the contact sum
``S = sum_c f_c (x) l_c`` (``f_c`` the force on j from i, ``l_c`` the branch vector from i to j),
the compression-positive Cauchy tensor is ``sigma = S / V`` (``= -sigma_physics``). The matrix
reported as :attr:`Measurement.stress` and used by ``stop_when`` keeps this diagonal
(``sigma_xx``, ``sigma_yy`` compression positive) and **flips the sign of the off-diagonal**:
``tau = stress[0, 1] = -S_xy / V = +sigma_physics_xy``, so that tau is positive when the sample
resists a positive shear rate ``L_xy > 0`` (tau and gamma have the same sign in loading from
rest). The unflipped tensor is :attr:`Measurement.stress_tensor`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from .. import cell
from .._jit import call_with_threads, limit_blas_threads
from ..errors import ConfigError, DataError
from ..snapshot import Snapshot
from . import _kernels as K
from . import threads as thread_policy
from ._measure import contact_measures, rattler_free, stiffness_rates
from .material import Material
from .neighbors import build_pairs, pair_arrays, renumber_pairs, spatial_order, transfer_springs

__all__ = ["Simulation", "StressServo", "Measurement", "STATE_VERSION"]

STATE_VERSION = 2
#: order of each particle's force slots in a state: increasing pair order
SLOT_ORDER = "pair"
PAIR_CHUNK = 256
PARTICLE_CHUNK = 128
MAX_INITIAL_OVERLAP = 0.5  # of the smaller radius
REFERENCE_OVERLAP = 1e-3  # of R_min, default floor of the critical-timestep estimate


@dataclass(frozen=True)
class StressServo:
    """Stress servo on the diagonal of L (isotropic or anisotropic consolidation).

    Every step ``L_xx = clip(gain (sigma_xx - target_xx) / p_t, -max_rate, max_rate)`` and the
    same for yy, with ``p_t = (|target_xx| + |target_yy|) / 2`` and sigma the contact stress
    (compression positive). A too-high stress expands the cell. Off-diagonal L is untouched.

    target_xx, target_yy : Pa. max_rate : bound on |L_ii| (1/s). gain : 1/s per unit relative
    stress error; default ``10 max_rate`` (full rate at 10 % error).
    """

    target_xx: float
    target_yy: float
    max_rate: float = 1.0
    gain: float | None = None

    def __post_init__(self) -> None:
        for name in ("target_xx", "target_yy", "max_rate"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ConfigError(f"StressServo: {name} = {v!r} must be finite")
        if self.target_xx <= 0 and self.target_yy <= 0:
            raise ConfigError("StressServo: at least one target stress must be > 0 (Pa)")
        if self.max_rate <= 0:
            raise ConfigError(f"StressServo: max_rate = {self.max_rate!r} must be > 0 (1/s)")
        if self.gain is not None and not (math.isfinite(self.gain) and self.gain > 0):
            raise ConfigError(f"StressServo: gain = {self.gain!r} must be > 0 (1/s)")

    def as_array(self) -> np.ndarray:
        gain = 10.0 * self.max_rate if self.gain is None else float(self.gain)
        return np.array([1.0, self.target_xx, self.target_yy, gain, self.max_rate])


@dataclass
class Measurement:
    """Measurements at one state (SI units; see the module docstring for the stress signs).

    stress : 2x2 reported contact stress (Pa): diagonal compression positive, off-diagonal
        ``tau`` positive when resisting a positive shear rate.
    stress_tensor : 2x2 compression-positive Cauchy contact stress ``S / V`` (Pa).
    kinetic_stress : 2x2 ``sum m u (x) u / V`` of the fluctuating velocities (Pa), same
        flip as ``stress``.
    Z : ``2 N_c / N_p``; Z_no_rattlers : the same after iteratively removing particles with
        fewer than 2 contacts. unbalanced_force : mean |net force| / mean |contact force|.
    kinetic_energy : translational (fluctuating) + rotational (J). elastic_energy : Hertz normal
        ``8/15 E* sqrt(R*) delta^(5/2)`` + tangential spring ``ft^2 / (2 k_t)`` (J).
    dissipated_friction, dissipated_damping (viscous + local), work_on_cell
        ``int -V sigma:L dt`` (contact + kinetic stress, compression positive) (J), all
        accumulated since the simulation was created.
    energy_residual : ``work_on_cell - (E_el + E_kin - E_0) - dissipated`` (J), E_0 the
        initial energy.
    """

    time: float
    step: int
    cell: np.ndarray
    stress: np.ndarray
    stress_tensor: np.ndarray
    kinetic_stress: np.ndarray
    pressure: float
    tau: float
    gamma_total: float
    Z: float
    Z_no_rattlers: float
    n_contacts: int
    n_rattlers: int
    unbalanced_force: float
    kinetic_energy: float
    elastic_energy: float
    elastic_normal: float
    elastic_tangential: float
    dissipated_friction: float
    dissipated_damping: float
    work_on_cell: float
    energy_residual: float
    void_ratio: float
    volume: float
    thickness: float
    max_overlap: float
    inertial_number: float
    extra: dict = field(default_factory=dict)

    @property
    def sigma_xx(self) -> float:
        return float(self.stress[0, 0])

    @property
    def sigma_yy(self) -> float:
        return float(self.stress[1, 1])

    @property
    def sigma_xy(self) -> float:
        return float(self.stress[0, 1])

    def to_dict(self) -> dict:
        out = {}
        for k, v in self.__dict__.items():
            out[k] = v.tolist() if isinstance(v, np.ndarray) else v
        return out


def _flip_offdiag(a: np.ndarray) -> np.ndarray:
    b = a.copy()
    b[0, 1] = -b[0, 1]
    b[1, 0] = -b[1, 0]
    return b


class _Column:
    """A per-particle quantity stored in columns of the packed particle records ``_prt``
    (see :mod:`._kernels`): reading gives a view (item assignment writes through), assigning
    copies the values in (allocating the records on the first assignment)."""

    def __init__(self, start: int, width: int = 0) -> None:
        self.start = start
        self.width = width  # 0: one column (1-D view); else that many columns (2-D view)

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        prt = obj._prt
        if self.width == 0:
            return prt[:, self.start]
        return prt[:, self.start:self.start + self.width]

    def __set__(self, obj, value) -> None:
        value = np.asarray(value, dtype=float)
        prt = obj.__dict__.get("_prt")
        if prt is None or prt.shape[0] != value.shape[0]:
            prt = obj.__dict__["_prt"] = np.zeros((value.shape[0], K.N_PRT))
        if self.width == 0:
            prt[:, self.start] = value
        else:
            prt[:, self.start:self.start + self.width] = value


def _check_dt_safety(value: float) -> None:
    if not (math.isfinite(value) and 0 < value <= 1):
        raise ConfigError(f"Simulation: dt_safety = {value!r} must lie in (0, 1]")


def _check_floor_overlap(value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and 0 < value <= 0.1):
        raise ConfigError(f"Simulation: dt_floor_overlap = {value!r} must lie in (0, 0.1] "
                          "(a fraction of the smallest radius)")


def _imat_inverse(m: np.ndarray) -> np.ndarray:
    """Inverse of an integer unimodular 2x2 matrix (exact)."""
    det = int(m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0])
    if det not in (1, -1):
        raise ValueError("matrix is not unimodular")
    return det * np.array([[m[1, 1], -m[0, 1]], [-m[1, 0], m[0, 0]]], dtype=np.int64)


class Simulation:
    """2D disks in a deforming periodic cell (see the module docstring).

    Parameters
    ----------
    snapshot : initial packing; its velocities (if any) are taken as fluctuating velocities
        (L is zero at start), its contact forces (if any) seed the tangential springs.
    material : :class:`Material`.
    thickness : out-of-plane thickness t (m) for V = area x t; default the snapshot's, else
        the mean particle diameter.
    dt : fixed timestep (s); ``None`` chooses it automatically, ``dt_safety`` times
        :meth:`critical_timestep`, recomputed at each neighbour-list rebuild.
    dt_safety : safety factor of the automatic timestep (-). The bare engine's default, 0.3,
        holds for any state (a random cloud compacted under heavy local damping does not
        settle at 0.6); a run passes its own ``numerics.dt_safety`` (0.6, validated for the
        protocol's preparation and shear in docs/explanation/validation.md).
    dt_floor_overlap : the automatic timestep's floor, as an overlap (fraction of R_min):
        the critical estimate is never taken above that of a contact of the two smallest
        particles at this overlap (:meth:`critical_timestep`). The default, 1e-3, is about
        the largest overlap at 100 kPa, and it lets a gas (few or no contacts) collide
        safely; the cyclic test shears with a lower floor (``numerics.dt_floor_overlap``,
        docs/dt_factor.md).
    threads : numba threads for the kernels. Results do not depend on it. ``None``: the
        automatic policy of :mod:`voidfabric.dem.threads` (the CPUs this process may use,
        shared among ``VOIDFABRIC_WORKERS`` processes; timed trials choose between one thread
        and that share, so a busy machine falls back to one).
    skin : Verlet skin (m); default 0.05 x mean radius (few non-contact pairs; rebuilds stay
        rare in quasi-static shear).
    flip_threshold : re-map the cell when ``|a1.a2| > flip_threshold |a_short|^2``.
    """

    # per-particle state in the packed records ``_prt`` (one row per particle, internal order)
    _x = _Column(K.PRT_X, 2)
    _u = _Column(K.PRT_UX, 2)
    _w = _Column(K.PRT_W)
    _rad = _Column(K.PRT_RAD)
    _inv_m = _Column(K.PRT_INV_M)
    _inv_I = _Column(K.PRT_INV_I)

    def __init__(self, snapshot: Snapshot, material: Material | None = None, *,
                 thickness: float | None = None, dt: float | None = None,
                 dt_safety: float = 0.3, dt_floor_overlap: float = REFERENCE_OVERLAP,
                 threads: int | None = None,
                 skin: float | None = None, flip_threshold: float = 0.55) -> None:
        if not isinstance(snapshot, Snapshot):
            raise DataError(f"Simulation: expected a Snapshot, got {type(snapshot).__name__}")
        material = Material() if material is None else material
        if not isinstance(material, Material):
            raise ConfigError("Simulation: material must be a voidfabric.dem.Material")
        src = snapshot.source
        self.material = material
        self.threads = threads
        self._check_threads()
        rad = np.ascontiguousarray(snapshot.radii, dtype=float)
        n = rad.shape[0]
        if thickness is None:
            thickness = snapshot.thickness if snapshot.thickness is not None else 2 * rad.mean()
        if not (math.isfinite(thickness) and thickness > 0):
            raise ConfigError(f"Simulation: thickness = {thickness!r} must be > 0 (m)")
        _check_dt_safety(dt_safety)
        if dt is not None and not (math.isfinite(dt) and dt > 0):
            raise ConfigError(f"Simulation: dt = {dt!r} must be > 0 (s)")
        _check_floor_overlap(dt_floor_overlap)
        if skin is None:
            skin = 0.05 * rad.mean()
        if not (math.isfinite(skin) and skin > 0):
            raise ConfigError(f"Simulation: skin = {skin!r} must be > 0 (m)")
        self.dt_safety = float(dt_safety)
        self.dt_floor_overlap = float(dt_floor_overlap)
        self.flip_threshold = float(flip_threshold)
        self._auto_dt = dt is None
        # per-particle arrays (internal order; self._order[k] = original index of particle k)
        self._order = np.arange(n, dtype=np.int64)
        self._prt = np.zeros((n, K.N_PRT))
        self._x = np.ascontiguousarray(snapshot.positions, dtype=float).copy()
        self._rad = rad.copy()
        self._mass = 4.0 / 3.0 * math.pi * rad**3 * material.density
        self._inertia = 0.4 * self._mass * rad**2
        self._u = (np.zeros((n, 2)) if snapshot.velocities is None
                   else np.array(snapshot.velocities, dtype=float))
        self._w = (np.zeros(n) if snapshot.angular_velocities is None
                   else np.array(snapshot.angular_velocities, dtype=float))
        self._h = np.array(snapshot.cell, dtype=float)
        self._flip = np.eye(2, dtype=np.int64)
        self._grad = np.zeros((2, 2))
        self._par = np.zeros(K.N_PAR)
        self._par[K.PAR_E_STAR] = material.e_star
        self._par[K.PAR_G_STAR] = material.g_star
        self._par[K.PAR_FRICTION] = material.friction
        self._par[K.PAR_LOCAL_DAMPING] = material.local_damping
        self._par[K.PAR_VISCOUS_DAMPING] = material.viscous_damping
        self._par[K.PAR_SKIN] = skin
        self._par[K.PAR_MAX_DIAMETER] = 2.0 * rad.max()
        self._par[K.PAR_THICKNESS] = thickness
        self._par[K.PAR_DT] = 1.0 if dt is None else dt  # placeholder until the first rebuild
        self._acc = np.zeros(K.N_ACC)
        self.n_rebuilds = 0
        self.n_flips = 0
        self.lost_springs = 0
        self._phase = 0
        # empty pair list, then the first build
        self._set_pairs(np.empty(0, np.int32), np.empty(0, np.int32),
                        np.empty((0, 2), np.int32), np.empty(0))
        self._rebuild(initial=True)
        if snapshot.contacts is not None and snapshot.contact_forces is not None:
            self._seed_springs(snapshot)
        self._check_overlaps(src)
        if dt is not None:
            self._check_fixed_dt(dt)
            self._par[K.PAR_DT] = dt
        s = self._eval_forces(0.0)
        self._acc[K.ACC_SXX:K.ACC_SYY + 1] = s
        self._e0 = 0.0
        m0 = self.measure()
        self._e0 = m0.elastic_energy + m0.kinetic_energy

    # ------------------------------------------------------------------ properties
    @property
    def n(self) -> int:
        """Number of particles."""
        return int(self._x.shape[0])

    @property
    def H(self) -> np.ndarray:
        """Physical cell matrix (m), integrated from dH/dt = L H without re-mapping (a copy).
        Shear strain: ``H[0,1]/H[1,1]`` changes exactly as the imposed shear."""
        return self._h.copy()

    @property
    def H_reduced(self) -> np.ndarray:
        """The equivalent, least skewed cell used internally (``H @ M``, M integer)."""
        return self._h @ self._flip

    @property
    def L(self) -> np.ndarray:
        """Velocity gradient (1/s), a copy; set it with ``sim.L = ...``."""
        return self._grad.copy()

    @L.setter
    def L(self, value) -> None:
        a = np.array(value, dtype=float)
        if a.shape != (2, 2) or not np.all(np.isfinite(a)):
            raise ConfigError(f"Simulation: L must be a finite 2x2 matrix, got {value!r}")
        self._grad[:] = a

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return float(self._acc[K.ACC_TIME])

    @property
    def step_count(self) -> int:
        """Number of steps done."""
        return int(self._acc[K.ACC_STEP])

    @property
    def dt(self) -> float:
        """Timestep (s). Setting it fixes the timestep (no more automatic choice; unlike the
        constructor, the setter does not check it against the critical estimate)."""
        return float(self._par[K.PAR_DT])

    @dt.setter
    def dt(self, value: float) -> None:
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"Simulation: dt = {value!r} must be > 0 (s)")
        self._par[K.PAR_DT] = float(value)
        self._auto_dt = False

    @property
    def auto_dt(self) -> bool:
        """True while the timestep is chosen automatically."""
        return self._auto_dt

    def use_auto_dt(self, safety: float | None = None,
                    floor_overlap: float | None = None) -> float:
        """Switch to the automatic timestep, optionally with a new safety factor and floor
        overlap (fraction of R_min, see the class docstring); returns the timestep now in
        use (s)."""
        if safety is not None:
            _check_dt_safety(safety)
            self.dt_safety = float(safety)
        if floor_overlap is not None:
            _check_floor_overlap(floor_overlap)
            self.dt_floor_overlap = float(floor_overlap)
        self._auto_dt = True
        self._par[K.PAR_DT] = self._auto_timestep()
        return self.dt

    @property
    def thickness(self) -> float:
        """Out-of-plane thickness t (m)."""
        return float(self._par[K.PAR_THICKNESS])

    @property
    def friction(self) -> float:
        return float(self._par[K.PAR_FRICTION])

    @property
    def skin(self) -> float:
        return float(self._par[K.PAR_SKIN])

    @property
    def n_pairs(self) -> int:
        """Candidate pairs in the Verlet list."""
        return int(self._pair_i.shape[0])

    @property
    def volume(self) -> float:
        """V = det H x t (m^3)."""
        return abs(float(np.linalg.det(self._h))) * self.thickness

    def set_friction(self, mu: float) -> None:
        """Change the friction coefficient; springs above the new limit slide on the next step."""
        if not (math.isfinite(mu) and mu >= 0):
            raise ConfigError(f"Simulation: friction = {mu!r} must be >= 0")
        self._par[K.PAR_FRICTION] = float(mu)
        self.material = self.material.replace(friction=float(mu))

    def set_damping(self, local: float | None = None, viscous: float | None = None) -> None:
        """Change the local (Cundall) and/or viscous damping coefficients."""
        ch = {}
        if local is not None:
            ch["local_damping"] = float(local)
        if viscous is not None:
            ch["viscous_damping"] = float(viscous)
        self.material = self.material.replace(**ch)
        self._par[K.PAR_LOCAL_DAMPING] = self.material.local_damping
        self._par[K.PAR_VISCOUS_DAMPING] = self.material.viscous_damping

    # ------------------------------------------------------------------ running
    def _check_threads(self) -> None:
        self.threads = thread_policy.check_threads(self.threads)
        limit_blas_threads(again=True)  # an engine process: BLAS threads take its cores
        self._auto: thread_policy.ThreadChooser | None = None  # made on first use
        #: steps run by this object on each thread count (how well the machine served it;
        #: not part of the state: results never depend on it)
        self.steps_by_threads: dict[int, int] = {}

    @property
    def _chooser(self) -> thread_policy.ThreadChooser:
        """The automatic thread count (used when ``threads`` is None)."""
        if self._auto is None:
            self._auto = thread_policy.ThreadChooser(self.n)
        return self._auto

    def _threads_now(self) -> int:
        """The thread count for the next kernel call (see :mod:`.threads`)."""
        return self.threads if self.threads is not None else self._chooser.current

    def _call_with_threads(self, threads: int, fn, *args):
        """``fn(serial, *args)``: one thread runs the serial kernels without touching numba's
        threading layer (no thread pool is started); more run the parallel kernels with
        numba's thread count set for the call."""
        if threads == 1:
            return fn(True, *args)
        return call_with_threads(threads, fn, False, *args)

    def _with_threads(self, fn, *args):
        return self._call_with_threads(self._threads_now(), fn, *args)

    def run(self, nsteps: int, stop_when: tuple | None = None,
            servo: StressServo | None = None) -> int:
        """Advance ``nsteps`` steps (see :func:`voidfabric.dem._kernels.run_steps` for the
        order of work in a step); returns the number of steps done.

        stop_when : ``("xy", threshold, +1 | -1)`` stops after the first step at which
            ``tau = stress[0, 1]`` (Pa, see the module docstring) is ``>= threshold`` (+1) or
            ``<= threshold`` (-1). Checked after every step.
        servo : a :class:`StressServo` controlling the diagonal of L every step; L keeps the
            servo's last value afterwards (set ``sim.L`` to change it).

        Neighbour-list rebuilds (Verlet-skin criterion including the cell deformation),
        cell re-mapping and, with the automatic timestep, the timestep update happen inside
        this call when needed; they never change results between chunkings of the same run.
        With ``threads=None`` the thread count may change between blocks of steps (timed
        trials, :mod:`.threads`); results do not depend on it.
        """
        nsteps = int(nsteps)
        if nsteps < 0:
            raise ConfigError(f"Simulation.run: nsteps = {nsteps} must be >= 0")
        stop = np.zeros(3)
        if stop_when is not None:
            try:
                comp, thr, direction = stop_when
            except (TypeError, ValueError):
                raise ConfigError(f"Simulation.run: stop_when = {stop_when!r} must be "
                                  "(\"xy\", threshold, +1|-1)") from None
            if comp != "xy" or direction not in (1, -1) or not math.isfinite(thr):
                raise ConfigError(f"Simulation.run: stop_when = {stop_when!r} must be "
                                  "(\"xy\", threshold, +1|-1)")
            stop[:] = (1.0, float(thr), float(direction))
        sv = np.zeros(5) if servo is None else servo.as_array()
        done = 0
        while done < nsteps:
            block = nsteps - done
            trial = None if self.threads is not None else self._chooser.block(block)
            if trial is not None:
                threads, block = trial
                t0 = time.perf_counter()
                k, status = self._call_with_threads(threads, self._run_kernel, block, sv, stop)
                self._chooser.record(threads, k, block, time.perf_counter() - t0)
            else:
                threads = self._threads_now()
                k, status = self._call_with_threads(threads, self._run_kernel, block, sv, stop)
            self.steps_by_threads[threads] = self.steps_by_threads.get(threads, 0) + k
            done += k
            if status == K.NEED_REBUILD:
                self._rebuild()
                self._phase = 1
                continue
            self._phase = 0
            if status == K.STOPPED:
                break
        return done

    @property
    def threads_in_use(self) -> int:
        """Threads the kernels use now (the automatic choice when ``threads=None``)."""
        return self._threads_now()

    def _particle_arrays(self) -> K.ParticleArrays:
        return K.ParticleArrays(self._prt, self._mass, self._x_ref, self._net, self._slot_ptr_u)

    def _pair_arrays(self) -> K.PairArrays:
        return K.PairArrays(self._pint, self._pflt, self._spring, self._slots)

    def _chunk_arrays(self) -> K.ChunkArrays:
        return K.ChunkArrays(self._pair_chunks, self._particle_chunks, self._pair_sums,
                             self._particle_sums)

    def _run_kernel(self, serial, nsteps, sv, stop):
        fn = K.run_steps_serial if serial else K.run_steps
        cell_arrays = K.CellArrays(self._h, self._flip_float, self._h_ref_inv, self._grad)
        control = K.StepControl(self._par, sv, stop, self._acc)
        return fn(nsteps, self._phase, serial, self._particle_arrays(), self._pair_arrays(),
                  cell_arrays, control, self._chunk_arrays())

    def _forces_kernel(self, serial, hr, dt_incr):
        fn = K.compute_forces_serial if serial else K.compute_forces
        return fn(self._particle_arrays(), self._pair_arrays(), hr, self._grad, dt_incr,
                  self._par, self._chunk_arrays())

    def _eval_forces(self, dt_incr: float) -> np.ndarray:
        hr = np.ascontiguousarray(self._h @ self._flip_float)
        return self._with_threads(self._forces_kernel, hr, dt_incr)

    # ------------------------------------------------------------------ neighbour list
    def _set_pairs(self, pi, pj, psh, spring) -> None:
        """Install a pair list (sorted by ``pi``) with its springs; derived arrays follow."""
        n = self.n
        p = np.asarray(pi).shape[0]
        self._pairs, self._slot_ptr, self._slot, self._pint, self._pflt = pair_arrays(
            n, self._rad, np.asarray(pi), np.asarray(pj), np.asarray(psh))
        self._spring = np.ascontiguousarray(spring, dtype=float)
        self._slots = np.zeros((2 * p, 3))  # per-particle force/torque slots (see _kernels)
        self._slot_ptr_u = self._slot_ptr.astype(np.uint64)
        self._pair_i = self._pairs[:, 0]
        self._pair_j = self._pairs[:, 1]
        self._pair_shift = self._pairs[:, 2:]
        self._pair_chunks = np.unique(np.r_[np.arange(0, p, PAIR_CHUNK), p]).astype(np.int64)
        if self._pair_chunks.shape[0] < 2:
            self._pair_chunks = np.array([0, p], dtype=np.int64)
        self._particle_chunks = np.unique(
            np.r_[np.arange(0, n, PARTICLE_CHUNK), n]).astype(np.int64)
        self._pair_sums = np.zeros((self._pair_chunks.shape[0] - 1, K.N_PAIR_SUMS))
        self._particle_sums = np.zeros((self._particle_chunks.shape[0] - 1,
                                        K.N_PARTICLE_SUMS))
        self._net = np.zeros((n, 3))  # scratch: net force and torque per particle
        self._inv_m = 1.0 / self._mass
        self._inv_I = 1.0 / self._inertia
        self._flip_float = self._flip.astype(float)

    def _rebuild(self, initial: bool = False) -> None:
        """Re-map the cell if too skewed, wrap, sort spatially, rebuild the Verlet list and
        carry every tangential spring over (no physics is changed)."""
        n = self.n
        sh = self._pair_shift
        # 1. flip to a less skewed basis of the same lattice
        _, red = cell.reduce_basis(self._h @ self._flip, self.flip_threshold)
        if not np.array_equal(red, np.eye(2, dtype=np.int64)):
            self._flip = self._flip @ red
            sh = sh.astype(np.int64) @ _imat_inverse(red).T
            if not initial:
                self.n_flips += 1
        hr = np.ascontiguousarray(self._h @ self._flip)
        # 2. wrap into the reduced cell (the pairs' image labels follow in step 3)
        frac, images = cell.wrap_fractional(self._x, hr)
        self._x = np.ascontiguousarray(frac @ hr.T)
        # 3. spatial sort (serpentine bin order); the particle records move as whole rows
        rcut = 2.0 * self._rad.max() + self.skin
        perm = spatial_order(self._x, hr, rcut)
        oi, oj, osh = renumber_pairs(perm, self._pair_i, self._pair_j, sh, images)
        self._prt = self._prt[perm]
        for name in ("_mass", "_inertia", "_order"):
            setattr(self, name, getattr(self, name)[perm])
        # 4. new list, springs carried over
        npi, npj, npsh = build_pairs(self._x, self._rad, hr, self.skin,
                                     expected=oi.shape[0] if oi.shape[0] else None)
        nft = np.zeros(npi.shape[0])
        lost = transfer_springs(n, oi, oj, osh, self._spring, npi, npj, npsh, nft)
        self.lost_springs += int(lost)
        self._set_pairs(npi, npj, npsh, nft)
        self._x_ref = self._x.copy()
        self._h_ref_inv = np.linalg.inv(self._h)
        if not initial:
            self.n_rebuilds += 1
        if self._auto_dt:
            self._par[K.PAR_DT] = self._auto_timestep()

    # ------------------------------------------------------------------ timestep
    def critical_timestep(self) -> float:
        """Critical timestep estimate (s) from the current contacts: ``2 / sqrt(lambda_max)``
        with lambda the per-particle sum of contact ``omega^2`` (normal Hertz tangent stiffness
        on the translations, Mindlin stiffness on translations and rotations), floored by a
        contact of the two smallest particles at ``dt_floor_overlap x R_min`` overlap (the
        default 1e-3 is about the largest overlaps at 100 kPa for the method's material)."""
        hr = np.ascontiguousarray(self._h @ self._flip_float)
        lam = stiffness_rates(self._x, self._rad, self._mass, self._inertia, self._pair_i,
                              self._pair_j, self._pair_shift, hr, self._par[K.PAR_E_STAR],
                              self._par[K.PAR_G_STAR])
        return 2.0 / math.sqrt(max(lam, self._reference_rate()))

    def _reference_rate(self) -> float:
        """omega^2 bound (1/s^2) of a contact between the two smallest particles at the
        floor overlap ``dt_floor_overlap x R_min``: the floor of the estimate, which keeps a
        gas (few or no contacts) from taking steps its first collisions cannot."""
        r = float(self._rad.min())
        rho = self.material.density
        m = 4.0 / 3.0 * math.pi * r**3 * rho
        inertia = 0.4 * m * r * r
        delta = self.dt_floor_overlap * r
        s = math.sqrt(0.5 * r * delta)
        kn = 2.0 * self.material.e_star * s
        kt = 8.0 * self.material.g_star * s
        a = r - 0.5 * delta
        return kn * 2.0 / m + kt * (2.0 / m + 2.0 * a * a / inertia)

    def pwave_timestep(self) -> float:
        """The usual fixed estimate ``R_min sqrt(rho / E)`` (s) (Yade's PWaveTimeStep);
        with a safety factor 0.5 it gives 1.46e-8 s for the method's material."""
        return float(self._rad.min() * math.sqrt(self.material.density / self.material.young))

    def _check_fixed_dt(self, dt: float) -> None:
        """Refuse a fixed timestep (s) above the critical estimate: the explicit scheme is
        unstable there (overlaps grow without bound)."""
        crit = self.critical_timestep()
        if dt > crit:
            raise ConfigError(f"Simulation: dt = {dt:.4g} s exceeds the critical timestep "
                              f"estimate {crit:.4g} s of this packing; use dt <= {crit:.4g} s "
                              "or dt = None (automatic)")

    def _auto_timestep(self) -> float:
        return self.dt_safety * self.critical_timestep()

    # ------------------------------------------------------------------ seeding / checks
    def _seed_springs(self, snap: Snapshot) -> None:
        inv = np.empty(self.n, dtype=np.int64)
        inv[self._order] = np.arange(self.n)
        hr = self._h @ self._flip
        hri = np.linalg.inv(hr)
        xs = np.asarray(snap.positions)
        key = {}
        for k in range(self._pair_i.shape[0]):
            key[(int(self._pair_i[k]), int(self._pair_j[k]), int(self._pair_shift[k, 0]),
                 int(self._pair_shift[k, 1]))] = k
        for c in range(snap.contacts.shape[0]):
            i0, j0 = (int(v) for v in snap.contacts[c])
            branch = xs[j0] + snap.cell @ snap.contact_shifts[c] - xs[i0]
            i, j = int(inv[i0]), int(inv[j0])
            nn = np.rint(hri @ (branch - (self._x[j] - self._x[i]))).astype(np.int64)
            f_on_j = -np.asarray(snap.contact_forces[c], dtype=float)
            if (j < i) or (j == i and (nn[0] < 0 or (nn[0] == 0 and nn[1] < 0))):
                i, j, nn, branch, f_on_j = j, i, -nn, -branch, -f_on_j
            k = key.get((i, j, int(nn[0]), int(nn[1])))
            if k is None:
                continue
            d = float(np.hypot(*branch))
            if d <= 0:
                continue
            t = np.array([-branch[1], branch[0]]) / d
            self._spring[k] = float(f_on_j @ t)

    def _contact_measures(self, hr: np.ndarray) -> tuple:
        return contact_measures(self._x, self._rad, self._pairs, self._slot, self._spring,
                                self._slots, hr, self._par[K.PAR_E_STAR],
                                self._par[K.PAR_G_STAR], self._slot_ptr)

    def _check_overlaps(self, src: str) -> None:
        hr = np.ascontiguousarray(self._h @ self._flip_float)
        *_, maxrel = self._contact_measures(hr)
        if maxrel > MAX_INITIAL_OVERLAP:
            raise DataError(f"{src}: two particles overlap by {maxrel:.3g} of the smaller "
                            f"radius (limit {MAX_INITIAL_OVERLAP}); the packing is not a "
                            "valid DEM state")

    # ------------------------------------------------------------------ measurements
    def measure(self, rate: float | None = None, *, rattlers: bool = True) -> Measurement:
        """Measure the current state (cheap: one pass over the pairs and particles).

        rate : shear rate (1/s) for the inertial number ``I = rate d50 sqrt(rho / p)``;
            default ``|L_xy - L_yx|`` ... the current ``|L_xy|`` (simple shear).
        rattlers : with False, skip the iterative removal of rattlers (the most expensive
            part): ``Z_no_rattlers`` is then NaN and ``n_rattlers`` -1; everything else is
            the same, and :meth:`with_rattlers` completes it later.
        """
        hr = np.ascontiguousarray(self._h @ self._flip_float)
        ncont, count, en, et, mean_cf, mean_net, maxrel = self._contact_measures(hr)
        # the contact counts of this state, for with_rattlers (the state changes only by steps)
        self._counts_at = (self.step_count, count)
        if rattlers:
            z_free, n_rattlers = self._rattler_free(hr, count)
        else:
            z_free, n_rattlers = math.nan, -1
        vol = self.volume
        s = self._acc[K.ACC_SXX:K.ACC_SYY + 1].reshape(2, 2)
        sig = s / vol
        mux = self._mass * self._u[:, 0]
        muy = self._mass * self._u[:, 1]
        sxy = float(np.dot(mux, self._u[:, 1]))
        sk = np.array([[float(np.dot(mux, self._u[:, 0])), sxy],
                       [sxy, float(np.dot(muy, self._u[:, 1]))]]) / vol
        ke = 0.5 * float(np.sum(self._mass * np.sum(self._u**2, axis=1)))
        ke += 0.5 * float(np.sum(self._inertia * self._w**2))
        eel = en + et
        fr = float(self._acc[K.ACC_FRICTION])
        dd = float(self._acc[K.ACC_VISCOUS] + self._acc[K.ACC_LOCAL])
        work = float(self._acc[K.ACC_WORK])
        stress = _flip_offdiag(sig)
        p = 0.5 * (stress[0, 0] + stress[1, 1])
        if rate is None:
            rate = abs(float(self._grad[0, 1]))
        inertial = self.inertial_number(rate, p)
        return Measurement(
            time=self.time, step=self.step_count, cell=self.H, stress=stress,
            stress_tensor=sig.copy(), kinetic_stress=_flip_offdiag(sk), pressure=float(p),
            tau=float(stress[0, 1]), gamma_total=float(self._h[0, 1] / self._h[1, 1]),
            Z=2.0 * ncont / self.n, Z_no_rattlers=z_free,
            n_contacts=int(ncont), n_rattlers=n_rattlers,
            unbalanced_force=(mean_net / mean_cf if mean_cf > 0 else 0.0),
            kinetic_energy=ke, elastic_energy=eel, elastic_normal=en, elastic_tangential=et,
            dissipated_friction=fr, dissipated_damping=dd, work_on_cell=work,
            energy_residual=work - (eel + ke - self._e0) - fr - dd,
            void_ratio=cell.void_ratio(self._h, self._rad), volume=vol, thickness=self.thickness,
            max_overlap=float(maxrel), inertial_number=inertial,
            extra={"dt": self.dt, "n_pairs": self.n_pairs, "n_rebuilds": self.n_rebuilds,
                   "n_flips": self.n_flips, "kinetic_stress_tensor": sk})

    def _rattler_free(self, hr: np.ndarray, count: np.ndarray) -> tuple[float, int]:
        """(Z without rattlers, number of rattlers) from the contact counts of this state."""
        nk, ck = rattler_free(self._x, self._rad, self._pair_i, self._pair_j, self._pair_shift,
                              hr, count, 2)
        return (2.0 * ck / nk if nk > 0 else 0.0), int(self.n - nk)

    def with_rattlers(self, m: Measurement) -> Measurement:
        """``m``, a :meth:`measure` of the current state, with the rattler-free coordination
        filled in (the same values as ``measure(rattlers=True)``); the contact counts of the
        measurement are reused when no step was taken since. ``m`` itself if complete."""
        if m.n_rattlers >= 0:
            return m
        if m.step != self.step_count:
            raise ValueError(f"Simulation.with_rattlers: the measurement is of step {m.step}, "
                             f"the state of step {self.step_count}")
        hr = np.ascontiguousarray(self._h @ self._flip_float)
        step, count = getattr(self, "_counts_at", (None, None))
        if step != self.step_count:
            count = self._contact_measures(hr)[1]
        z_free, n_rattlers = self._rattler_free(hr, count)
        return replace(m, Z_no_rattlers=z_free, n_rattlers=n_rattlers)

    def inertial_number(self, rate: float, pressure: float | None = None) -> float:
        """Inertial number (:func:`voidfabric.cell.inertial_number`) at shear rate ``rate``
        (1/s) and pressure p (Pa; default the current mean contact stress), with this
        packing's d50 (:func:`voidfabric.cell.d50`)."""
        if pressure is None:
            sig = self._acc[K.ACC_SXX:K.ACC_SYY + 1].reshape(2, 2) / self.volume
            pressure = 0.5 * float(sig[0, 0] + sig[1, 1])
        d50 = getattr(self, "_d50", None)
        if d50 is None:  # the radii never change (only their order, at rebuilds)
            d50 = self._d50 = cell.d50(self._rad)
        return cell.inertial_number(rate, d50, self.material.density, pressure)

    @property
    def positions(self) -> np.ndarray:
        """Positions (N, 2) in input order (m), wrapped into the reduced cell at the last
        rebuild (not necessarily inside it now)."""
        out = np.empty_like(self._x)
        out[self._order] = self._x
        return out

    @property
    def radii(self) -> np.ndarray:
        out = np.empty_like(self._rad)
        out[self._order] = self._rad
        return out

    @property
    def velocities(self) -> np.ndarray:
        """Fluctuating velocities u (N, 2) in input order (m/s)."""
        out = np.empty_like(self._u)
        out[self._order] = self._u
        return out

    @property
    def angular_velocities(self) -> np.ndarray:
        out = np.empty_like(self._w)
        out[self._order] = self._w
        return out

    def net_forces(self) -> np.ndarray:
        """Net contact force on each particle (N, 2) in input order (N)."""
        f = np.zeros((self.n, 2))
        fj = self._pair_forces()
        np.add.at(f, self._pair_i, -fj)
        np.add.at(f, self._pair_j, fj)
        out = np.empty_like(f)
        out[self._order] = f
        return out

    # ------------------------------------------------------------------ snapshot & state
    def _pair_forces(self) -> np.ndarray:
        """Force on j from i of every pair (P, 2) in N (zero out of contact)."""
        return self._slots[self._slot[:, 1], :2]

    def contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Current contacts in input numbering and the *reduced* cell's image labels:
        ``(pairs (M,2), shifts (M,2), forces on i from j (M,2) in N, overlaps (M,) in m)``."""
        hr = self._h @ self._flip_float
        br = (self._x[self._pair_j] + self._pair_shift @ hr.T - self._x[self._pair_i])
        d = np.hypot(br[:, 0], br[:, 1])
        ov = self._rad[self._pair_i] + self._rad[self._pair_j] - d
        sel = ov > 0
        pairs = np.c_[self._order[self._pair_i[sel]], self._order[self._pair_j[sel]]]
        forces = -self._pair_forces()[sel]
        return pairs, self._pair_shift[sel].astype(np.int64), forces, ov[sel]

    def to_snapshot(self, reduced: bool = False, source: str = "voidfabric.dem", *,
                    contacts: bool = True) -> Snapshot:
        """The current state as a :class:`Snapshot` in input order.

        The cell is the physical H (``reduced=False``) or the re-mapped one. Velocities are
        the full velocities ``u + L x`` at the wrapped positions (m/s); contacts, their image
        shifts (for the returned cell) and forces on i from j (N) are included, unless
        ``contacts=False``: then only the geometry (positions, radii, cell, thickness and the
        metadata), all a fabric description needs, at a fraction of the cost.
        """
        mm = self._flip if reduced else np.eye(2, dtype=np.int64)
        box = self._h @ mm
        xw, ai = cell.wrap(self.positions, box)
        if not contacts:
            meta = {"time": self.time, "step": self.step_count, "dt": self.dt,
                    "gamma_total": float(self._h[0, 1] / self._h[1, 1])}
            return Snapshot(box, xw, self.radii, thickness=self.thickness, metadata=meta,
                            source=source, wrap=False)
        pairs, sh_red, forces, _ = self.contacts()
        # branch = x_j + hr n - x_i = xw_j + cell (n_c) - xw_i with n_c = (mm^-1 M) n + a_j - a_i
        conv = _imat_inverse(mm) @ self._flip
        sh = sh_red @ conv.T + ai[pairs[:, 1]] - ai[pairs[:, 0]]
        v = self.velocities + xw @ self._grad.T
        meta = {"time": self.time, "step": self.step_count, "L": self._grad.tolist(),
                "material": self.material.to_dict(), "dt": self.dt,
                "gamma_total": float(self._h[0, 1] / self._h[1, 1])}
        return Snapshot(box, xw, self.radii, velocities=v, angular_velocities=self.
                        angular_velocities, contacts=pairs, contact_shifts=sh,
                        contact_forces=forces, thickness=self.thickness, metadata=meta,
                        source=source, wrap=False)

    _STATE_ARRAYS = ("_order", "_x", "_rad", "_mass", "_inertia", "_u", "_w", "_h", "_flip",
                     "_grad", "_par", "_acc", "_x_ref", "_h_ref_inv", "_pairs", "_spring",
                     "_slots")

    def get_state(self) -> dict:
        """Everything needed for a bit-exact continuation, as plain data: numpy arrays of
        numbers, Python numbers, bools and a dict of floats (no objects; the run store writes
        it without pickle)."""
        st = {name.lstrip("_"): getattr(self, name).copy() for name in self._STATE_ARRAYS}
        st.update(version=STATE_VERSION, material=self.material.to_dict(),
                  auto_dt=bool(self._auto_dt), dt_safety=float(self.dt_safety),
                  dt_floor_overlap=float(self.dt_floor_overlap),
                  flip_threshold=float(self.flip_threshold), n_rebuilds=int(self.n_rebuilds),
                  n_flips=int(self.n_flips), lost_springs=int(self.lost_springs),
                  e0=float(self._e0), phase=int(self._phase), slot_order=SLOT_ORDER)
        return st

    @classmethod
    def from_state(cls, state: dict, threads: int | None = None) -> Simulation:
        """Rebuild a simulation from :meth:`get_state` output; continues bit for bit."""
        if int(state.get("version", -1)) != STATE_VERSION:
            raise DataError(f"Simulation.from_state: state version {state.get('version')!r} "
                            f"is not {STATE_VERSION}")
        if state.get("slot_order") != SLOT_ORDER:
            raise DataError(f"Simulation.from_state: slot_order {state.get('slot_order')!r} "
                            f"is not {SLOT_ORDER!r} (a state of another engine layout): "
                            "prepare the sample again")
        if "dt_floor_overlap" not in state:
            raise DataError("Simulation.from_state: no dt_floor_overlap (a state of another "
                            "engine layout): prepare the sample again")
        self = cls.__new__(cls)
        self.material = Material(**state["material"])
        self.threads = threads
        self._check_threads()
        for name in cls._STATE_ARRAYS:
            setattr(self, name, np.array(state[name.lstrip("_")]).copy())
        self._auto_dt = bool(state["auto_dt"])
        self.dt_safety = float(state["dt_safety"])
        self.dt_floor_overlap = float(state["dt_floor_overlap"])
        self.flip_threshold = float(state["flip_threshold"])
        self.n_rebuilds = int(state["n_rebuilds"])
        self.n_flips = int(state["n_flips"])
        self.lost_springs = int(state["lost_springs"])
        self._e0 = float(state["e0"])
        self._phase = int(state["phase"])
        slots = self._slots
        pairs = self._pairs
        self._set_pairs(pairs[:, 0], pairs[:, 1], pairs[:, 2:], self._spring)
        self._slots = slots
        return self
