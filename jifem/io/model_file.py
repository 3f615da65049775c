"""The model file of ``jifem sense``: a strict reader (docs/model-file.md).

A model file (TOML, or JSON with the same keys) describes the inverse frame, its gratings and the
strain file's unit. Every table and key is listed in :data:`jifem.io.schema.SCHEMA`;
the reader refuses anything else, naming the nearest valid name, and checks values against the
stated units (lengths mm, moduli MPa, angles deg, wavelengths nm). Errors name the table and key
as the user wrote them.
"""

from __future__ import annotations

import difflib
import json
import math
import re
import warnings
from typing import NamedTuple

import numpy as np

from jifem.config import warn_if_x32
from jifem.frame import DOF_NAMES, SUPPORTS, Frame, default_orientation, make_frame
from jifem.inverse.elements import MIN_STATIONS
from jifem.inverse.observability import check_observable, describe, null_dims, observability
from jifem.inverse.operator import build_operator
from jifem.inverse.plan import SOLVES, SOURCES, InverseOperator
from jifem.io import checks
from jifem.io.model_forward import DEFAULT_ELEMENTS, ForwardSpec, LoadCase
from jifem.io.schema import (E_RANGE_MPA, G_TOLERANCE, MAX_SLENDERNESS, REQUIRED,
                             SCHEMA, TABLES, UNITS, WAVELENGTH_RANGE_NM)
from jifem.materials import isotropic
from jifem.sections import solid_circle, tube
from jifem.sensors import SENSOR_KINDS, PointSensors, Sites, make_point_sensors, make_sites

__all__ = ["MonitorModel", "parse_model", "load_model", "check_unit", "model_operator",
           "output_columns"]

class MonitorModel(NamedTuple):
    """A model file, parsed and checked.

    Attributes:
      frame: the inverse :class:`~jifem.frame.Frame`. sites: :class:`~jifem.sensors.Sites`.
      names: grating names in site order. forms: per member. elements: per member, None where
        the file gives none (the inverse plan's default). solve: str.
      points: (member, x_mm) list; point_names: their names.
      unit: default unit of the strain file. wavelength0: (n_sites,) nm or None.
      reference: name of the temperature-reference column or None; reference0: its nm.
      index_columns: names of strain-file columns carried to the output (labels, time).
      source: the file it was read from ("" when parsed from a dict).
      supports: {node: support} as written in ``[supports]``.
      section_names: per inverse member, its ``[sections.<name>]``.
      forward: :class:`~jifem.io.model_forward.ForwardSpec` (the forward tables; empty
        extras when the file has none: the forward frame is the inverse one, cut into elements).
      loads: tuple of :class:`~jifem.io.model_forward.LoadCase` (``[[loads]]``).
      checks_off: the checks of :mod:`jifem.io.checks` the file silences (``[checks] off``).
      drop: names of gratings not read (``[strains] drop``; docs/faults.md).
      sensors: :class:`~jifem.sensors.PointSensors` of ``[[sensors]]`` (displacement and
        rotation sensors) or None; sensor_names: their names, the strain file's columns of their
        readings (mm or rad), in the order of the operator's input after the gratings.
    """

    frame: Frame
    sites: Sites
    names: tuple
    forms: tuple
    elements: tuple
    solve: str
    points: list
    point_names: tuple
    unit: str
    wavelength0: np.ndarray | None
    reference: str | None
    reference0: float | None
    index_columns: tuple = ()
    source: str = ""
    supports: dict | None = None
    section_names: tuple = ()
    forward: ForwardSpec | None = None
    loads: tuple = ()
    checks_off: frozenset = frozenset()
    drop: tuple = ()
    sensors: PointSensors | None = None
    sensor_names: tuple = ()


def _bad(msg: str):
    return ValueError(f"model file: {msg}")


