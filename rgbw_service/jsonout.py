"""``--json`` output of every command and benchmark: strict JSON (RFC 8259 has no NaN or
Infinity), in one place.

A figure with nothing to count is NaN in the numerical core; on the wire it is ``null``.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def json_safe(v: Any) -> Any:
    """``v`` with every non-finite float as None, NumPy scalars and arrays as Python numbers
    and lists, and keys as strings."""
    if isinstance(v, np.ndarray):
        return json_safe(v.tolist())
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {str(k): json_safe(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [json_safe(x) for x in v]
    return v


def dumps(v: Any, **kwargs: Any) -> str:
    """``v`` as strict JSON (:func:`json_safe`, then ``json.dumps`` with ``allow_nan=False``;
    ``kwargs`` as :func:`json.dumps`'s, e.g. ``indent``)."""
    return json.dumps(json_safe(v), allow_nan=False, **kwargs)
