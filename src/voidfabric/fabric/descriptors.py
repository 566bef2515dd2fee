"""Exact particle-void descriptors of a radical tessellation (docs/explanation/method.md).

Per particle (input order): S0 = closed-integral of R_c^2 dtheta = 2 A_cell and
S2 = closed-integral of R_c^2 e^{2i theta} dtheta, exactly from the polygon edges; e_d = 2|S2|/S0,
theta_d = arg(S2)/2 in [0, pi) (where |S2| <= 1e-12 S0, e_d is zero to rounding: reported
as 0, and theta_d as NaN), e_L = A_cell / (pi R^2) - 1.
Packing: E_d = mean e_d; orientation fabric F = mean n n^T over particles with a defined
theta_d, a = 4 (F - I/2); |A_d| = 2 |mean e^{2i theta_d}|, Theta_d = arg(mean e^{2i theta_d})/2 in
[0, pi); A_d = +|A_d| for Theta_d in [0, pi/2] (0 and pi/2 to rounding included), -|A_d| for
Theta_d in (pi/2, pi); where no theta_d is defined, A_d = 0 and Theta_d = NaN.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .._json import to_plain
from ..cell import void_ratio
from . import _kernels as K
from .tessellation import (
    Tessellation,
    _on_threads,
    _tessellate_snapshot,
    _thread_count,
    as_snapshot,
)

if TYPE_CHECKING:
    from ..snapshot import Snapshot

__all__ = ["Description", "GammaFit", "OrientationHistogram", "describe", "describe_snapshot",
           "describe_tessellation", "r_theta", "cell_moments", "packing_orientation", "fit_gamma",
           "orientation_histogram"]

DEGENERATE_S2 = 1e-12  # |S2| <= DEGENERATE_S2 * S0: theta_d undefined
ANGLE_TOL = 1e-9  # Theta_d within this (rad) of 0, pi/2 or pi counts as on it


@dataclass(frozen=True)
class GammaFit:
    """Maximum-likelihood gamma fit of x = e_d / E_d with the location fixed at 0
    (docs/explanation/method.md).

    P(x | a, b) = x^(a-1) exp(-x/b) / (b^a Gamma(a)): shape ``a``, scale ``b``;
    ``ks_statistic`` and ``ks_pvalue`` are the Kolmogorov-Smirnov test of the sample against the
    fitted law; ``n`` the sample size (particles with e_d > 0). All dimensionless; NaN when
    fewer than two distinct positive values exist.
    """

    a: float
    b: float
    ks_statistic: float
    ks_pvalue: float
    n: int

    def pdf(self, x: np.ndarray) -> np.ndarray:
        """The fitted density P(x | a, b) at ``x``."""
        from scipy import stats

        return stats.gamma.pdf(x, self.a, loc=0.0, scale=self.b)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict (NaN as None)."""
        return to_plain(asdict(self))


def fit_gamma(e_d: np.ndarray) -> GammaFit:
    """Gamma fit (MLE, location 0) of x = e_d / E_d, E_d the mean of the finite ``e_d``.

    Zero values (cells with no second harmonic) are left out of the fit: the gamma
    log-likelihood is undefined there.
    """
    from scipy import stats

    e = np.asarray(e_d, dtype=float)
    e = e[np.isfinite(e)]
    mean = float(e.mean()) if e.size else math.nan
    if not mean > 0:
        return GammaFit(math.nan, math.nan, math.nan, math.nan, 0)
    x = e / mean
    x = x[x > 0]
    if x.size < 2 or np.ptp(x) <= 1e-12 * x.max():
        return GammaFit(math.nan, math.nan, math.nan, math.nan, int(x.size))
    a, _, b = stats.gamma.fit(x, floc=0.0)
    ks = stats.kstest(x, "gamma", args=(a, 0.0, b))
    return GammaFit(float(a), float(b), float(ks.statistic), float(ks.pvalue), int(x.size))