def _suggest(word: str, choices) -> str:
    lower = {str(c).lower(): str(c) for c in choices}
    close = difflib.get_close_matches(str(word).lower(), list(lower), n=1, cutoff=0.6)
    return f"; did you mean {lower[close[0]]!r}?" if close else ""


def _table(d, table: str, where: str) -> dict:
    """``d`` checked as the table ``table`` of SCHEMA: no unknown key, every required one."""
    if not isinstance(d, dict):
        raise _bad(f"{where} must be a table, got {d!r}")
    keys = SCHEMA[table]
    for k in d:
        if k not in keys:
            top = (" (a top-level key must come before the first table)"
                   if k in SCHEMA["(top level)"] else "")
            raise _bad(f"{where} has no key {k!r}{_suggest(k, keys)} (its keys: "
                       f"{', '.join(keys)}){top}")
    for k, spec in keys.items():
        if spec.default is REQUIRED and k not in d:
            unit = f", {spec.unit}" if spec.unit else ""
            raise _bad(f"{where} needs {k!r} ({spec.type}{unit})")
    return d



def _member_nodes(m: dict, where: str, n_nodes: int, which: str) -> list[int]:
    """A member's [start, end] node indices, checked against the n_nodes nodes there are."""
    c = m["nodes"]
    if not (isinstance(c, list) and len(c) == 2):
        raise _bad(f"{where} nodes must be [start, end] node indices, got {c!r}")
    c = [_integer(n, where, "nodes") for n in c]
    bad = [n for n in c if not 0 <= n < n_nodes]
    if bad:
        raise _bad(f"{where} nodes = {c}: no node {bad[0]} (nodes are 0 to {n_nodes - 1}{which})")
    return c

def _entries(d, key: str) -> list:
    """The array of tables ``[[key]]``."""
    v = d.get(key, [])
    if not isinstance(v, list) or not all(isinstance(e, dict) for e in v):
        raise _bad(f"{key!r} must be an array of tables [[{key}]], got {v!r}")
    return v


def _number(v, where: str, key: str, unit: str = "") -> float:
    u = f" ({unit})" if unit else ""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _bad(f"{where} {key} must be a number{u}, got {v!r}")
    f = float(v)
    if not math.isfinite(f):
        raise _bad(f"{where} {key} must be finite{u}, got {v!r}")
    return f


def _integer(v, where: str, key: str) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not float(v).is_integer():
        raise _bad(f"{where} {key} must be an integer index, got {v!r}")
    return int(v)


def _string(v, where: str, key: str) -> str:
    if not isinstance(v, str) or not v.strip():
        raise _bad(f"{where} {key} must be a non-empty string, got {v!r}")
    return v.strip()


def _choice(v, choices, where: str, key: str) -> str:
    v = _string(v, where, key)
    if v not in choices:
        raise _bad(f"{where} {key} = {v!r} is not one of {', '.join(map(repr, choices))}"
                   f"{_suggest(v, choices)}")
    return v


def _vectors(v, n: int, where: str, key: str) -> np.ndarray:
    """A list of length-``n`` numeric lists (or one of them), as float array."""
    rows = v if isinstance(v, list) and v and isinstance(v[0], list) else [v]
    for r in rows:
        if not isinstance(r, list) or len(r) != n:
            raise _bad(f"{where} {key} must hold [{', '.join('xyz'[:n]) if n == 3 else '...'}] "
                       f"lists of {n} numbers, got {r!r}")
        for c in r:
            _number(c, where, key)
    return np.asarray(rows, float)


