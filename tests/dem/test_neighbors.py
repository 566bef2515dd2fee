"""The Verlet list never misses a pair: cell lists against brute force at random shears,
through cell re-mapping ("flips") and inside running simulations."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from voidfabric.cell import reduce_basis, wrap
from voidfabric.dem import Material, Simulation
from voidfabric.dem.neighbors import brute_force_pairs, build_pairs

from .conftest import load_dense200


def _keyset(pi, pj, psh):
    return {(int(a), int(b), int(c), int(d)) for a, b, (c, d) in zip(pi, pj, psh, strict=True)}


def _undirected(pi, pj, psh):
    """The pairs as a set in which (i, j, n) and (j, i, -n), the same contact seen from its
    other particle, are one key: the lower index first (for i == j, the image n >= -n)."""
    out = set()
    for a, b, (c, d) in zip(pi, pj, psh, strict=True):
        key, flip = (int(a), int(b), int(c), int(d)), (int(b), int(a), -int(c), -int(d))
        out.add(min(key, flip))
    return out


@settings(max_examples=25, deadline=None)
@given(shear=st.floats(-3.0, 3.0), stretch=st.floats(0.6, 1.6), skin=st.floats(1e-5, 4e-4),
       seed=st.integers(0, 2**16))
def test_cell_lists_equal_brute_force_at_random_shear(shear, stretch, skin, seed):
    base = load_dense200()
    rng = np.random.default_rng(seed)
    h = base.cell @ np.array([[stretch, shear], [0.0, 1.0 / stretch]])
    h = h @ np.array([[1.0, 0.0], [rng.uniform(-0.3, 0.3), 1.0]])
    # positions: the packing mapped affinely, then jittered
    s = np.linalg.solve(base.cell, base.positions.T).T
    x = s @ h.T + rng.normal(scale=1e-5, size=s.shape)
    # reference: brute force in the sheared basis as it is
    x_w = wrap(x, h)[0]
    ref = _keyset(*brute_force_pairs(x_w, base.radii, h, skin))
    # cell lists work in the reduced basis: compare as physical pairs (labels re-expressed)
    hr, m = reduce_basis(h)
    xr = wrap(x_w, hr)[0]
    got_r = build_pairs(xr, base.radii, hr, skin)
    # convert the reduced-basis labels back to h and to the x_w positions
    a = np.rint(np.linalg.solve(hr, (xr - x_w).T).T).astype(np.int64)  # xr = x_w + hr a
    pi, pj, psh = got_r
    n_h = (psh.astype(np.int64) + a[pj] - a[pi]) @ m.T
    canon = (pj > pi) | ((pj == pi) & ((n_h[:, 0] > 0) | ((n_h[:, 0] == 0) & (n_h[:, 1] > 0))))
    assert np.all(canon)  # i<j orientation is basis independent for i != j
    got = _keyset(pi, pj, n_h)
    assert got == ref
    assert len(got) == len(pi)  # no duplicates


@settings(max_examples=10, deadline=None)
@given(shear=st.floats(-0.6, 0.6), skin=st.floats(1e-5, 4e-4), guess=st.floats(0.0, 2.0))
def test_a_guess_of_the_pair_count_gives_the_same_list(shear, skin, guess):
    """One pass with room for ``expected`` pairs, or two when the guess is short: the same
    arrays, in the same order."""
    base = load_dense200()
    h = base.cell @ np.array([[1.0, shear], [0.0, 1.0]])
    hr, _ = reduce_basis(h)
    s = np.linalg.solve(base.cell, base.positions.T).T
    x = wrap(s @ h.T, hr)[0]
    ref = build_pairs(x, base.radii, hr, skin)
    expected = int(guess * ref[0].shape[0])
    got = build_pairs(x, base.radii, hr, skin, expected=expected)
    for r, g in zip(ref, got, strict=True):
        np.testing.assert_array_equal(g, r)
        assert g.dtype == r.dtype


def test_running_simulation_never_misses_a_contact_through_flips():
    snap = load_dense200()
    sim = Simulation(snap, Material(friction=0.5, local_damping=0.1), dt=1.5e-8, threads=1,
                     skin=2e-5)
    sim.L = [[0.0, 400.0], [0.0, 0.0]]
    flips_seen = 0
    for _ in range(14):
        sim.run(20_000)  # +0.12 shear strain per chunk
        hr = sim.H_reduced
        x_engine = sim.positions  # input order, as the contacts are numbered
        x = wrap(x_engine, hr)[0]
        a = np.rint(np.linalg.solve(hr, (x - x_engine).T).T).astype(np.int64)
        ref = _undirected(*brute_force_pairs(x, sim.radii, hr, 0.0))
        # the engine's contacts, expressed at the wrapped positions
        pairs, shifts, _, _ = sim.contacts()
        i, j = pairs[:, 0], pairs[:, 1]
        n = shifts + a[i] - a[j]  # x = x_w - hr a  => x_j + hr n - x_i in wrapped labels
        got = _undirected(i, j, n)
        assert len(got) == len(pairs) and got == ref
        flips_seen = sim.n_flips
    assert sim.lost_springs == 0
    assert flips_seen >= 1
    assert sim.measure().gamma_total > 1.5


def test_incidence_lists_each_particles_pairs_in_pair_order():
    """Each particle's force slots list the pairs touching it in increasing pair order (a
    self-image pair twice, as i then as j): the order in which a serial pass over the pairs
    meets the particle, so summing during that pass equals the gather of the lists."""
    from voidfabric.dem.neighbors import incidence

    rng = np.random.default_rng(3)
    n = 40
    pi = np.sort(rng.integers(0, n, 300)).astype(np.int32)
    pj = np.minimum(pi + rng.integers(0, 6, 300), n - 1).astype(np.int32)  # j >= i, some i == j
    ptr, slot = incidence(n, pi, pj)
    owner = np.full(ptr[-1], -1)
    order = np.full(ptr[-1], -1.0)
    for k in range(pi.shape[0]):
        for side, p in ((0, pi[k]), (1, pj[k])):
            q = slot[k, side]
            assert ptr[p] <= q < ptr[p + 1]
            assert owner[q] == -1  # each slot used once
            owner[q] = p
            order[q] = k + 0.5 * side
    assert np.all(owner >= 0)
    for p in range(n):
        keys = order[ptr[p]:ptr[p + 1]]
        assert np.all(np.diff(keys) > 0)
        expected = sorted([k for k in range(pi.shape[0]) if pi[k] == p]
                          + [k + 0.5 for k in range(pi.shape[0]) if pj[k] == p])
        assert list(keys) == expected


@settings(max_examples=15, deadline=None)
@given(shear=st.floats(-0.6, 0.6), seed=st.integers(0, 2**16))
def test_spatial_order_is_the_stable_sort_of_the_serpentine_bins(shear, seed):
    """The counting sort equals numpy's stable argsort of the serpentine bin numbers, which
    are recomputed here from the fractional coordinates in plain numpy."""
    from voidfabric.dem.neighbors import bin_counts, spatial_order

    base = load_dense200()
    rng = np.random.default_rng(seed)
    h = base.cell @ np.array([[1.0, shear], [0.0, 1.0]])
    hr, _ = reduce_basis(h)
    x = wrap(base.positions[rng.permutation(base.n)], hr)[0]
    rcut = 2.0 * float(base.radii.max()) + 1e-5
    nb1, nb2 = bin_counts(hr, rcut)
    s = np.linalg.solve(hr, x.T).T
    c1 = np.clip(np.floor(s[:, 0] * nb1).astype(np.int64), 0, nb1 - 1)
    c2 = np.clip(np.floor(s[:, 1] * nb2).astype(np.int64), 0, nb2 - 1)
    keys = c2 * nb1 + np.where(c2 % 2 == 1, nb1 - 1 - c1, c1)
    assert keys.max() > 10  # several bins, so the order is not trivial
    np.testing.assert_array_equal(spatial_order(x, hr, rcut), np.argsort(keys, kind="stable"))


def test_renumbered_pairs_are_the_same_physical_pairs_in_canonical_orientation():
    """Old pairs, renumbered by a permutation and with the wrap's image counts, name the same
    branch vectors as before (checked with positions), each with i < j, or i == j and a
    positive image."""
    from voidfabric.dem.neighbors import renumber_pairs

    base = load_dense200()
    h = base.cell
    x = base.positions
    pi, pj, psh = build_pairs(wrap(x, h)[0], base.radii, h, 1e-4)
    rng = np.random.default_rng(5)
    images = rng.integers(-2, 3, (base.n, 2))
    moved = x + images @ h.T  # unwrapped positions: x = moved - h images
    perm = rng.permutation(base.n)  # new particle k is old particle perm[k]
    oi, oj, osh = renumber_pairs(perm, pi, pj, psh, images)
    old = moved[pj] + psh @ h.T - moved[pi]
    xn = x[perm]
    new = xn[oj] + osh @ h.T - xn[oi]
    flipped = perm[oi] != pi
    np.testing.assert_allclose(np.where(flipped[:, None], -new, new), old, atol=1e-15)
    canon = (oj > oi) | ((oj == oi) & ((osh[:, 0] > 0) | ((osh[:, 0] == 0) & (osh[:, 1] > 0))))
    assert np.all(canon)
    assert flipped.any() and not flipped.all()


def test_pair_arrays_match_the_pair_list():
    """The engine's per-pair arrays hold the list's particles, images, incidence slots and
    R* = R_i R_j / (R_i + R_j)."""
    from voidfabric.dem import _kernels as K
    from voidfabric.dem.neighbors import incidence, pair_arrays

    base = load_dense200()
    pi, pj, psh = build_pairs(wrap(base.positions, base.cell)[0], base.radii, base.cell, 1e-4)
    pairs, ptr, slot, pint, pflt = pair_arrays(base.n, base.radii, pi, pj, psh)
    ref_ptr, ref_slot = incidence(base.n, pi, pj)
    np.testing.assert_array_equal(pairs, np.c_[pi, pj, psh])
    np.testing.assert_array_equal(ptr, ref_ptr)
    np.testing.assert_array_equal(slot, ref_slot)
    np.testing.assert_array_equal(pint[:, [K.PINT_I, K.PINT_J]], np.c_[pi, pj])
    np.testing.assert_array_equal(pint[:, [K.PINT_SI, K.PINT_SJ]], ref_slot)
    np.testing.assert_array_equal(pflt[:, [K.PFLT_N0, K.PFLT_N1]], psh)
    ri, rj = base.radii[pi], base.radii[pj]
    np.testing.assert_array_equal(pflt[:, K.PFLT_RSTAR], ri * rj / (ri + rj))
