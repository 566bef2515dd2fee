"""describe refuses implausible packings with one line naming the pair."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from voidfabric.errors import DataError
from voidfabric.fabric import describe
from voidfabric.fabric.plausibility import MAX_OVERLAP_FRACTION, PlausibilityWarning, overlap_pairs


def hex_packing(n_side=6, gap=1.02, seed=5):
    """Equal disks of radius R on a triangular lattice, spacing gap * 2R (no overlap)."""
    r = 0.3e-3
    a = gap * 2 * r
    rows = 2 * n_side
    pos = np.array([((i + 0.5 * (j % 2)) * a, j * a * np.sqrt(3) / 2)
                    for j in range(rows) for i in range(n_side)])
    cell = np.array([[n_side * a, 0.0], [0.0, rows * a * np.sqrt(3) / 2]])
    rng = np.random.default_rng(seed)
    pos = pos + rng.normal(0, 1e-3 * r, pos.shape)
    return pos, np.full(len(pos), r), cell


def test_plausible_packing_passes():
    pos, r, cell = hex_packing()
    assert describe(pos, r, cell).n == len(r)


def test_diameters_given_as_radii_dense():
    # a dense packing with doubled radii covers more than the cell
    pos, r, cell = hex_packing(gap=1.02)
    with pytest.raises(DataError, match=r"more than the cell area .*radii given as "
                                        r"diameters\?") as exc:
        describe(pos, 2 * r, cell)
    assert "\n" not in str(exc.value)


def test_diameters_given_as_radii_pairs_named():
    # a sparse gas of touching dimers: doubled radii overlap by one radius within each dimer
    rng = np.random.default_rng(1)
    r = 0.1e-3
    centres = (np.array([(i, j) for i in range(4) for j in range(4)]) + 0.5) * 1e-3
    ang = rng.uniform(0, np.pi, len(centres))
    off = np.column_stack([np.cos(ang), np.sin(ang)]) * r * 1.001
    pos = np.vstack([centres - off, centres + off])
    cell = np.eye(2) * 4e-3
    radii = np.full(len(pos), 2 * r)
    with pytest.raises(DataError, match=r"particle (\d+) and particle \d+ overlap by .* of the "
                                        r"smaller radius.*radii given as diameters\?"):
        describe(pos, radii, cell)


def test_an_isolated_large_overlap_is_warned_not_refused():
    # one pair overlapping by 0.6 R in a loose packing: the tessellation is defined for it
    pos, r, cell = hex_packing(gap=1.3)
    pos = pos.copy()
    pos[1] = pos[0] + [2 * r[0] * 0.7, 0.0]  # overlap 0.6 R
    with pytest.warns(PlausibilityWarning, match=r"1 pair.*particle 0 and particle 1 by 60\.0%"):
        d = describe(pos, r, cell)
    ref = describe(pos, r, cell, check=False)
    np.testing.assert_array_equal(d.e_d, ref.e_d)


def test_an_affinely_sheared_packing_with_a_54_percent_overlap_is_described():
    pos, r, cell = hex_packing(gap=1.05)
    shear = np.array([[1.0, 0.4], [0.0, 1.0]])
    pos = pos @ shear.T
    cell = shear @ cell
    pos = pos.copy()
    pos[7] = pos[6] + [2 * r[0] * 0.73, 0.0]  # 54 % of R
    with pytest.warns(PlausibilityWarning, match="54.0%"):
        d = describe(pos, r, cell)
    assert np.isfinite(d.E_d)


def test_small_overlaps_are_accepted():
    pos, r, cell = hex_packing(gap=1.0)
    r2 = r * (1 + 0.2 * MAX_OVERLAP_FRACTION)  # overlaps of ~0.08 R
    assert describe(pos, r2, cell).n == len(r)


def test_coincident_centres():
    pos, r, cell = hex_packing()
    pos = np.vstack([pos, pos[3]])
    r = np.append(r, r[3])
    with pytest.raises(DataError, match=r"particle 3 and particle 72 have the same centre"):
        describe(pos, r, cell)


def test_radius_larger_than_the_cell():
    cell = np.eye(2) * 1e-3
    with pytest.raises(DataError, match="overlaps its own periodic image"):
        describe([[0.5e-3, 0.5e-3]], [0.6e-3], cell)
    with pytest.raises(DataError, match="more than the cell area.*void ratio"):
        describe([[0.2e-3, 0.2e-3], [0.7e-3, 0.7e-3]], [0.45e-3, 0.45e-3], cell)


def test_direct_search_finds_the_same_pairs_as_brute_force():
    rng = np.random.default_rng(2)
    cell = np.array([[2e-3, 0.7e-3], [0.0, 1.8e-3]])
    s = rng.uniform(size=(40, 2))
    pos = s @ cell.T
    r = rng.uniform(0.1e-3, 0.2e-3, 40)
    i, j, delta = overlap_pairs(pos, r, cell)
    got = {(int(a), int(b)): float(d) for a, b, d in zip(i, j, delta, strict=True)}
    want = {}
    for a in range(40):
        for b in range(a + 1, 40):
            for n1 in range(-2, 3):
                for n2 in range(-2, 3):
                    d = np.linalg.norm(pos[b] + cell @ [n1, n2] - pos[a])
                    if r[a] + r[b] - d > 0:
                        want[(a, b)] = max(want.get((a, b), -1), r[a] + r[b] - d)
    assert got.keys() == want.keys()
    for k, v in want.items():
        assert got[k] == pytest.approx(v, rel=1e-12)


def _all_pairs(t):
    """Every neighbour pair (i < j) of a tessellation and its centre distance, for the exact
    test, written directly (vectorised, no screen)."""
    owner = np.repeat(np.arange(t.n), np.diff(t.offsets))
    keep = owner < t.neighbors
    i, j = owner[keep], t.neighbors[keep]
    return i, j, np.hypot(*(t.positions[j] + t.shifts[keep] @ t.cell.T - t.positions[i]).T)


def test_compiled_screen_flags_every_pair_the_exact_test_refuses():
    """The compiled pre-screen of check_overlaps must never pass a packing the exact test
    (all neighbour pairs, vectorised) refuses: overlaps just above and below 20 %."""
    from voidfabric.fabric import tessellate
    from voidfabric.fabric.plausibility import _judge, _screen, check_overlaps

    rng = np.random.default_rng(3)
    outcomes = set()
    for trial in range(40):
        pos, r, cell = hex_packing(n_side=5, gap=1.0, seed=trial)
        k = int(rng.integers(len(r)))
        # grow one disk until its largest overlap is near MAX_OVERLAP_FRACTION of R, either side
        frac = MAX_OVERLAP_FRACTION * (1 + rng.choice([-1, 1]) * 10.0 ** rng.uniform(-12, -2))
        d = pos - pos[k]
        d -= np.diag(cell) * np.round(d / np.diag(cell))
        dist = np.hypot(d[:, 0], d[:, 1])
        dist[k] = np.inf
        r = r.copy()
        r[k] = dist.min() - r[0] + frac * r[0]
        t = tessellate(pos, r, cell)
        i, j, d = _all_pairs(t)
        try:
            _judge(i, j, d, t.radii, "x", None, refuse=True)
            exact_refuses = False
        except DataError:
            exact_refuses = True
        flagged = _screen(t.offsets, t.neighbors, t.shifts, t.positions, t.radii, t.cell,
                          MAX_OVERLAP_FRACTION, 1e-9)
        assert flagged or not exact_refuses
        outcomes.add(exact_refuses)
        if exact_refuses:  # an isolated overlap: warned
            with pytest.warns(PlausibilityWarning):
                check_overlaps(t, "x")
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                check_overlaps(t, "x")
    assert outcomes == {True, False}


def _outcome(fn):
    """What a check does: ("ok",), ("warn", message) or ("refuse", message)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            fn()
        except DataError as e:
            return ("refuse", str(e))
    msgs = [str(w.message) for w in caught if issubclass(w.category, PlausibilityWarning)]
    return ("warn", *msgs) if msgs else ("ok",)