def _top(d: dict) -> None:
    if not isinstance(d, dict):
        raise _bad(f"expected a table of keys, got {type(d).__name__}")
    keys = SCHEMA["(top level)"]
    for k, v in d.items():
        if k in keys or k in TABLES:
            continue
        if isinstance(v, dict) or (isinstance(v, list) and v and isinstance(v[0], dict)):
            written = f"[{k}]" if isinstance(v, dict) else f"[[{k}]]"
            names = [t.replace(".NAME", ".<name>") for t in TABLES.values()]
            close = difflib.get_close_matches(k.lower(), list(TABLES), n=1, cutoff=0.6)
            hint = f"; did you mean {names[list(TABLES).index(close[0])]}?" if close else ""
            raise _bad(f"unknown table {written}{hint} (tables: {', '.join(names)})")
        raise _bad(f"unknown top-level key {k!r}{_suggest(k, keys)} (top-level keys: "
                   f"{', '.join(keys)})")
    for k in keys:
        if keys[k].default is REQUIRED and k not in d:
            raise _bad(f"the file needs the top-level key {k!r} ({keys[k].type}, {keys[k].unit})")
    for t in ("material", "sections", "members", "gratings"):
        if t not in d:
            raise _bad(f"the file needs the table {TABLES[t].replace('.NAME', '.<name>')}")


def _material(m: dict):
    m = _table(m, "[material]", "[material]")
    E = _number(m["E"], "[material]", "E", "MPa")
    nu = _number(m["nu"], "[material]", "nu")
    lo, hi = E_RANGE_MPA
    if not lo <= E <= hi:
        guess = ("; it looks like Pa: write E = {:.6g} (MPa)".format(E / 1e6) if lo <= E / 1e6 <= hi
                 else "; it looks like GPa: write E = {:.6g} (MPa)".format(E * 1e3)
                 if lo <= E * 1e3 <= hi else "")
        raise _bad(f"[material] E = {E:.6g} MPa is not a plausible Young's modulus (moduli are in "
                   f"MPa = N/mm^2, {lo:g} to {hi:g} MPa){guess}")
    if not -1.0 < nu < 0.5:
        raise _bad(f"[material] nu = {nu:g} must lie in (-1, 0.5) (Poisson's ratio, e.g. 0.3)")
    G_iso = E / (2.0 * (1.0 + nu))
    G = None
    if "G" in m:
        G = _number(m["G"], "[material]", "G", "MPa")
        if not abs(G / G_iso - 1.0) <= G_TOLERANCE:
            raise _bad(f"[material] G = {G:.6g} MPa contradicts E = {E:.6g} MPa and nu = {nu:g}, "
                       f"which give G = E / (2 (1 + nu)) = {G_iso:.6g} MPa for an isotropic "
                       f"material (more than {G_TOLERANCE:.0%} apart); correct G or leave it out "
                       "to derive it")
    return isotropic(E, nu, G)


def _section(name: str, s: dict):
    where = f"[sections.{name}]"
    s = _table(s, "[sections.NAME]", where)
    R = _number(s["R"], where, "R", "mm")
    if not R > 0.0:
        raise _bad(f"{where} R = {R:g} mm must be positive")
    solid = s.get("solid", False)
    if not isinstance(solid, bool):
        raise _bad(f"{where} solid must be true or false, got {solid!r}")
    k2 = None
    if "k2" in s:
        k2 = _number(s["k2"], where, "k2")
        if not 0.0 < k2 <= 1.0:
            raise _bad(f"{where} k2 = {k2:g} must lie in (0, 1] (shear correction factor)")
    try:
        if solid:
            if "t" in s:
                raise _bad(f"{where} is solid: it has no wall thickness t")
            return solid_circle(R, *([k2] if k2 is not None else []))
        if "t" not in s:
            raise _bad(f"{where} needs 't' (wall thickness, mm), or solid = true for a rod")
        t = _number(s["t"], where, "t", "mm")
        if not 0.0 < t < R:
            raise _bad(f"{where} t = {t:g} mm must lie in 0 < t < R = {R:g} mm (for a solid rod "
                       "write solid = true)")
        return tube(R, t, k2)
    except ValueError as err:
        if str(err).startswith("model file:"):
            raise
        raise _bad(f"{where}: {err}") from None


