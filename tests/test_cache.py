"""The preparation cache (voidfabric.cache): data-only entries, misses, unwritable folders."""

from __future__ import annotations

import errno
import pickle

import numpy as np
import pytest

from voidfabric import cache
from voidfabric.io import datafile


@pytest.fixture
def cache_folder(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("VOIDFABRIC_CACHE", str(d))
    return d


def test_round_trip_and_layout(cache_folder):
    state = {"x": np.arange(6.0).reshape(3, 2), "material": {"friction": 0.5}, "phase": 2}
    path = cache.write_entry("prepared", "abc", {"state": state}, {"e": 0.2})
    assert path == cache_folder / "prepared" / "abc.vfdata" == cache.entry_path("prepared", "abc")
    assert (cache_folder / "prepared" / "abc.json").is_file()
    back = cache.read_entry("prepared", "abc")
    assert back["state"]["x"].tobytes() == state["x"].tobytes()
    assert back["state"]["material"] == {"friction": 0.5} and back["state"]["phase"] == 2
    assert cache.read_entry("prepared", "other") is None
    assert cache.read_entry("limits", "abc") is None  # another kind's folder


def test_damaged_or_foreign_entries_are_misses(cache_folder):
    marker = cache_folder.parent / "MARKER"

    class Planted:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    cache.write_entry("limits", "h", {"e_max": 0.3})
    p = cache.entry_path("limits", "h")
    good = p.read_bytes()
    for bad in (good[: len(good) // 2], b"", pickle.dumps(Planted())):
        p.write_bytes(bad)
        assert cache.read_entry("limits", "h") is None
    # an entry of another schema version is a miss too
    datafile.write_data(p, {"e_max": 0.3}, kind="cache.limits", version=cache.CACHE_VERSION + 1)
    assert cache.read_entry("limits", "h") is None
    # the old pickle entries are never opened
    (p.parent / "h.pkl").write_bytes(pickle.dumps(Planted()))
    p.unlink()
    assert cache.read_entry("limits", "h") is None
    assert not marker.exists()


@pytest.mark.parametrize("code", [errno.EACCES, errno.EROFS, errno.ENOSPC])
def test_unwritable_cache_warns_and_goes_on(cache_folder, monkeypatch, code):
    def refuse(*a, **kw):
        raise OSError(code, "injected")

    monkeypatch.setattr(datafile.tempfile, "mkstemp", refuse)
    with pytest.warns(cache.CacheWarning, match=f"{cache_folder}.*cannot write.*without caching"):
        assert cache.write_entry("limits", "h", {"e_max": 0.3}, {"e_max": 0.3}) is None
    assert cache.read_entry("limits", "h") is None


def test_cache_folder_that_cannot_be_made(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("VOIDFABRIC_CACHE", str(blocker / "sub"))
    with pytest.warns(cache.CacheWarning, match="without caching"):
        assert cache.write_entry("limits", "h", {"a": 1}) is None


def test_the_engine_fingerprint_keys_code_not_comments():
    """Comments, docstrings and layout leave a module's fingerprint alone; a change of what it
    computes (a constant, an operator, a name) changes it."""
    from voidfabric.protocols.prepare.cache import _engine_fingerprint, code_fingerprint

    base = 'def f(x):\n    """Twice x."""\n    return 2 * x  # doubled\n'
    same = [
        'def f(x):\n    return 2 * x\n',
        '# a header comment\ndef f(x):\n    """Another docstring, longer."""\n\n    return 2*x\n',
        '"""Module docstring."""\ndef f(x):\n    return (2 * x)\n',
    ]
    other = ['def f(x):\n    return 3 * x\n', 'def f(x):\n    return 2 + x\n',
             'def g(x):\n    return 2 * x\n', 'def f(x):\n    return 2 * x\nF = 1\n']
    ref = code_fingerprint(base)
    assert all(code_fingerprint(s) == ref for s in same)
    assert len({code_fingerprint(s) for s in other} | {ref}) == len(other) + 1
    fp = _engine_fingerprint()
    assert len(fp) == 16 and int(fp, 16) >= 0
