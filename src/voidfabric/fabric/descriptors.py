"""Exact particle-void descriptors of a radical tessellation (METHOD.md section 3).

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
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _kernels as K
from .tessellation import Tessellation, _tessellate_snapshot, as_snapshot

__all__ = ["Description", "GammaFit", "OrientationHistogram", "describe", "describe_tessellation",
           "r_theta", "cell_moments", "packing_orientation"]

DEGENERATE_S2 = 1e-12  # |S2| <= DEGENERATE_S2 * S0: theta_d undefined
ANGLE_TOL = 1e-9  # Theta_d within this (rad) of 0, pi/2 or pi counts as on it


@dataclass(frozen=True)
class GammaFit:
    """Maximum-likelihood gamma fit of x = e_d / E_d (location fixed at 0).

    P(x | a, b) = x^(a-1) exp(-x/b) / (b^a Gamma(a)); ``ks_statistic`` and ``ks_pvalue`` are the
    Kolmogorov-Smirnov test of the sample against the fitted law; ``n`` the sample size (particles
    with e_d > 0). All dimensionless; NaN when fewer than two positive distinct values exist.
    """

    a: float
    b: float
    ks_statistic: float
    ks_pvalue: float
    n: int


@dataclass(frozen=True, eq=False)
class OrientationHistogram:
    """Histogram of theta_d over [0, pi) (rad) and its second-harmonic fit.

    ``density`` is normalised like f(theta) = 1/(2 pi) [1 + A cos 2(theta - Theta)] on the full
    circle (theta_d and theta_d + pi), i.e. it integrates to 1/2 over [0, pi). ``A_fit`` (signed
    like A_d) and ``Theta_fit`` (rad, [0, pi)) are the least-squares fit of that form to the bins.
    """

    edges: np.ndarray
    density: np.ndarray
    A_fit: float
    Theta_fit: float


def cell_moments(t: Tessellation) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact (area, S0, S2, p_min) of every cell; lengths in m, areas, S0, |S2| in m^2."""
    n = t.n
    area = np.empty(n)
    s0 = np.empty(n)
    s2r = np.empty(n)
    s2i = np.empty(n)
    pmin = np.empty(n)
    K.descriptors_kernel(t.local, t.offsets, area, s0, s2r, s2i, pmin)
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
    ``cell_area`` (m^2), ``S0`` (m^2), ``S2`` (complex, m^2). Packing: ``E_d``, ``A_d`` (signed),
    ``abs_A_d``, ``Theta_d`` (rad in [0, pi) or NaN), ``fabric_tensor`` F (2x2), ``a_tensor``
    a = 4 (F - I/2) (F = I/2, a = 0 when no particle has a defined theta_d), ``void_ratio``
    (cell area - disk area) / disk area, ``e_L_mean``, ``e_L_std``; ``tessellation``;
    ``timings`` (s: tessellation, descriptors).
    """

    tessellation: Tessellation
    e_d: np.ndarray
    theta_d: np.ndarray
    e_L: np.ndarray
    cell_area: np.ndarray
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
        """Gamma fit (MLE, loc = 0) of x = e_d / E_d with a KS goodness-of-fit test."""
        from scipy import stats

        if not self.E_d > 0:
            return GammaFit(math.nan, math.nan, math.nan, math.nan, 0)
        x = self.e_d / self.E_d
        x = x[x > 0]
        if x.size < 2 or np.ptp(x) <= 1e-12 * x.max():
            return GammaFit(math.nan, math.nan, math.nan, math.nan, int(x.size))
        a, _, b = stats.gamma.fit(x, floc=0.0)
        ks = stats.kstest(x, "gamma", args=(a, 0.0, b))
        return GammaFit(float(a), float(b), float(ks.statistic), float(ks.pvalue), int(x.size))

    def orientation_histogram(self, bins: int = 18) -> OrientationHistogram:
        """Histogram of theta_d on [0, pi) with ``bins`` bins and its second-harmonic fit."""
        edges = np.linspace(0.0, math.pi, bins + 1)
        th = self.theta_d[np.isfinite(self.theta_d)]
        if th.size == 0:
            return OrientationHistogram(edges, np.zeros(bins), 0.0, math.nan)
        counts, _ = np.histogram(th, bins=edges)
        width = edges[1] - edges[0]
        density = counts / (2.0 * th.size * width)
        mid = 0.5 * (edges[:-1] + edges[1:])
        design = np.column_stack([np.cos(2 * mid), np.sin(2 * mid)])
        coef, *_ = np.linalg.lstsq(design, 2 * math.pi * density - 1.0, rcond=None)
        abs_a = float(math.hypot(*coef))
        theta = 0.5 * math.atan2(coef[1], coef[0])
        if theta < 0:
            theta += math.pi
        signed, theta = _signed(abs_a, theta) if abs_a > 0 else (0.0, math.nan)
        return OrientationHistogram(edges, density, signed, theta)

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
        method; per particle (input order):
        e_d, theta_d, e_L, cell_area."""

        def num(v: float) -> float | None:
            v = float(v)
            return v if math.isfinite(v) else None

        def arr(a: np.ndarray) -> list:
            return [num(v) for v in np.asarray(a, dtype=float).ravel()]

        out: dict[str, Any] = {
            "n_particles": self.n,
            "void_ratio": num(self.void_ratio),
            "E_d": num(self.E_d),
            "A_d": num(self.A_d),
            "abs_A_d": num(self.abs_A_d),
            "Theta_d": num(self.Theta_d),
            "fabric_tensor": [arr(row) for row in self.fabric_tensor],
            "a_tensor": [arr(row) for row in self.a_tensor],
            "e_L_mean": num(self.e_L_mean),
            "e_L_std": num(self.e_L_std),
            "e_L_quantiles": dict(zip(["5", "25", "50", "75", "95"],
                                      arr(np.percentile(self.e_L, [5, 25, 50, 75, 95])),
                                      strict=True)),
            "method": self.tessellation.method,
        }
        if per_particle:
            out["e_d"] = arr(self.e_d)
            out["theta_d"] = arr(self.theta_d)
            out["e_L"] = arr(self.e_L)
            out["cell_area"] = arr(self.cell_area)
        return out