def _supports(sup, n_nodes: int) -> dict:
    if not isinstance(sup, dict):
        raise _bad(f"[supports] must be a table of node index = support, got {sup!r}")
    out = {}
    for k, v in sup.items():
        if not (str(k).isdigit() and int(k) < n_nodes):
            raise _bad(f"[supports] key {k!r} is not a node index (0 to {n_nodes - 1})")
        if isinstance(v, str):
            _choice(v, tuple(SUPPORTS), "[supports]", str(k))
        elif not (isinstance(v, list) and len(v) == 6 and all(isinstance(b, bool) for b in v)):
            raise _bad(f"[supports] {k} must be one of {', '.join(map(repr, SUPPORTS))} or 6 "
                       f"booleans (u, v, w, theta_x, theta_y, theta_z held), got {v!r}")
        out[int(k)] = v
    return out


def _on_member(x: float, member: int, lengths: np.ndarray, where: str) -> float:
    L = float(lengths[member])
    if not -1e-9 * L <= x <= L * (1 + 1e-9):
        raise _bad(f"{where}: x = {x:g} mm lies outside member {member} (L = {L:.6g} mm); x is "
                   "measured from the member's first node and must lie in 0 <= x <= L")
    return min(max(x, 0.0), L)


def _member_index(v, n_members: int, where: str) -> int:
    m = _integer(v, where, "member")
    if not 0 <= m < n_members:
        raise _bad(f"{where}: member = {m} does not exist (the file has {n_members} [[members]], "
                   f"0 to {n_members - 1})")
    return m


def _entry(table: str, i: int, e: dict) -> str:
    name = e.get("name") if isinstance(e, dict) else None
    return f"[[{table}]] entry {i}" + (f" (name = {name!r})" if isinstance(name, str) else "")


def _wavelength(v, where: str, key: str) -> float:
    lam = _number(v, where, key, "nm")
    lo, hi = WAVELENGTH_RANGE_NM
    if not lo <= lam <= hi:
        raise _bad(f"{where} {key} = {lam:g} nm is not a plausible Bragg wavelength ({lo:g} to "
                   f"{hi:g} nm); wavelengths are in nm")
    return lam