@pytest.mark.parametrize("seed", range(3))
def test_screened_check_decides_as_the_exact_test_over_every_pair(seed):
    """check_overlaps hands the exact test only the pairs its screen picks, with a count of
    the other overlapping pairs: the outcome (nothing, the warning, the refusal, and the
    counts and pair they name) must be the exact test's over every neighbour pair, written
    here directly. Jittered lattices with radii from apart to twice the touching size sweep
    the share of large overlaps through the systematic-refusal rule."""
    from voidfabric.fabric import tessellate
    from voidfabric.fabric.plausibility import _judge, check_overlaps

    rng = np.random.default_rng(10 + seed)
    pos, _, cell = hex_packing(n_side=8, gap=1.0, seed=seed)
    a = cell[0, 0] / 8  # lattice spacing
    pos = pos + rng.normal(0.0, 0.06 * a, pos.shape)
    base = 0.5 * a * rng.uniform(0.9, 1.0, len(pos))
    seen = set()
    for scale in np.linspace(0.8, 2.2, 40):
        t = tessellate(pos, base * scale, cell)
        i, j, d = _all_pairs(t)
        want = _outcome(lambda: _judge(i, j, d, t.radii, "x", None))  # noqa: B023
        got = _outcome(lambda: check_overlaps(t, "x"))  # noqa: B023
        assert got == want, scale
        seen.add("diameters" if "diameters" in want[-1] else want[0])
    assert seen == {"ok", "warn", "diameters"}


