"""Small helpers shared by the subcommands."""

from __future__ import annotations

import json
import sys

import numpy as np

from jifem.jsonable import to_jsonable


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
