"""Small helpers shared by the subcommands."""

from __future__ import annotations

import json
import sys

import numpy as np


def to_jsonable(obj):
    """Convert numpy/jax scalars and arrays (recursively) to plain Python for json.dumps."""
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


def print_json(obj) -> None:
    """Print one JSON object on stdout."""
    json.dump(to_jsonable(obj), sys.stdout)
    sys.stdout.write("\n")


def format_table(header, rows, floatfmt="{:.4g}") -> str:
    """A plain aligned text table."""
    cells = [[str(h) for h in header]]
    for r in rows:
        cells.append([floatfmt.format(c) if isinstance(c, (float, np.floating)) else str(c) for c in r])
    widths = [max(len(row[i]) for row in cells) for i in range(len(header))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(row, widths)) for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