def test_screened_check_counts_touching_pairs_as_the_exact_test():
    """Disks exactly touching on a lattice overlap by zero to rounding, so whether they count
    as overlapping pairs (and so whether a few large overlaps are a systematic share) is the
    exact test's call: the screened check must hand them to it. Three disks grown into their
    neighbours on an exact touching lattice: the outcome must be the exact test's."""
    from voidfabric.fabric import tessellate
    from voidfabric.fabric.plausibility import _judge, check_overlaps

    r0, n_side = 0.3e-3, 6
    a = 2 * r0
    pos = np.array([((i + 0.5 * (j % 2)) * a, j * a * np.sqrt(3) / 2)
                    for j in range(2 * n_side) for i in range(n_side)])
    cell = np.array([[n_side * a, 0.0], [0.0, 2 * n_side * a * np.sqrt(3) / 2]])
    r = np.full(len(pos), r0)
    r[[7, 29, 50]] *= 1.3
    t = tessellate(pos, r, cell)
    i, j, d = _all_pairs(t)
    touching = np.abs(r[i] + r[j] - d) <= 1e-12 * r0
    assert touching.sum() > 100 and (r[i] + r[j] - d)[touching].max() > 0
    assert _outcome(lambda: check_overlaps(t, "x")) == _outcome(
        lambda: _judge(i, j, d, t.radii, "x", None))


@pytest.mark.parametrize("as_array", [False, True])
def test_messages_name_the_input_ids(as_array):
    """A snapshot's ids (a list, as the readers give, or an array) name the pair."""
    from voidfabric import Snapshot

    pos, r, cell = hex_packing()
    pos = pos.copy()
    pos[7] = pos[3] + np.array([0.5 * r[0], 0.0])  # 7 sits half a radius from 3
    ids = [100 + 3 * k for k in range(len(r))]
    snap = Snapshot(cell, pos, r, metadata={"ids": np.array(ids) if as_array else ids})
    with pytest.warns(PlausibilityWarning) as info:
        describe(snap)
    msg = str(info[0].message)
    assert "particle 3 (id 109)" in msg and "particle 7 (id 121)" in msg, msg
    pos[7] = pos[3]  # coincident centres
    snap = Snapshot(cell, pos, r, metadata={"ids": ids})
    with pytest.raises(DataError, match=r"\(id 109\).*\(id 121\)"):
        describe(snap)
