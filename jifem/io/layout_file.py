"""Grating layouts given by name or by file: the paper's Table 1 names (C1..C4) or a JSON/CSV
file of [x_over_L, theta_deg, beta_deg] rows (as ``jifem place --json`` prints them), resolved to
:class:`~jifem.sensors.Sites` on the paper's cantilever (member 0, x in mm, angles in rad) and a
section-strain form."""

from __future__ import annotations

import csv
import json
import pathlib

import numpy as np

from jifem import paper
from jifem.section_fits import FORMS
from jifem.sensors import Sites, sites_from_degrees

__all__ = ["FORM_BY_COUNT", "read_layout_file", "resolve_layout"]

#: Default form of a layout file by its number of gratings (the forms' parameter counts).
FORM_BY_COUNT = {n: form for form, n in FORMS.items()}


def read_layout_file(path: str, width: int = 3) -> np.ndarray:
    """(n, 3) rows [x_over_L, theta_deg, beta_deg] from a JSON or CSV file (``width = 4``:
    frame layouts, rows [member, x_over_L, theta_deg, beta_deg]).

    JSON: an object with a "layout" list (as ``jifem place --json`` prints it), or a bare list of
    rows. CSV (or whitespace-separated text): one row per grating; lines that do not parse as
    three numbers (a header, comments) are skipped.

    Raises:
      FileNotFoundError: if the file does not exist.
      ValueError: if no (n, 3) rows can be read.
    """
    p = pathlib.Path(path)
    text = p.read_text()
    rows = None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError:
        obj = None
    if obj is not None:
        rows = obj.get("layout") if isinstance(obj, dict) else obj
        if rows is None:
            raise ValueError(f"{path}: a JSON layout file needs a 'layout' list of "
                             "[x_over_L, theta_deg, beta_deg] rows")
    else:
        rows = []
        dialect = "excel" if "," in text else "excel-tab"
        lines = text.splitlines() if dialect == "excel" else [" ".join(ln.split()) for ln in
                                                               text.splitlines()]
        reader = csv.reader(lines, delimiter="," if dialect == "excel" else " ")
        for rec in reader:
            try:
                vals = [float(v) for v in rec if v.strip()]
            except ValueError:
                continue
            if len(vals) == width:
                rows.append(vals)
    arr = np.asarray(rows, float)
    if arr.ndim != 2 or arr.shape[1] != width or arr.shape[0] == 0:
        what = "member, x_over_L, theta_deg, beta_deg" if width == 4 else \
            "x_over_L, theta_deg, beta_deg"
        raise ValueError(f"{path}: expected rows of [{what}], got shape "
                         f"{arr.shape}")
    return arr


def resolve_layout(layout: str, form: str | None = None) -> tuple[str, Sites, str, np.ndarray]:
    """(name, sites, form, rows) of a Table 1 name or a layout file on the paper's cantilever.

    Args:
      layout: "C1".."C4" or the path of a JSON/CSV layout file (:func:`read_layout_file`).
      form: "end" or "distributed"; None: the Table 1 layout's form, or for a file the form
        whose parameter count is the number of gratings (:data:`FORM_BY_COUNT`).

    Returns:
      (name, sites, form, rows): ``layout`` itself, the sites (member 0, x mm, angles rad), the
      form and the (n, 3) rows [x_over_L, theta_deg, beta_deg].

    Raises:
      FileNotFoundError: if a layout file does not exist.
      ValueError: unreadable file, no form for its number of gratings, or fewer gratings than
        the form's parameters.
    """
    if layout in paper.LAYOUTS:
        rows = np.asarray(paper.LAYOUTS[layout], float)
        return layout, paper.layout_sites(layout), form or paper.LAYOUT_FORM[layout], rows
    rows = read_layout_file(layout)
    if form is None:
        if rows.shape[0] not in FORM_BY_COUNT:
            raise ValueError(f"{layout}: {rows.shape[0]} gratings; give --form end|distributed")
        form = FORM_BY_COUNT[rows.shape[0]]
    if rows.shape[0] < FORMS[form]:
        raise ValueError(f"{layout}: the {form!r} form needs at least {FORMS[form]} gratings, the "
                         f"file has {rows.shape[0]}")
    return layout, sites_from_degrees(rows, paper.LENGTH), form, rows
