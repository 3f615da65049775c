"""Monitoring from files: a model file and a strain CSV -> displacements per sample (CSV).

Model file (TOML, or JSON with the same keys)::

    solve = "global"                      # or "sequential"; optional
    nodes = [[0, 0, 0], [660, 0, 0]]      # mm
    [material]                            # E, nu in MPa; G optional (default E / (2 (1 + nu)))
    E = 75000.0
    nu = 0.3
    [sections.spar]                       # tube: R, t (mm), optional k2; solid rod: R, solid = true
    R = 13.0
    t = 1.5
    [[members]]                           # nodes, section name, form "end"/"distributed"/"stations",
    nodes = [0, 1]                        # optional element, orientation
    section = "spar"
    form = "distributed"
    [supports]                            # node index -> "clamped" / "pinned" / 6 booleans
    0 = "clamped"
    [[gratings]]                          # name, member, x (mm), theta, beta (deg), wavelength0 (nm)
    name = "g1"
    member = 0
    x = 132.0
    theta = -120.0
    beta = 0.0
    [strains]                             # unit: "microstrain" (default), "strain" or "nm";
    unit = "microstrain"                  # for nm an optional free reference grating column
    [[points]]                            # optional output points: name, member, x (mm)
    name = "tip"
    member = 0
    x = 660.0

Strain CSV: a header of grating names (any order; plus the reference column if the model names
one), one row per sample; lines starting with ``#`` are comments, and ``# unit = nm`` there
overrides the model's unit. Output CSV: ``sample`` then ``<node or point>.<dof>`` columns, mm and
rad, global axes.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import tempfile
from typing import NamedTuple

import numpy as np

from jifem.frame import DOF_NAMES, Frame, make_frame
from jifem.inverse.operator import build_operator
from jifem.inverse.plan import InverseOperator
from jifem.materials import isotropic
from jifem.sections import solid_circle, tube
from jifem.sensors import Sites, make_sites, wavelength_to_strain

#: Strain units of the CSV and their factor to mm/mm ("nm" is converted through eq. 30).
UNITS = {"microstrain": 1e-6, "strain": 1.0, "nm": None}


class MonitorModel(NamedTuple):
    """A model file, parsed and checked.

    Attributes:
      frame: the inverse :class:`~jifem.frame.Frame`. sites: :class:`~jifem.sensors.Sites`.
      names: grating names in site order. forms, elements: per member. solve: str.
      points: (member, x_mm) list; point_names: their names.
      unit: default unit of the strain file. wavelength0: (n_sites,) nm or None.
      reference: name of the temperature-reference column or None; reference0: its nm.
    """

    frame: Frame
    sites: Sites
    names: tuple
    forms: tuple
    elements: tuple | None
    solve: str
    points: list
    point_names: tuple
    unit: str
    wavelength0: np.ndarray | None
    reference: str | None
    reference0: float | None


def _need(d, key, where):
    if key not in d:
        raise ValueError(f"model file: {where} needs {key!r}")
    return d[key]


def _number(v, what):
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"model file: {what} must be a number, got {v!r}") from None
    if not math.isfinite(f):
        raise ValueError(f"model file: {what} must be finite, got {v!r}")
    return f


def load_model(path: str) -> MonitorModel:
    """Read a TOML or JSON model file (see the module docstring).

    Raises:
      ValueError: naming the entry that is missing or wrong; FileNotFoundError.
    """
    with open(path, "rb") as fh:
        raw = fh.read()
    if str(path).endswith(".json"):
        d = json.loads(raw.decode())
    else:
        try:
            import tomllib
        except ModuleNotFoundError:  # Python < 3.11
            import tomli as tomllib
        try:
            d = tomllib.loads(raw.decode())
        except tomllib.TOMLDecodeError as err:
            raise ValueError(f"model file {path}: {err}") from None
    return parse_model(d)


def parse_model(d: dict) -> MonitorModel:
    """:class:`MonitorModel` from a parsed model dict."""
    mat = _need(d, "material", "the file")
    material = isotropic(_number(_need(mat, "E", "[material]"), "material E"),
                         _number(_need(mat, "nu", "[material]"), "material nu"),
                         None if "G" not in mat else _number(mat["G"], "material G"))
    sections = {}
    for name, s in _need(d, "sections", "the file").items():
        R = _number(_need(s, "R", f"section {name!r}"), f"section {name!r} R")
        if s.get("solid", False):
            sections[name] = solid_circle(R, *([s["k2"]] if "k2" in s else []))
        else:
            sections[name] = tube(R, _number(_need(s, "t", f"section {name!r}"), f"section {name!r} t"),
                                  s.get("k2"))
    members = _need(d, "members", "the file")
    conn, secs, forms, elements, orient = [], [], [], [], []
    for i, m in enumerate(members):
        conn.append(_need(m, "nodes", f"member {i}"))
        sname = _need(m, "section", f"member {i}")
        if sname not in sections:
            raise ValueError(f"model file: member {i} names unknown section {sname!r}")
        secs.append(sections[sname])
        forms.append(m.get("form", "distributed"))
        elements.append(m.get("element"))
        orient.append(m.get("orientation"))
    orientation = None
    if any(o is not None for o in orient):
        from jifem.frame import default_orientation
        nodes = np.asarray(d["nodes"], float)
        orientation = [o if o is not None else
                       default_orientation(nodes[c[1]] - nodes[c[0]]) for o, c in zip(orient, conn)]
    supports = {int(k): v for k, v in d.get("supports", {}).items()}
    frame = make_frame(_need(d, "nodes", "the file"), conn, secs, material, orientation, supports)
    gr = _need(d, "gratings", "the file")
    names = [str(_need(g, "name", f"grating {i}")) for i, g in enumerate(gr)]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"model file: duplicate grating name(s) {dup}")
    num = lambda g, k: _number(_need(g, k, f"grating {g.get('name')!r}"), f"grating {g.get('name')!r} {k}")  # noqa: E731
    sites = make_sites([num(g, "x") for g in gr], np.deg2rad([num(g, "theta") for g in gr]),
                       np.deg2rad([num(g, "beta") for g in gr]),
                       [int(_need(g, "member", f"grating {g['name']!r}")) for g in gr])
    wl0 = None
    if any("wavelength0" in g for g in gr):
        wl0 = np.asarray([num(g, "wavelength0") for g in gr])
    st = d.get("strains", {})
    unit = st.get("unit", "microstrain")
    check_unit(unit)
    pts = d.get("points", [])
    points = [(int(_need(p, "member", f"point {i}")), _number(_need(p, "x", f"point {i}"), f"point {i} x"))
              for i, p in enumerate(pts)]
    pnames = tuple(str(p.get("name", f"point{i}")) for i, p in enumerate(pts))
    el = None if all(e is None for e in elements) else tuple(
        e or {"end": "end"}.get(f, "distributed") for e, f in zip(elements, forms))
    return MonitorModel(frame=frame, sites=sites, names=tuple(names), forms=tuple(forms),
                        elements=el, solve=d.get("solve", "global"), points=points,
                        point_names=pnames, unit=unit, wavelength0=wl0,
                        reference=st.get("reference"), reference0=st.get("reference0"))


def check_unit(unit: str) -> str:
    """Return ``unit``; raise ValueError on an unknown one."""
    if unit not in UNITS:
        raise ValueError(f"unknown strain unit {unit!r}; choose from {sorted(UNITS)}")
    return unit


def model_operator(model: MonitorModel) -> InverseOperator:
    """The checked :class:`InverseOperator` of a model (raises ValueError if unsolvable)."""
    kw = {} if model.elements is None else {"elements": model.elements}
    return build_operator(model.frame, model.sites, model.forms, points=model.points,
                          solve=model.solve, **kw)


def output_columns(model: MonitorModel) -> list:
    """Names of the output columns after ``sample``."""
    labels = [f"node{i}" for i in range(model.frame.n_nodes)] + list(model.point_names)
    return [f"{lab}.{dof}" for lab in labels for dof in DOF_NAMES]


def _header(fh):
    unit, line_no = None, 0
    for line in fh:
        line_no += 1
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            body = s[1:].strip()
            if body.replace(" ", "").startswith("unit="):
                unit = body.split("=", 1)[1].strip()
            continue
        return next(csv.reader([line])), unit, line_no
    raise ValueError("strain file: no header row (one column per grating name)")


def _columns(header, model: MonitorModel):
    header = [h.strip() for h in header]
    expected = list(model.names) + ([model.reference] if model.reference else [])
    missing = [n for n in expected if n not in header]
    extra = [h for h in header if h not in expected]
    if missing:
        raise ValueError(f"strain file: missing column(s) {missing} (the model's gratings are "
                         f"{list(model.names)})")
    if extra:
        raise ValueError(f"strain file: unexpected column(s) {extra}; the columns must be the "
                         f"model's grating names {list(model.names)}")
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise ValueError(f"strain file: duplicate column(s) {dup}")
    order = [header.index(n) for n in model.names]
    ref = header.index(model.reference) if model.reference else None
    return order, ref, len(header)


def _to_strain(values, ref, unit, model):
    if unit == "nm":
        if model.wavelength0 is None:
            raise ValueError("strain file in nm: the model's gratings need 'wavelength0' (nm)")
        if ref is not None and model.reference0 is None:
            raise ValueError("model file: [strains] reference0 (nm) is needed with a reference column")
        return np.asarray(wavelength_to_strain(values, model.wavelength0, ref, model.reference0))
    return values * UNITS[unit]


def _progress(done, total, stream):
    if total <= 0:
        return
    frac = min(done / total, 1.0)
    n = int(30 * frac)
    stream.write(f"\r[{'#' * n}{'.' * (30 - n)}] {done}/{total} samples")
    stream.flush()


def sense(model_path: str, strains_path: str, out_path: str, chunk: int = 4096,
          progress: bool | None = None, stream=None) -> int:
    """Reconstruct every sample of a strain CSV and write the displacements CSV.

    The file is processed in chunks of ``chunk`` rows with one fixed operator G. The output goes
    to a temporary file that is renamed at the end: on any error no (partial) output is left.

    Args:
      model_path: TOML/JSON model file. strains_path: CSV. out_path: output CSV.
      chunk: rows per chunk. progress: show a text bar on ``stream`` (default stderr) when the
        file has more than one chunk (None) or always (True) / never (False).

    Returns:
      The number of samples written.

    Raises:
      ValueError: naming the row or column at fault (missing/extra column, non-numeric cell,
        unknown unit, unsolvable layout); FileNotFoundError.
    """
    stream = stream or sys.stderr
    model = load_model(model_path)
    op = model_operator(model)
    G = np.asarray(op.G)
    Gp = np.asarray(op.G_points).reshape(-1, G.shape[1])
    Gall = np.concatenate([G, Gp])  # (n_out, n_sites)
    with open(strains_path, newline="") as fh:
        total = sum(1 for line in fh if line.strip() and not line.lstrip().startswith("#")) - 1
    out_dir = os.path.dirname(os.path.abspath(out_path))
    fd, tmp = tempfile.mkstemp(prefix=".jifem-sense-", suffix=".csv", dir=out_dir)
    show = progress if progress is not None else total > chunk
    n_done = 0
    try:
        with open(strains_path, newline="") as fh, os.fdopen(fd, "w", newline="") as out:
            header, unit, line_no = _header(fh)
            unit = check_unit(unit or model.unit)
            order, ref_col, n_cols = _columns(header, model)
            w = csv.writer(out)
            w.writerow(["sample"] + output_columns(model))
            rows = []
            for line in fh:
                line_no += 1
                s = line.strip()
                if not s or s.startswith("#"):
                    continue
                cells = next(csv.reader([line]))
                if len(cells) != n_cols:
                    raise ValueError(f"strain file line {line_no}: {len(cells)} cells, the header "
                                     f"has {n_cols}")
                vals = []
                for c, cell in enumerate(cells):
                    try:
                        v = float(cell)
                    except ValueError:
                        v = math.nan
                    if not math.isfinite(v):
                        raise ValueError(f"strain file line {line_no}, column {header[c].strip()!r}: "
                                         f"{cell!r} is not a finite number")
                    vals.append(v)
                rows.append(vals)
                if len(rows) == chunk:
                    n_done = _flush(rows, order, ref_col, unit, model, Gall, w, n_done)
                    rows = []
                    if show:
                        _progress(n_done, total, stream)
            if rows:
                n_done = _flush(rows, order, ref_col, unit, model, Gall, w, n_done)
            if show:
                _progress(n_done, total, stream)
                stream.write("\n")
        os.replace(tmp, out_path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return n_done


def _flush(rows, order, ref_col, unit, model, Gall, writer, n_done):
    a = np.asarray(rows, float)
    ref = None if ref_col is None else a[:, ref_col]
    eps = _to_strain(a[:, order], ref, unit, model)  # (n_rows, n_sites) mm/mm
    u = eps @ Gall.T  # (n_rows, n_out)
    for k, row in enumerate(u):
        writer.writerow([n_done + k] + [f"{v:.10g}" for v in row])
    return n_done + len(rows)