def parse_model(d: dict) -> MonitorModel:
    """:class:`MonitorModel` from a parsed model dict (see :data:`SCHEMA`).

    Raises:
      ValueError: naming the table and key at fault: an unknown table or key (with the nearest
        valid name), a missing one, a value of the wrong type, outside its member or implausible
        for its unit, or contradicting another (G against E and nu).
    """
    warn_if_x32("jifem.io.model_file.parse_model")
    _top(d)
    ck = _table(d.get("checks", {}), "[checks]", "[checks]")
    try:
        off = checks.check_names(ck.get("off", []), "[checks]")
    except ValueError as err:
        raise _bad(str(err)) from None
    solve = _choice(d.get("solve", "global"), SOLVES, "the top-level key", "solve")
    nodes = _vectors(d["nodes"], 3, "the top-level key", "nodes")
    n_nodes = nodes.shape[0]
    material = _material(d["material"])
    if not isinstance(d["sections"], dict) or not d["sections"]:
        raise _bad("the file needs at least one [sections.<name>] table")
    sections = {name: _section(name, s) for name, s in d["sections"].items()}
    members = _entries(d, "members")
    if not members:
        raise _bad("the file needs at least one [[members]] entry")
    conn, secs, forms, elements, orient, snames = [], [], [], [], [], []
    for i, m in enumerate(members):
        where = f"[[members]] entry {i}"
        _table(m, "[[members]]", where)
        c = _member_nodes(m, where, n_nodes, "")
        conn.append(c)
        sname = _string(m["section"], where, "section")
        if sname not in sections:
            raise _bad(f"{where} section = {sname!r} is not a [sections.<name>] table"
                       f"{_suggest(sname, sections)} (sections: {', '.join(sections)})")
        secs.append(sections[sname])
        snames.append(sname)
        forms.append(_choice(m.get("form", "distributed"), SOURCES, where, "form"))
        elements.append(None if "element" not in m
                        else _choice(m["element"], tuple(MIN_STATIONS), where, "element"))
        orient.append(None if "orientation" not in m
                      else _vectors(m["orientation"], 3, where, "orientation")[0])
    conn_a = np.asarray(conn)
    lengths = np.linalg.norm(nodes[conn_a[:, 1]] - nodes[conn_a[:, 0]], axis=1)
    for i, (L, s) in enumerate(zip(lengths, secs)):
        if L > MAX_SLENDERNESS * float(s.R):
            raise _bad(f"[[members]] entry {i}: R = {float(s.R):g} mm is implausibly small for a "
                       f"member of L = {L:.6g} mm (L/R > {MAX_SLENDERNESS:g}); lengths are in mm")
    if "short-member" not in off:
        try:
            checks.short_members(lengths, [float(s.R) for s in secs],
                                 lambda i: f"[[members]] entry {i} (section {snames[i]!r})")
        except ValueError as err:
            raise _bad(str(err)) from None
    orientation = None
    if any(o is not None for o in orient):
        orientation = [o if o is not None else default_orientation(nodes[c[1]] - nodes[c[0]])
                       for o, c in zip(orient, conn)]
    supports = _supports(d.get("supports", {}), n_nodes)
    try:
        frame = make_frame(nodes, conn, secs, material, orientation, supports)
    except ValueError as err:
        raise _bad(str(err)) from None

    gr = _entries(d, "gratings")
    if not gr:
        raise _bad("the file needs at least one [[gratings]] entry")
    names, x, theta, beta, member, wl0 = [], [], [], [], [], []
    for i, g in enumerate(gr):
        where = _entry("gratings", i, g)
        _table(g, "[[gratings]]", where)
        names.append(_string(g["name"], where, "name"))
        member.append(_member_index(g["member"], len(members), where))
        x.append(_on_member(_number(g["x"], where, "x", "mm"), member[-1], lengths, where))
        for key, out in (("theta", theta), ("beta", beta)):
            try:
                out.append(checks.angle_range(_number(g[key], where, key, "deg"), key, where))
            except ValueError as err:
                raise _bad(str(err)) from None
        wl0.append(None if "wavelength0" not in g else _wavelength(g["wavelength0"], where,
                                                                   "wavelength0"))
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise _bad(f"[[gratings]]: duplicate name(s) {dup}")
    given = [w is not None for w in wl0]
    if any(given) and not all(given):
        raise _bad(f"{_entry('gratings', given.index(False), gr[given.index(False)])} needs "
                   "'wavelength0' (nm): give it on every grating or on none")
    if "radian-angles" not in off and checks.likely_radians(theta + beta):
        raise _bad(checks.radians_message("[[gratings]] theta and beta", theta + beta)
                   + '; write degrees, or if these are degrees silence the check with '
                   '[checks] off = ["radian-angles"] (docs/checks.md)')
    sites = make_sites(x, np.deg2rad(theta), np.deg2rad(beta), member)

    st = _table(d.get("strains", {}), "[strains]", "[strains]")
    unit = _choice(st.get("unit", "microstrain"), tuple(UNITS), "[strains]", "unit")
    reference = None if "reference" not in st else _string(st["reference"], "[strains]",
                                                           "reference")
    reference0 = None if "reference0" not in st else _wavelength(st["reference0"], "[strains]",
                                                                 "reference0")
    if reference is not None and reference0 is None:
        raise _bad(f"[strains] reference = {reference!r} needs reference0, the reference grating's "
                   "unstrained wavelength (nm)")
    idx = st.get("index_columns", [])
    idx = [idx] if isinstance(idx, str) else idx
    if not isinstance(idx, list):
        raise _bad(f"[strains] index_columns must be a string or an array of strings, got {idx!r}")
    idx = [_string(c, "[strains]", "index_columns") for c in idx]
    clash = [c for c in idx + ([reference] if reference else []) if c in names]
    if clash or len(set(idx)) != len(idx) or (reference and reference in idx):
        raise _bad(f"[strains]: the reference and index columns must be distinct from each other "
                   f"and from the grating names, got reference = {reference!r}, index_columns = "
                   f"{idx}")

    drop = st.get("drop", [])
    drop = [drop] if isinstance(drop, str) else drop
    if not isinstance(drop, list):
        raise _bad(f"[strains] drop must be a string or an array of strings, got {drop!r}")
    drop = [_string(c, "[strains]", "drop") for c in drop]
    unknown = [c for c in drop if c not in names]
    if unknown:
        raise _bad(f"[strains] drop = {unknown} names no grating{_suggest(unknown[0], names)} "
                   f"(the gratings are {names})")

    pts = _entries(d, "points")
    points, pnames = [], []
    for i, p in enumerate(pts):
        where = _entry("points", i, p)
        _table(p, "[[points]]", where)
        pm = _member_index(p["member"], len(members), where)
        points.append((pm, _on_member(_number(p["x"], where, "x", "mm"), pm, lengths, where)))
        pnames.append(_string(p["name"], where, "name") if "name" in p else f"point{i}")
    labels = [f"node{i}" for i in range(n_nodes)] + pnames
    dup = sorted({n for n in labels if labels.count(n) > 1})
    if dup:
        raise _bad(f"[[points]]: name(s) {dup} used twice (nodes are named node0, node1, ...)")
    sensors, snames_ = _sensors(d, len(members), lengths)
    clash = sorted(set(snames_) & (set(names) | set(idx) | ({reference} if reference else set())))
    if clash:
        raise _bad(f"[[sensors]]: name(s) {clash} are also a grating, reference or index column; "
                   "every column of the strain file needs its own name")
    forward = _forward(d, n_nodes, len(members), sections)
    loads = _loads(d, n_nodes + forward.nodes.shape[0], forward.elements.size)
    return MonitorModel(supports=supports, section_names=tuple(snames), forward=forward,
                        loads=loads,
                        frame=frame, sites=sites, names=tuple(names), forms=tuple(forms),
                        elements=tuple(elements), solve=solve, points=points,
                        point_names=tuple(pnames), unit=unit,
                        wavelength0=None if not any(given) else np.asarray(wl0),
                        reference=reference, reference0=reference0, index_columns=tuple(idx),
                        checks_off=off, drop=tuple(dict.fromkeys(drop)), sensors=sensors, sensor_names=snames_)


