"""Plain JSON data from results holding numpy values: the package's one conversion."""

from __future__ import annotations

import math
from pathlib import PurePath
from typing import Any

import numpy as np

__all__ = ["to_plain"]


def to_plain(obj: Any, *, nan_as_none: bool = True) -> Any:
    """A copy of ``obj`` made of JSON types only.

    Dicts (keys made strings), lists, tuples and numpy arrays become dicts and lists; numpy
    scalars become Python ones; paths become strings; with ``nan_as_none`` (the default) NaN and
    infinities become None, so that ``json.dumps(..., allow_nan=False)`` accepts the result.
    """
    if isinstance(obj, dict):
        return {str(k): to_plain(v, nan_as_none=nan_as_none) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [to_plain(v, nan_as_none=nan_as_none) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return None if nan_as_none and not math.isfinite(v) else v
    if isinstance(obj, PurePath):
        return str(obj)
    return obj
