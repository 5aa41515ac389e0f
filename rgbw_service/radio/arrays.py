"""Arrays and fields in the radio model file: checked reading of untrusted msgpack values.

An array is stored as the map ``{"dtype": "<f8", "shape": [d0, d1, ...], "data": bin}`` with
``data`` the C-order little-endian float64 bytes. Nothing is ever unpickled: readers check the
dtype string, the shape and the byte count and raise :class:`ModelError` naming the field.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from rgbw_service.errors import ModelError

DTYPE = "<f8"
MAX_ELEMENTS = 50_000_000


def pack_array(a: np.ndarray) -> dict[str, Any]:
    """The msgpack-able map of a float64 array."""
    arr = np.ascontiguousarray(np.asarray(a, dtype=DTYPE))
    return {"dtype": DTYPE, "shape": list(arr.shape), "data": arr.tobytes()}


def unpack_array(value: Any, where: str, *, ndim: int | None = None) -> np.ndarray:
    """Decode an array map, checking dtype, shape and size; raises ModelError."""
    if not isinstance(value, Mapping):
        raise ModelError(f"{where}: expected an array map, got {type(value).__name__}")
    dtype = value.get("dtype")
    if dtype != DTYPE:
        raise ModelError(f"{where}.dtype: expected {DTYPE!r}, got {dtype!r}")
    shape = value.get("shape")
    if (
        not isinstance(shape, list)
        or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in shape)
        or (ndim is not None and len(shape) != ndim)
    ):
        want = f"a list of {ndim} non-negative ints" if ndim else "a list of non-negative ints"
        raise ModelError(f"{where}.shape: expected {want}, got {shape!r}")
    n = int(np.prod(shape)) if shape else 1
    if n > MAX_ELEMENTS:
        raise ModelError(f"{where}.shape: at most {MAX_ELEMENTS} elements, got {n}")
    data = value.get("data")
    if not isinstance(data, bytes | bytearray):
        raise ModelError(f"{where}.data: expected bin, got {type(data).__name__}")
    if len(data) != 8 * n:
        raise ModelError(f"{where}.data: expected {8 * n} bytes for shape {shape}, got {len(data)}")
    arr = np.frombuffer(bytes(data), dtype=DTYPE).reshape(shape).astype(float)
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{where}: contains NaN or infinite values")
    return arr


def field(data: Any, name: str, where: str, kind: type | tuple[type, ...] | None = None) -> Any:
    """``data[name]``, checking that ``data`` is a map and the value's type; raises ModelError."""
    if not isinstance(data, Mapping):
        raise ModelError(f"{where}: expected a map, got {type(data).__name__}")
    if name not in data:
        raise ModelError(f"{where}.{name}: field required")
    v = data[name]
    if kind is not None:
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if float in kinds:
            kinds = (*kinds, int)
        if (isinstance(v, bool) and bool not in kinds) or not isinstance(v, kinds):
            names = " or ".join(k.__name__ for k in kinds)
            raise ModelError(f"{where}.{name}: expected {names}, got {type(v).__name__} {v!r}")
        if isinstance(v, float) and not np.isfinite(v):
            raise ModelError(f"{where}.{name}: expected a finite number, got {v}")
    return v
