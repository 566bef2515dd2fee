"""r(theta) and S2 against the independent ray casting of fabric_raycast.py."""

import math

import numpy as np
import pytest
from fabric_helpers import packing
from fabric_raycast import ray_cast

from voidfabric.fabric import describe, r_theta

# the largest deviation seen is printed with -s (for the report)
MAX_DEV: dict = {}


@pytest.mark.parametrize("overlap", [0.0, 0.15])
@pytest.mark.parametrize("gamma", [0.0, 0.7, -2.3])
def test_r_theta_matches_ray_casting(gamma, overlap):
    pos, r, cell = packing(gamma, overlap, seed=11)
    d = describe(pos, r, cell)
    t = d.tessellation
    theta = np.linspace(0, 2 * math.pi, 48, endpoint=False) + 0.0123
    worst = 0.0
    for i in range(0, t.n, 2):
        rc = ray_cast(t.positions, t.radii, cell, i, theta, t_max=2e-3)
        exact = r_theta(t, i, theta) * r[i]
        dev = np.max(np.abs(exact - rc) / rc)
        worst = max(worst, dev)
        # ... and at the vertex directions r_theta is the vertex distance
        loc = t.local_polygon(i)
        ang = np.arctan2(loc[:, 1], loc[:, 0])
        np.testing.assert_allclose(r_theta(t, i, ang) * r[i], np.hypot(*loc.T), rtol=1e-12)
    MAX_DEV[(gamma, overlap)] = worst
    print(f"max relative deviation r(theta) vs ray casting, gamma={gamma}: {worst:.3g}")
    assert worst < 1e-6


@pytest.mark.parametrize("gamma", [0.0, -2.3])
def test_s2_closed_form_matches_quadrature_of_ray_cast(gamma):
    pos, r, cell = packing(gamma, 0.1, seed=12)
    d = describe(pos, r, cell)
    t = d.tessellation
    m = 2048
    theta = (np.arange(m) + 0.5) * (2 * math.pi / m)
    for i in (0, 23):
        rc = ray_cast(t.positions, t.radii, cell, i, theta, t_max=2e-3, iterations=44)
        s0 = np.sum(rc**2) * (2 * math.pi / m)
        s2 = np.sum(rc**2 * np.exp(2j * theta)) * (2 * math.pi / m)
        # midpoint rule on a piecewise smooth integrand: error ~ h^2 per kink
        print(f"quadrature vs closed form: S0 {abs(s0 - d.S0[i]) / d.S0[i]:.2g},"
              f" S2 {abs(s2 - d.S2[i]) / d.S0[i]:.2g}")
        assert abs(s0 - d.S0[i]) < 1e-5 * d.S0[i]
        assert abs(s2 - d.S2[i]) < 1e-5 * d.S0[i]
        assert abs(2 * abs(s2) / s0 - d.e_d[i]) < 2e-5
