"""Plain-Python views of results for ``json.dumps``: numpy/jax scalars and arrays to numbers
and lists, complex arrays to trailing (re, im) pairs, infinities to +-1e308 and NaN to None."""

from __future__ import annotations

import numpy as np

__all__ = ["to_jsonable"]


def to_jsonable(obj):
    """Convert numpy/jax scalars and arrays (recursively, through dicts, lists and tuples) to plain
    Python for ``json.dumps``; dict keys become strings."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if hasattr(obj, "shape") or isinstance(obj, (np.generic,)):
        arr = np.asarray(obj)
        if np.iscomplexobj(arr):
            return to_jsonable(np.stack([arr.real, arr.imag], axis=-1).tolist())
        return arr.tolist() if arr.ndim else arr.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None if np.isnan(obj) else (1e308 if obj > 0 else -1e308)
    return obj
