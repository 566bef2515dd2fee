"""JSON-ready dicts from analysis results (one place for the numpy-to-Python conversion)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def plain(d: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``d`` with numpy scalars as Python ones, NaN/inf as None, nested dicts too."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, (float, np.floating)):
            v = float(v)
            out[k] = v if math.isfinite(v) else None
        elif isinstance(v, np.bool_):
            out[k] = bool(v)
        elif isinstance(v, np.integer):
            out[k] = int(v)
        elif isinstance(v, dict):
            out[k] = plain(v)
        else:
            out[k] = v
    return out