@dataclass(frozen=True, eq=False)
class OrientationHistogram:
    """f(theta_d): a histogram of theta_d over [0, pi) and the method's second-harmonic law.

    ``edges`` (rad) and ``density`` (1/rad), normalised like f(theta) = 1/(2 pi) [1 + |A_d|
    cos 2(theta - Theta_d)] on the full circle (theta_d and theta_d + pi), so it integrates to
    1/2 over [0, pi). ``A_d`` (signed), ``abs_A_d`` and ``Theta_d`` (rad, [0, pi) or NaN) come
    from the mean of e^{2 i theta_d} (see :func:`packing_orientation`), not from the bins;
    ``n`` particles have a defined theta_d.
    """

    edges: np.ndarray
    density: np.ndarray
    A_d: float
    abs_A_d: float
    Theta_d: float
    n: int

    def law(self, theta: np.ndarray) -> np.ndarray:
        """1/(2 pi) [1 + |A_d| cos 2(theta - Theta_d)] at ``theta`` (rad), in 1/rad."""
        theta = np.asarray(theta, dtype=float)
        if not math.isfinite(self.Theta_d):
            return np.full(theta.shape, 1.0 / (2.0 * math.pi))
        return (1.0 + self.abs_A_d * np.cos(2.0 * (theta - self.Theta_d))) / (2.0 * math.pi)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict (NaN as None)."""
        return to_plain({"edges": self.edges, "density": self.density, "A_d": self.A_d,
                         "abs_A_d": self.abs_A_d, "Theta_d": self.Theta_d, "n": self.n})


def orientation_histogram(theta_d: np.ndarray, bins: int = 18) -> OrientationHistogram:
    """f(theta_d) of per-particle orientations ``theta_d`` (rad; NaN = undefined, left out)
    with ``bins`` equal bins on [0, pi)."""
    th = np.asarray(theta_d, dtype=float)
    th = np.mod(th[np.isfinite(th)], math.pi)
    edges = np.linspace(0.0, math.pi, bins + 1)
    counts, _ = np.histogram(th, bins=edges)
    density = counts / (2.0 * max(th.size, 1) * np.diff(edges))
    a_d, abs_a, theta, _, _ = packing_orientation(th)
    return OrientationHistogram(edges, density, a_d, abs_a, theta, int(th.size))


def cell_moments(t: Tessellation, threads: int | None = 1
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact (area, S0, S2, p_min) of every cell; lengths in m, areas, S0, |S2| in m^2.
    ``threads`` as for :func:`describe` (the same bits for any count)."""
    n = t.n
    area = np.empty(n)
    s0 = np.empty(n)
    s2r = np.empty(n)
    s2i = np.empty(n)
    pmin = np.empty(n)
    _on_threads(_thread_count(threads, n), K.descriptors_kernel, K.descriptors_kernel_parallel,
                t.local, t.offsets, area, s0, s2r, s2i, pmin)
    return area, s0, s2r + 1j * s2i, pmin


def _signed(abs_a: float, theta: float) -> tuple[float, float]:
    """Apply the sign convention of A_d; snaps Theta to 0 / pi/2 when within ANGLE_TOL."""
    if not math.isfinite(theta):
        return 0.0, math.nan
    if abs(theta - math.pi) <= ANGLE_TOL or theta >= math.pi:
        theta = 0.0
    if abs(theta) <= ANGLE_TOL:
        return abs_a, theta
    if abs(theta - math.pi / 2) <= ANGLE_TOL:
        return abs_a, theta
    return (abs_a if theta < math.pi / 2 else -abs_a), theta


def packing_orientation(theta_d: np.ndarray) -> tuple[float, float, float, np.ndarray, np.ndarray]:
    """(A_d, |A_d|, Theta_d, F, a) from per-particle orientations (rad, NaN = undefined)."""
    th = np.asarray(theta_d, dtype=float)
    th = th[np.isfinite(th)]
    return _orientation(np.cos(2 * th), np.sin(2 * th))


def _orientation(c2: np.ndarray, s2: np.ndarray):
    """(A_d, |A_d|, Theta_d, F, a) from cos 2 theta_d and sin 2 theta_d of the particles with a
    defined orientation: n n^T = [[1 + c2, s2], [s2, 1 - c2]] / 2, no trigonometry needed."""
    if c2.size == 0:
        # no defined orientation: isotropic by convention (A_d = 0)
        return 0.0, 0.0, math.nan, 0.5 * np.eye(2), np.zeros((2, 2))
    mc = float(np.mean(c2))
    ms = float(np.mean(s2))
    f = 0.5 * np.array([[1.0 + mc, ms], [ms, 1.0 - mc]])
    a = 4.0 * (f - 0.5 * np.eye(2))
    abs_a = 2.0 * math.hypot(mc, ms)
    if abs_a == 0.0:
        return 0.0, 0.0, math.nan, f, a
    theta = 0.5 * math.atan2(ms, mc)
    if theta < 0:
        theta += math.pi
    signed, theta = _signed(abs_a, theta)
    return signed, abs_a, theta, f, a


