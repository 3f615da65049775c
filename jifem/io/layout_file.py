"""Grating layouts given by name or by file: the paper's Table 1 names (C1..C4) or a JSON/CSV
file of [x_over_L, theta_deg, beta_deg] rows (as ``jifem place --json`` prints them), resolved to
:class:`~jifem.sensors.Sites` on the paper's cantilever (member 0, x in mm, angles in rad) and a
section-strain form."""

from __future__ import annotations

import csv
import json
import pathlib
import warnings

import numpy as np

from jifem import conditioning, paper
from jifem.io import checks
from jifem.materials import isotropic
from jifem.section_fits import sites_matrix
from jifem.sections import tube
from jifem.section_fits import FORMS
from jifem.sensors import Sites, sites_from_degrees

__all__ = ["FORM_BY_COUNT", "LayoutWarning", "read_layout_file", "fit_cond", "resolve_layout"]

#: Default form of a layout file by its number of gratings (the forms' parameter counts).
FORM_BY_COUNT = {n: form for form, n in FORMS.items()}


class LayoutWarning(UserWarning):
    """A layout file that reads, but likely not as its user meant (radians, a near-singular
    fit)."""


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
    what = "member, x_over_L, theta_deg, beta_deg" if width == 4 else \
        "x_over_L, theta_deg, beta_deg"
    if not text.strip():
        raise ValueError(f"{path}: the layout file is empty (rows of [{what}])")
    rows = None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as err:
        if text.lstrip()[:1] in "[{":
            raise ValueError(f"{path}: not valid JSON: {err.msg} at line {err.lineno}, column "
                             f"{err.colno}") from None
        obj = None
    if obj is not None:
        rows = obj.get("layout") if isinstance(obj, dict) else obj
        if rows is None:
            raise ValueError(f"{path}: a JSON layout file needs a 'layout' list of "
                             f"[{what}] rows")
        if not isinstance(rows, list):
            raise ValueError(f"{path}: the layout must be a list of [{what}] rows, got "
                             f"{type(rows).__name__}")
        for i, r in enumerate(rows):
            if not (isinstance(r, list) and len(r) == width
                    and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                            for v in r)):
                raise ValueError(f"{path}: row {i} must be a list of {width} numbers [{what}], "
                                 f"got {r!r}")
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
        raise ValueError(f"{path}: expected rows of [{what}], got shape "
                         f"{arr.shape}")
    _check_rows(arr, path, width)
    return arr


def _check_rows(arr: np.ndarray, path, width: int) -> None:
    """Every row's x_over_L in [0, 1] and its angles in their documented ranges, the row named;
    a likely-radians set of angles warned about (jifem.io.checks)."""
    c = width - 3
    names = ("x_over_L", "theta_deg", "beta_deg")
    for i, r in enumerate(arr):
        x, theta, beta = r[c:]
        bad = [n for n, v in zip(names, r[c:]) if not np.isfinite(v)]
        if bad:
            raise ValueError(f"{path}: row {i} ({r.tolist()}): {bad[0]} is not a finite number")
        if not 0.0 <= x <= 1.0:
            hint = (f"; it looks like mm: x_over_L is the position over the member's length"
                    if x >= 2.0 else "")
            member = f" {r[0]:g}" if c else ""
            raise ValueError(f"{path}: row {i} puts a grating outside its member{member} "
                             f"(x_over_L = {x:g}; it must lie in [0, 1]){hint}")
        for key, v in (("theta_deg", theta), ("beta_deg", beta)):
            checks.angle_range(float(v), key, f"{path}: row {i}")
    if checks.likely_radians(arr[:, c + 1:]):
        warnings.warn(checks.radians_message(f"{path}", arr[:, c + 1:]), LayoutWarning,
                      stacklevel=3)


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
    if not pathlib.Path(layout).exists():
        raise ValueError(f"layout {layout!r}: neither a Table 1 name "
                         f"({', '.join(sorted(paper.LAYOUTS))}) nor an existing file")
    rows = read_layout_file(layout)
    if form is None:
        if rows.shape[0] not in FORM_BY_COUNT:
            raise ValueError(f"{layout}: {rows.shape[0]} gratings; give --form end|distributed")
        form = FORM_BY_COUNT[rows.shape[0]]
    if rows.shape[0] < FORMS[form]:
        raise ValueError(f"{layout}: the {form!r} form needs at least {FORMS[form]} gratings, the "
                         f"file has {rows.shape[0]}")
    sites = sites_from_degrees(rows, paper.LENGTH)
    c = fit_cond(sites, form)
    if not c <= checks.NEAR_SINGULAR_COND:
        warnings.warn(f"{layout}: the layout's grating fit is near-singular (scaled condition "
                      f"number {c:.3g}; Table 1's layouts: 4 to 640): its reconstructions "
                      "amplify strain errors; spread the gratings around the tube and along "
                      "it (angles are in degrees)", LayoutWarning, stacklevel=2)
    return layout, sites, form, rows


def fit_cond(sites: Sites, form: str) -> float:
    """Scaled condition number of the grating fit of ``sites`` on the paper's tube
    (:func:`jifem.conditioning.cond` of the sensor map A)."""
    section = tube(paper.RADIUS, paper.THICKNESS)
    A = sites_matrix(sites, section, isotropic(paper.YOUNG, paper.POISSON), form)
    return float(conditioning.cond(A))
