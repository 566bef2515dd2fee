"""Validation and wrapping of Snapshot."""

import numpy as np
import pytest

from voidfabric import DataError, Snapshot
from voidfabric.cell import wrap

H = np.array([[1.0, 0.3], [0.0, 1.0]])


def test_wraps_positions_into_cell():
    pos = np.array([[1.5, 0.5], [-0.2, 0.1], [0.4, 2.7]])
    snap = Snapshot(H, pos, [0.1, 0.1, 0.1])
    s = np.linalg.solve(H, snap.positions.T).T
    assert np.all((s >= 0) & (s < 1))
    # wrapping moves each particle by a lattice vector only
    n = np.linalg.solve(H, (snap.positions - pos).T).T
    assert np.allclose(n, np.round(n), atol=1e-12)


def test_wrap_is_idempotent():
    rng = np.random.default_rng(1)
    pos = rng.uniform(-3, 3, (50, 2))
    once = wrap(pos, H)[0]
    assert np.allclose(wrap(once, H)[0], once, atol=1e-14)


def test_void_ratio():
    snap = Snapshot(np.eye(2), [[0.5, 0.5]], [0.25])
    disk = np.pi * 0.25**2
    assert snap.void_ratio == pytest.approx((1 - disk) / disk)


@pytest.mark.parametrize(
    ("cell", "pos", "radii", "message"),
    [
        (np.eye(2), np.zeros((2, 3)), [1, 1], "positions has shape"),
        (np.eye(2), [[0, 0], [0.5, 0.5]], [0.1], "radii has shape"),
        (np.eye(2), [[0, np.nan]], [0.1], "non-finite"),
        (np.eye(2), [[0, 0]], [np.inf], "non-finite"),
        (np.eye(2), [[0, 0]], [0.0], "must be > 0"),
        (np.eye(2), [[0, 0]], [-1.0], "must be > 0"),
        ([[1, 2], [2, 4]], [[0, 0]], [0.1], "singular"),
        ([[0, 1], [1, 0]], [[0, 0]], [0.1], "left-handed"),
        (np.eye(2), np.zeros((0, 2)), [], "no particles"),
        (np.eye(3), [[0, 0]], [0.1], "cell has shape"),
        (np.eye(2), [["a", 0]], [0.1], "not numeric"),
    ],
)
def test_validation_errors(cell, pos, radii, message):
    with pytest.raises(DataError, match=message):
        Snapshot(cell, pos, radii, source="test.json")


def test_error_names_source():
    with pytest.raises(DataError, match=r"^packing\.txt: "):
        Snapshot(np.eye(2), [[0, 0]], [0.0], source="packing.txt")


def test_contacts_validated():
    with pytest.raises(DataError, match="outside"):
        Snapshot(np.eye(2), [[0.1, 0.1], [0.6, 0.6]], [0.1, 0.1], contacts=[[0, 2]])
    with pytest.raises(DataError, match="without contacts"):
        Snapshot(np.eye(2), [[0.1, 0.1]], [0.1], contact_forces=[[0, 0]])