@dataclass(frozen=True, eq=False)
class Description:
    """Particle-void descriptors of one packing (SI units; angles in rad).

    Per particle, input order, shape (N,): ``e_d``, ``theta_d`` (NaN where undefined), ``e_L``,
    ``cell_areas`` (m^2, the area of each particle's cell), ``S0`` (m^2), ``S2`` (complex,
    m^2). Packing: ``E_d``, ``A_d`` (signed),
    ``abs_A_d``, ``Theta_d`` (rad in [0, pi) or NaN), ``fabric_tensor`` F (2x2), ``a_tensor``
    a = 4 (F - I/2) (F = I/2, a = 0 when no particle has a defined theta_d), ``void_ratio``
    (cell area - disk area) / disk area, ``e_L_mean``, ``e_L_std``; ``tessellation``;
    ``timings`` (s: tessellation, descriptors).
    """

    tessellation: Tessellation
    e_d: np.ndarray
    theta_d: np.ndarray
    e_L: np.ndarray
    cell_areas: np.ndarray
    S0: np.ndarray
    S2: np.ndarray
    E_d: float
    A_d: float
    abs_A_d: float
    Theta_d: float
    fabric_tensor: np.ndarray
    a_tensor: np.ndarray
    void_ratio: float
    e_L_mean: float
    e_L_std: float
    timings: dict = field(default_factory=dict, repr=False)

    @property
    def n(self) -> int:
        """Number of particles."""
        return int(self.e_d.shape[0])

    def gamma_fit(self) -> GammaFit:
        """Gamma fit (MLE, location 0) of x = e_d / E_d, see :func:`fit_gamma`."""
        return fit_gamma(self.e_d)

    def orientation_histogram(self, bins: int = 18) -> OrientationHistogram:
        """f(theta_d) with ``bins`` bins on [0, pi), see :func:`orientation_histogram`."""
        return orientation_histogram(self.theta_d, bins)

    def e_L_histogram(self, bins: int = 30) -> tuple[np.ndarray, np.ndarray]:
        """Distribution of the local void ratio: (edges, probability density) over ``bins``
        equal bins spanning the observed range of e_L (dimensionless)."""
        lo, hi = float(self.e_L.min()), float(self.e_L.max())
        if hi <= lo:
            hi = lo + max(abs(lo), 1.0) * 1e-9
        density, edges = np.histogram(self.e_L, bins=bins, range=(lo, hi), density=True)
        return edges, density

    def to_dict(self, per_particle: bool = True) -> dict[str, Any]:
        """JSON-able dict (NaN -> None). Packing keys: n_particles, void_ratio, E_d, A_d, abs_A_d,
        Theta_d, fabric_tensor, a_tensor, e_L_mean, e_L_std, e_L_quantiles (percent -> value),
        method; per particle (input order): e_d, theta_d, e_L, cell_areas."""
        out: dict[str, Any] = {
            "n_particles": self.n,
            "void_ratio": self.void_ratio,
            "E_d": self.E_d,
            "A_d": self.A_d,
            "abs_A_d": self.abs_A_d,
            "Theta_d": self.Theta_d,
            "fabric_tensor": self.fabric_tensor,
            "a_tensor": self.a_tensor,
            "e_L_mean": self.e_L_mean,
            "e_L_std": self.e_L_std,
            "e_L_quantiles": dict(zip(["5", "25", "50", "75", "95"],
                                      np.percentile(self.e_L, [5, 25, 50, 75, 95]), strict=True)),
            "method": self.tessellation.method,
        }
        if per_particle:
            out.update(e_d=self.e_d, theta_d=self.theta_d, e_L=self.e_L,
                       cell_areas=self.cell_areas)
        return to_plain(out)


def describe_tessellation(t: Tessellation, threads: int | None = 1) -> Description:
    """Descriptors of an existing tessellation (see :func:`describe`; ``threads`` as there)."""
    t0 = time.perf_counter()
    area, s0, s2, _ = cell_moments(t, threads)
    abs_s2 = np.abs(s2)
    defined = abs_s2 > DEGENERATE_S2 * s0
    # zero to rounding (|S2| <= 1e-12 S0): reported as exactly 0, theta_d undefined
    e_d = np.where(defined, 2.0 * abs_s2 / s0, 0.0)
    theta = np.full(t.n, np.nan)
    theta[defined] = np.mod(0.5 * np.angle(s2[defined]), np.pi)
    theta[theta >= np.pi] = 0.0
    disk = np.pi * t.radii**2
    e_l = area / disk - 1.0
    unit = s2[defined] / abs_s2[defined]  # e^{2i theta_d}
    a_d, abs_a, big_theta, f, a = _orientation(unit.real, unit.imag)
    dt = time.perf_counter() - t0
    return Description(
        tessellation=t, e_d=e_d, theta_d=theta, e_L=e_l, cell_areas=area, S0=s0, S2=s2,
        E_d=float(e_d.mean()), A_d=float(a_d), abs_A_d=float(abs_a), Theta_d=float(big_theta),
        fabric_tensor=f, a_tensor=a, void_ratio=void_ratio(t.cell, t.radii),
        e_L_mean=float(e_l.mean()), e_L_std=float(e_l.std()), timings={"descriptors": dt})


