"""What a model file of ``jifem sense`` may contain: every table and key, with its type, unit and
default (docs/model-file.md shows the same table; a test keeps the two equal)."""

from __future__ import annotations

import json
from typing import Any, NamedTuple

__all__ = ["UNITS", "E_RANGE_MPA", "G_TOLERANCE", "WAVELENGTH_RANGE_NM", "MAX_SLENDERNESS",
           "REQUIRED", "Key", "SCHEMA", "TABLES", "schema_rows"]

#: Strain units of the CSV and their factor to mm/mm ("nm" is converted through eq. 30).
UNITS = {"microstrain": 1e-6, "strain": 1.0, "nm": None}
#: Plausible Young's modulus, MPa (polymers to diamond); outside it the unit is likely wrong.
E_RANGE_MPA = (1e2, 2e6)
#: Largest relative difference of a given G from E / (2 (1 + nu)).
G_TOLERANCE = 0.01
#: Plausible Bragg wavelength, nm.
WAVELENGTH_RANGE_NM = (200.0, 3000.0)
#: Largest member length over outer radius; beyond it R is likely not in mm.
MAX_SLENDERNESS = 1e4

REQUIRED = "required"


class Key(NamedTuple):
    """One key of :data:`SCHEMA`: its type and unit as the docs write them, and its default
    (:data:`REQUIRED`, None for optional without a default, or the value); ``shown`` is the
    default as written in the docs when it is not a plain value."""

    type: str
    unit: str
    default: Any
    shown: str | None = None


#: Every table of a model file and its keys, tables as written in TOML. ``NAME`` stands for a
#: section name of the user's choice, ``NODE`` for a node index.
SCHEMA = {
    "(top level)": {
        "solve": Key("string", "", "global"),
        "nodes": Key("array of [x, y, z]", "mm", REQUIRED),
    },
    "[material]": {
        "E": Key("number", "MPa", REQUIRED),
        "nu": Key("number", "", REQUIRED),
        "G": Key("number", "MPa", None, "E / (2 (1 + nu))"),
    },
    "[sections.NAME]": {
        "R": Key("number", "mm", REQUIRED),
        "t": Key("number", "mm", None, "required unless solid"),
        "k2": Key("number", "", None, "0.531 (t/R <= 0.2), 0.62 (thicker), 0.887 (solid)"),
        "solid": Key("boolean", "", False),
    },
    "[[members]]": {
        "nodes": Key("[start, end] node indices", "", REQUIRED),
        "section": Key("string", "", REQUIRED),
        "form": Key("string", "", "distributed"),
        "element": Key("string", "", None, "the form's"),
        "orientation": Key("[x, y, z]", "", None, "global Y (Z for a member along Y)"),
    },
    "[supports]": {
        "NODE": Key("string or 6 booleans", "", None, "free"),
    },
    "[[gratings]]": {
        "name": Key("string", "", REQUIRED),
        "member": Key("integer", "", REQUIRED),
        "x": Key("number", "mm", REQUIRED),
        "theta": Key("number", "deg", REQUIRED),
        "beta": Key("number", "deg", REQUIRED),
        "wavelength0": Key("number", "nm", None),
    },
    "[[sensors]]": {
        "name": Key("string", "", REQUIRED),
        "kind": Key("string", "", REQUIRED),
        "member": Key("integer", "", REQUIRED),
        "x": Key("number", "mm", REQUIRED),
        "direction": Key("[x, y, z]", "", REQUIRED),
        "sigma": Key("number", "mm or rad", REQUIRED),
    },
    "[strains]": {
        "unit": Key("string", "", "microstrain"),
        "reference": Key("string", "", None),
        "reference0": Key("number", "nm", None),
        "index_columns": Key("string or array of strings", "", None),
        "drop": Key("string or array of strings", "", None),
    },
    "[[points]]": {
        "name": Key("string", "", None, "point<i>"),
        "member": Key("integer", "", REQUIRED),
        "x": Key("number", "mm", REQUIRED),
    },
    "[forward]": {
        "nodes": Key("array of [x, y, z]", "mm", None, "none"),
        "elements": Key("integer", "", 20),
        "supports": Key("table of NODE = support", "", None, "none"),
    },
    "[[forward_members]]": {
        "nodes": Key("[start, end] node indices", "", REQUIRED),
        "section": Key("string", "", REQUIRED),
        "elements": Key("integer", "", None, "[forward] elements"),
    },
    "[[loads]]": {
        "name": Key("string", "", REQUIRED),
        "nodal": Key("array of [node, Fx, Fy, Fz] or [node, Fx, Fy, Fz, Mx, My, Mz]",
                     "N, N mm", None, "none"),
        "distributed": Key("array of [member, qx, qy, qz]", "N/mm", None, "none"),
    },
    "[checks]": {
        "off": Key("array of check names", "", None, "none"),
    },
}

#: Top-level key of each table -> its name in SCHEMA.
TABLES = {t.strip("[]").split(".")[0]: t for t in SCHEMA if t.startswith("[")}


def schema_rows() -> list[tuple[str, str, str, str, str]]:
    """(table, key, type, unit, default) of every key, as docs/model-file.md's table writes them."""
    def shown(k: Key) -> str:
        if k.shown is not None:
            return k.shown
        if k.default is None:
            return "none"
        if k.default is REQUIRED:
            return REQUIRED
        return json.dumps(k.default)
    return [(t, key, k.type, k.unit or "-", shown(k)) for t, keys in SCHEMA.items()
            for key, k in keys.items()]
