"""Helpers shared by the value types: read-only arrays and deep equality."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np


def frozen(values: Any, dtype: Any, *, ndim: int | None = None, name: str = "array") -> np.ndarray:
    """Return `values` as a read-only array of `dtype`, so a value type cannot be mutated.

    Copies only when the dtype or layout differ; the caller's array is never made read-only.
    """
    arr = np.array(values, dtype=dtype, copy=True, order="C")
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name}: expected {ndim} dimensions, got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


def check_lengths(owner: str, **arrays: np.ndarray) -> int:
    """All arrays must share their first dimension; return it."""
    lengths = {k: len(v) for k, v in arrays.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"{owner}: arrays differ in length: {lengths}")
    return next(iter(lengths.values()), 0)


def values_equal(a: Any, b: Any) -> bool:
    """Deep equality for value types holding numpy arrays (NaN equals NaN, dtypes must match)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
    if dataclasses.is_dataclass(a):
        return all(values_equal(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(values_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(values_equal(a[k], b[k]) for k in a)
    return bool(a == b)