def describe(positions, radii=None, cell=None, method: str = "fast", *,
             plane: str | None = None, check: bool = True, threads: int | None = None
             ) -> Description:
    """Particle-void descriptors of a periodic 2D packing.

    Parameters
    ----------
    positions : (N, 2) centres (m), (N, 3) centres with a constant third coordinate (any
        third coordinate with ``plane``), or a :class:`~voidfabric.snapshot.Snapshot` (then
        omit ``radii`` and ``cell``). Centres outside the cell are wrapped into it.
    radii : (N,) radii (m), > 0.
    cell : the cell (m): a 2x2 matrix H (columns = lattice vectors, det H > 0), a 3x3 matrix
        (Yade ``hSize``, freud ``to_matrix()``), 4 numbers h11 h12 h21 h22, LAMMPS bounds
        ``{"xlo":..., "xhi":..., "ylo":..., "yhi":..., "xy":...}``, or a freud ``Box``
        (see :mod:`voidfabric.boxes`).
    method : "fast" (compiled kernel, default) or "qhull" (scipy reference route).
    plane : "xy", "xz" or "yz": the plane of (N, 3) positions and of a 3x3 cell to analyse.
    check : refuse implausible packings (see :mod:`voidfabric.fabric.plausibility`).
    threads : threads of the fast tessellation (default None: one below 25,000 particles per
        thread, else the CPUs this process may use); the result is the same, bit for bit,
        for every count.

    Returns
    -------
    Description
        Per-particle arrays in input order and the packing descriptors.

    Raises
    ------
    DataError
        Invalid input, an implausible packing (overlaps beyond 20 % of the smaller radius,
        coincident centres, radii larger than the cell: the message names the pair), or a
        particle centre outside its own power cell (named in the message).
    """
    snap = as_snapshot(positions, radii, cell, source="describe", plane=plane)
    return describe_snapshot(snap, method=method, check=check, threads=threads)


def describe_snapshot(snap: Snapshot, *, method: str = "fast", check: bool = True,
                      reuse: dict | None = None, threads: int | None = 1) -> Description:
    """:func:`describe` of a :class:`~voidfabric.snapshot.Snapshot` (already validated: its
    own checks ran when it was made), for callers that describe many frames.

    ``reuse``: a dict the fast tessellation keeps its scratch arrays in from call to call (the
    result's tessellation then lives only until the next call with the same dict); ``threads``
    as for :func:`describe` (default 1: frame-level callers parallelise over frames)."""
    from ..errors import DataError
    from . import plausibility as P

    src = snap.source
    # ids only name particles in messages: indexed as given (a list or an array), not copied
    ids = snap.metadata.get("ids") if isinstance(snap.metadata, dict) else None
    if check:
        P.check_before(snap.positions, snap.radii, snap.cell, src, ids)
    t0 = time.perf_counter()
    try:
        t = _tessellate_snapshot(snap, method, reuse, threads)
    except DataError:
        if check:  # a clearer cause (overlap, diameters given as radii) where there is one
            P.diagnose(snap.positions, snap.radii, snap.cell, src, ids)
        raise
    t1 = time.perf_counter()
    if check:
        P.check_overlaps(t, src, ids)
    d = describe_tessellation(t, threads)
    d.timings["tessellation"] = t1 - t0
    return d


def r_theta(t: Tessellation, i: int, theta) -> np.ndarray:
    """Exact r(theta) = R_c(theta) / R_p of particle ``i``: the distance from its centre to its
    cell boundary in direction ``theta`` (rad, scalar or array) over its radius.

    For a convex cell containing its centre, R_c(theta) is the smallest p_k / (n_k . u) over the
    edges k with n_k . u > 0 (outward normal n_k, distance p_k, u = (cos theta, sin theta)).
    """
    loc = t.local_polygon(i)
    nxt = np.roll(loc, -1, axis=0)
    e = nxt - loc
    ln = np.hypot(e[:, 0], e[:, 1])
    nrm = np.column_stack([e[:, 1] / ln, -e[:, 0] / ln])
    p = (loc * nrm).sum(axis=1)
    th = np.asarray(theta, dtype=float)
    u = np.stack([np.cos(th), np.sin(th)], axis=-1)
    cosv = u @ nrm.T
    with np.errstate(divide="ignore", invalid="ignore"):
        rc = np.where(cosv > 0, p / cosv, np.inf)
    return rc.min(axis=-1) / t.radii[i]