def _sensors(d: dict, n_members: int, lengths: np.ndarray) -> tuple:
    """The ``[[sensors]]`` entries: (PointSensors or None, names)."""
    entries = _entries(d, "sensors")
    if not entries:
        return None, ()
    names, kinds, member, x, direction, sigma = [], [], [], [], [], []
    for i, e in enumerate(entries):
        where = _entry("sensors", i, e)
        _table(e, "[[sensors]]", where)
        names.append(_string(e["name"], where, "name"))
        kinds.append(_choice(e["kind"], SENSOR_KINDS, where, "kind"))
        member.append(_member_index(e["member"], n_members, where))
        x.append(_on_member(_number(e["x"], where, "x", "mm"), member[-1], lengths, where))
        v = _vectors(e["direction"], 3, where, "direction")
        n = float(np.linalg.norm(v[0])) if v.shape[0] == 1 else 0.0
        if v.shape[0] != 1 or not abs(n - 1.0) <= 1e-6:
            raise _bad(f"{where} direction = {e['direction']!r} must be a unit vector [x, y, z] in "
                       f"global axes (its length is {n:.6g})")
        direction.append(v[0] / n)
        unit = "mm" if kinds[-1] == "displacement" else "rad"
        sg = _number(e["sigma"], where, "sigma", unit)
        if not sg > 0.0:
            raise _bad(f"{where} sigma = {sg:g} {unit} must be positive (one standard deviation "
                       "of the reading)")
        sigma.append(sg)
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise _bad(f"[[sensors]]: duplicate name(s) {dup}")
    return make_point_sensors(kinds, member, x, np.asarray(direction), sigma), tuple(names)


