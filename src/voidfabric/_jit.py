"""Helpers for compiling numba kernels (no numba import here: only plain Python)."""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Any


def copy_function(fn: Callable[..., Any], name: str) -> Callable[..., Any]:
    """The same Python function under another name (numba caches by qualified name and line,
    so a second compiled variant of one function, e.g. serial beside parallel, needs its own
    name)."""
    out = types.FunctionType(fn.__code__, fn.__globals__, name, fn.__defaults__,
                             fn.__closure__)
    out.__qualname__ = name
    out.__doc__ = fn.__doc__
    return out
