"""Cache keys of the preparation's products and their entries in the cache folder.

A key hashes the product's kind, its configuration key, :data:`PROTOCOL_VERSION`, the package
version and a hash of the engine's code (:func:`_engine_fingerprint`: its syntax trees without
docstrings), so an engine change never reuses stale samples and a comment edit keeps them.
The entries themselves are read and written by :mod:`voidfabric.cache`.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import json
from pathlib import Path
from typing import Any

from ... import cache as _cache

__all__ = ["PROTOCOL_VERSION", "cache_dir"]

PROTOCOL_VERSION = 2


def cache_dir() -> Path:
    """The cache folder ($VOIDFABRIC_CACHE, else the user's cache dir / voidfabric)."""
    return _cache.cache_dir()


def code_fingerprint(source: str) -> str:
    """SHA-256 (hex) of what ``source`` computes: its syntax tree without docstrings, so that
    comments, docstrings and layout do not change it and any change of code does."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))
                and body and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)):
            node.body = body[1:] or [ast.Pass()]
    return hashlib.sha256(ast.dump(tree, include_attributes=False).encode()).hexdigest()


@functools.cache
def _engine_fingerprint() -> str:
    """The first 16 hex digits of the SHA-256 of the engine's modules (names and
    :func:`code_fingerprint` of each): what a cached sample depends on, not how the source is
    commented. Parsed once per process (every cache key asks for it)."""
    import voidfabric.dem as dem

    h = hashlib.sha256()
    root = Path(dem.__file__).parent
    for f in sorted(root.glob("*.py")):
        h.update(f.name.encode())
        h.update(code_fingerprint(f.read_text(encoding="utf-8")).encode())
    return h.hexdigest()[:16]


def _key_hash(kind: str, key: dict[str, Any]) -> str:
    """The cache key (20 hex digits) of the product ``kind`` with the configuration ``key``."""
    from ..._version import __version__

    full = {"kind": kind, "key": key, "protocol": PROTOCOL_VERSION, "version": __version__,
            "engine": _engine_fingerprint()}
    return hashlib.sha256(json.dumps(full, sort_keys=True).encode()).hexdigest()[:20]


def _cache_read(kind: str, h: str) -> dict[str, Any] | None:
    """A cache entry (plain data, :mod:`voidfabric.cache`), or None (missing or damaged)."""
    return _cache.read_entry(kind, h)


def _cache_write(kind: str, h: str, obj: dict[str, Any], info: dict[str, Any]) -> Path | None:
    """Store ``obj`` (plain data); None when the cache could not be written (a CacheWarning)."""
    return _cache.write_entry(kind, h, obj, info)


def _cache_file(kind: str, h: str) -> str:
    """The path of the cache entry ``kind``/``h``, as a string for the records."""
    return str(_cache.entry_path(kind, h))