def describe_tessellation(t: Tessellation) -> Description:
    """Descriptors of an existing tessellation (see :func:`describe`)."""
    t0 = time.perf_counter()
    area, s0, s2, _ = cell_moments(t)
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
    cell_area = float(np.linalg.det(t.cell))
    solid = float(disk.sum())
    dt = time.perf_counter() - t0
    return Description(
        tessellation=t, e_d=e_d, theta_d=theta, e_L=e_l, cell_area=area, S0=s0, S2=s2,
        E_d=float(e_d.mean()), A_d=float(a_d), abs_A_d=float(abs_a), Theta_d=float(big_theta),
        fabric_tensor=f, a_tensor=a, void_ratio=(cell_area - solid) / solid,
        e_L_mean=float(e_l.mean()), e_L_std=float(e_l.std()), timings={"descriptors": dt})


def describe(positions, radii=None, cell=None, method: str = "fast") -> Description:
    """Particle-void descriptors of a periodic 2D packing.

    Parameters
    ----------
    positions : (N, 2) centres (m), or a :class:`~voidfabric.snapshot.Snapshot` (then omit
        ``radii`` and ``cell``). Centres outside the cell are wrapped into it.
    radii : (N,) radii (m), > 0.
    cell : (2, 2) cell matrix H (m), columns = lattice vectors, det H > 0.
    method : "fast" (compiled kernel, default) or "qhull" (scipy reference route).

    Returns
    -------
    Description
        Per-particle arrays in input order and the packing descriptors.

    Raises
    ------
    DataError
        Invalid input, or a particle centre outside its own power cell (named in the message).
    """
    snap = as_snapshot(positions, radii, cell, source="describe")
    t0 = time.perf_counter()
    t = _tessellate_snapshot(snap, method)
    t1 = time.perf_counter()
    d = describe_tessellation(t)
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
