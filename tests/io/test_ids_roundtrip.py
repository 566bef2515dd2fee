"""Every writer keeps the input ids; JSON booleans are not numbers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from voidfabric import Snapshot
from voidfabric.errors import DataError
from voidfabric.io import read_snapshot, write_snapshot


def _snap():
    rng = np.random.default_rng(4)
    cell = np.array([[3e-3, 0.5e-3], [0.0, 2e-3]])
    pos = rng.uniform(size=(6, 2)) @ cell.T
    return Snapshot(cell, pos, np.full(6, 0.1e-3), metadata={"ids": [17, 3, 99, 4, 5, 1000]},
                    source="ids")


@pytest.mark.parametrize("ext", ["json", "txt", "csv", "npz", "h5"])
def test_writers_keep_ids_and_order(tmp_path, ext):
    s = _snap()
    path = tmp_path / f"s.{ext}"
    write_snapshot(s, path)
    back = read_snapshot(path)
    assert back.metadata["ids"] == [17, 3, 99, 4, 5, 1000]
    np.testing.assert_array_equal(back.positions, s.positions)
    srt = read_snapshot(path, sort_by_id=True)
    assert srt.metadata["ids"] == [3, 4, 5, 17, 99, 1000]
    np.testing.assert_array_equal(srt.positions, s.positions[[1, 3, 4, 0, 2, 5]])


@pytest.mark.parametrize("key,value", [("radii", [True, 1e-4]), ("positions", [[0, False]]),
                                       ("cell", [[True, 0], [0, 1]])])
def test_json_booleans_are_not_numbers(tmp_path, key, value):
    doc = {"cell": [[1e-3, 0], [0, 1e-3]], "positions": [[1e-4, 2e-4], [5e-4, 5e-4]],
           "radii": [1e-4, 1e-4]}
    doc[key] = value
    if key == "positions":
        doc["radii"] = [1e-4]
    if key == "radii":
        pass
    p = tmp_path / "b.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(DataError, match="boolean"):
        read_snapshot(p)