def _count(v, where: str, key: str) -> int:
    n = _integer(v, where, key)
    if n < 1:
        raise _bad(f"{where} {key} = {n} must be a positive number of elements")
    return n


def _forward(d: dict, n_nodes: int, n_inverse: int, sections: dict) -> ForwardSpec:
    """The ``[forward]`` and ``[[forward_members]]`` tables (empty extras when absent)."""
    fw = _table(d.get("forward", {}), "[forward]", "[forward]")
    extra = (np.zeros((0, 3)) if "nodes" not in fw
             else _vectors(fw["nodes"], 3, "[forward]", "nodes"))
    n_all = n_nodes + extra.shape[0]
    default = _count(fw.get("elements", DEFAULT_ELEMENTS), "[forward]", "elements")
    sup = _supports(fw.get("supports", {}), n_all)
    conn, secs, names, elements = [], [], [], [default] * n_inverse
    for i, m in enumerate(_entries(d, "forward_members")):
        where = f"[[forward_members]] entry {i}"
        _table(m, "[[forward_members]]", where)
        c = _member_nodes(m, where, n_all, ": the top-level nodes, then [forward] nodes")
        sname = _string(m["section"], where, "section")
        if sname not in sections:
            raise _bad(f"{where} section = {sname!r} is not a [sections.<name>] table"
                       f"{_suggest(sname, sections)} (sections: {', '.join(sections)})")
        conn.append(c)
        secs.append(sections[sname])
        names.append(sname)
        elements.append(_count(m.get("elements", default), where, "elements"))
    return ForwardSpec(nodes=extra, members=np.asarray(conn, np.int64).reshape(-1, 2),
                       sections=tuple(secs), section_names=tuple(names),
                       elements=np.asarray(elements, np.int64), supports=sup)


def _rows(v, where: str, key: str, widths, n_index: int, what: str, unit: str) -> np.ndarray:
    """Rows [index, numbers...] of a load key, each of a length in ``widths``."""
    if not isinstance(v, list) or not all(isinstance(r, list) for r in v):
        raise _bad(f"{where} {key} must be an array of rows, got {v!r}")
    out = []
    for r in v:
        if len(r) not in widths:
            raise _bad(f"{where} {key}: row {r!r} must hold {' or '.join(map(str, widths))} "
                       f"numbers ([{what}, ...] in {unit})")
        i = _integer(r[0], where, key)
        if not 0 <= i < n_index:
            raise _bad(f"{where} {key}: {what} {i} does not exist ({what}s are 0 to "
                       f"{n_index - 1})")
        out.append([float(i)] + [_number(c, where, key, unit) for c in r[1:]]
                   + [0.0] * (max(widths) - len(r)))
    return np.asarray(out, float).reshape(-1, max(widths))


def _loads(d: dict, n_nodes: int, n_members: int) -> tuple:
    """The ``[[loads]]`` entries (members: the [[members]] first, then [[forward_members]])."""
    cases = []
    for i, e in enumerate(_entries(d, "loads")):
        where = _entry("loads", i, e)
        _table(e, "[[loads]]", where)
        nodal = _rows(e.get("nodal", []), where, "nodal", (4, 7), n_nodes, "node", "N, N mm")
        dist = _rows(e.get("distributed", []), where, "distributed", (4,), n_members, "member",
                     "N/mm")
        cases.append(LoadCase(name=_string(e["name"], where, "name"), nodal=nodal,
                              distributed=dist))
    names = [c.name for c in cases]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise _bad(f"[[loads]]: duplicate name(s) {dup}")
    return tuple(cases)


def _decode(text: str, is_json: bool) -> dict:
    """The parsed JSON (``is_json``) or TOML text; ValueError naming the format, line and
    column of a syntax error, an empty file, or TOML written in a .json file."""
    if not text.strip():
        raise ValueError(f"the file is empty (a {'JSON' if is_json else 'TOML'} model file, "
                         "docs/model-file.md)")
    if is_json:
        try:
            return json.loads(text)
        except json.JSONDecodeError as err:
            toml_like = re.search(r"^\s*(\w+\s*=|\[[\w.]+\]\s*$)", text, re.MULTILINE)
            hint = "; it looks like TOML: name the file .toml" if toml_like else ""
            raise ValueError(f"not valid JSON: {err.msg} at line {err.lineno}, column "
                             f"{err.colno}{hint}") from None
    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"not valid TOML: {err}") from None


def load_model(path) -> MonitorModel:
    """Read a TOML or JSON model file (docs/model-file.md); a byte-order mark is ignored.

    Raises:
      ValueError: naming the file, table and key at fault (see :func:`parse_model`).
      FileNotFoundError: where ``path`` does not exist.
    """
    with open(path, "rb") as fh:
        raw = fh.read()
    try:
        text = raw.decode("utf-8-sig")
        d = _decode(text, str(path).endswith(".json"))
        return parse_model(d)._replace(source=str(path))
    except ValueError as err:  # also UnicodeDecodeError, TOMLDecodeError, JSONDecodeError
        msg = str(err)
        msg = msg[len("model file:"):] if msg.startswith("model file:") else " " + msg
        raise ValueError(f"model file {path}:{msg}") from None


def check_unit(unit: str) -> str:
    """Return ``unit``; raise ValueError on an unknown one (with the nearest valid name)."""
    if unit not in UNITS:
        raise ValueError(f"unknown strain unit {unit!r}{_suggest(unit, UNITS)}; choose from "
                         f"{sorted(UNITS)}")
    return unit


def model_operator(model: MonitorModel) -> InverseOperator:
    """The checked :class:`InverseOperator` of a model.

    Raises:
      ValueError: an unsolvable layout, or a frame that its ``[supports]`` do not hold (in the
        model file's words).
    """
    try:
        null = None
        if model.sensors is not None:  # a fit under-determined by its gratings may be fixed
            null = null_dims(model.frame, model.sites, model.forms)
            if any(null):
                where = f"model file {model.source}" if model.source else "model file"
                report = check_observable(observability(
                    model.frame, model.sites, model.forms, model.sensors, model.sensor_names,
                    elements=model.elements, solve=model.solve), "its layout")
                warnings.warn(f"{where}: a section fit under-determined by its gratings, fixed by "
                              "the point sensors: " + describe(report).replace("\n", "; "),
                              stacklevel=2)
            else:
                null = None
        return build_operator(model.frame, model.sites, model.forms, elements=model.elements,
                              points=model.points, solve=model.solve, sensors=model.sensors,
                              null_dims=null)
    except ValueError as err:
        msg, where = str(err), f"model file {model.source}:" if model.source else "model file:"
        if "rigid-body" in msg:
            held = np.flatnonzero(np.asarray(model.frame.fixed).any(axis=1)).tolist()
            what = (f"[supports] (holding node(s) {held}) does not hold the frame" if held
                    else "the file has no [supports] table, so nothing holds the frame")
            raise ValueError(f"{where} {what}: it keeps rigid-body modes; hold enough nodes, e.g. "
                             '0 = "clamped" (a node index = "clamped", "pinned" or 6 booleans)'
                             ) from None
        raise ValueError(f"{where} {msg}") from None


def output_columns(model: MonitorModel) -> list:
    """Names of the displacement columns of the output (after ``sample`` and any index columns)."""
    labels = [f"node{i}" for i in range(model.frame.n_nodes)] + list(model.point_names)
    return [f"{lab}.{dof}" for lab in labels for dof in DOF_NAMES]
