"""Write a model file back: :class:`~jifem.io.model_file.MonitorModel` -> dict -> TOML
(read -> write -> read gives the same model). Values are written in the file's units (mm, MPa,
deg, nm, N, N/mm) with Python's shortest round-tripping float text."""

from __future__ import annotations

import json

import numpy as np

from jifem.frame import SUPPORTS, default_orientation, member_axes
from jifem.sensors import SENSOR_KINDS

__all__ = ["model_dict", "dumps_toml", "write_model"]


def _support(row):
    row = tuple(bool(b) for b in row)
    for name, spec in SUPPORTS.items():
        if row == spec:
            return name
    return list(row)


def model_dict(model) -> dict:
    """The model as the dict :func:`~jifem.io.model_file.parse_model` reads."""
    frame = model.frame
    sec, mat = frame.section, frame.material
    d = {"solve": model.solve, "nodes": np.asarray(frame.nodes, float).tolist(),
         "material": {"E": float(np.ravel(mat.E)[0]), "nu": float(np.ravel(mat.nu)[0]),
                      "G": float(np.ravel(mat.G)[0])}}
    sections = {}

    def put(name, s):
        R, t, k2 = float(s.R), float(s.t), float(s.k2y)
        sections[name] = ({"R": R, "solid": True, "k2": k2} if t >= R
                          else {"R": R, "t": t, "k2": k2})

    n = frame.n_members
    for m in range(n):
        put(model.section_names[m], type(sec)(**{f: np.asarray(getattr(sec, f))[m]
                                                 for f in sec.__dataclass_fields__}))
    fw = model.forward
    for name, s in zip(fw.section_names, fw.sections):
        put(name, s)
    d["sections"] = sections
    _, rot = member_axes(frame, np)
    members = []
    for m in range(n):
        e = {"nodes": [int(v) for v in np.asarray(frame.members)[m]],
             "section": model.section_names[m], "form": model.forms[m]}
        if model.elements[m] is not None:
            e["element"] = model.elements[m]
        o = np.asarray(frame.orientation)[m]
        if not np.allclose(o, default_orientation(rot[m, 0])):
            e["orientation"] = o.tolist()
        members.append(e)
    d["members"] = members
    fixed = np.asarray(frame.fixed)
    d["supports"] = {str(i): _support(fixed[i]) for i in np.flatnonzero(fixed.any(axis=1))}
    st = {"unit": model.unit}
    if model.reference is not None:
        st.update(reference=model.reference, reference0=float(model.reference0))
    if model.index_columns:
        st["index_columns"] = list(model.index_columns)
    if model.drop:
        st["drop"] = list(model.drop)
    d["strains"] = st
    s = model.sites
    gr = []
    for i, name in enumerate(model.names):
        g = {"name": name, "member": int(s.member[i]), "x": float(s.x[i]),
             "theta": float(np.rad2deg(s.theta[i])), "beta": float(np.rad2deg(s.beta[i]))}
        if model.wavelength0 is not None:
            g["wavelength0"] = float(model.wavelength0[i])
        gr.append(g)
    d["gratings"] = gr
    ps = model.sensors
    if ps is not None and model.sensor_names:
        d["sensors"] = [{"name": nm, "kind": SENSOR_KINDS[int(ps.kind[i])],
                         "member": int(ps.member[i]), "x": float(ps.x[i]),
                         "direction": [float(c) for c in np.asarray(ps.direction)[i]],
                         "sigma": float(ps.sigma[i])} for i, nm in enumerate(model.sensor_names)]
    pts = [{"name": nm, "member": int(m), "x": float(x)}
           for nm, (m, x) in zip(model.point_names, model.points)]
    if pts:
        d["points"] = pts
    n_el = np.asarray(fw.elements)
    default = int(n_el[0]) if n_el.size else 20
    f = {"elements": default}
    if fw.nodes.size:
        f["nodes"] = np.asarray(fw.nodes, float).tolist()
    if fw.supports:
        f["supports"] = {str(k): v for k, v in fw.supports.items()}
    d["forward"] = f
    fm = [{"nodes": [int(a), int(b)], "section": nm, "elements": int(k)}
          for (a, b), nm, k in zip(fw.members, fw.section_names, n_el[n:])]
    if fm:
        d["forward_members"] = fm
    loads = []
    for c in model.loads:
        e = {"name": c.name}
        if len(c.nodal):
            e["nodal"] = [[int(r[0])] + [float(v) for v in r[1:]] for r in c.nodal]
        if len(c.distributed):
            e["distributed"] = [[int(r[0])] + [float(v) for v in r[1:]] for r in c.distributed]
        loads.append(e)
    if loads:
        d["loads"] = loads
    if model.checks_off:
        d["checks"] = {"off": sorted(model.checks_off)}
    return d


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    return "[" + ", ".join(_value(x) for x in v) + "]"


def _key(k: str) -> str:
    return k if k.replace("_", "").isalnum() else json.dumps(k)


def dumps_toml(d: dict, header: str = "", comments: dict | None = None,
               compact: tuple = ()) -> str:
    """TOML text of a model dict: top-level keys, tables, then arrays of tables.

    Args:
      d: the model dict (:func:`model_dict`, or one built by hand in the same layout).
      header: comment lines at the top of the file.
      comments: table name -> comment lines written before that table (before the first entry of
        an array of tables); an empty line of a comment is written as a blank line.
      compact: names of arrays of tables whose entries follow each other without blank lines.
    """
    comments = comments or {}
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    plain = {k: v for k, v in d.items() if not isinstance(v, dict) and not (
        isinstance(v, list) and v and isinstance(v[0], dict))}
    lines += [f"{_key(k)} = {_value(v)}" for k, v in plain.items()]
    for k, v in d.items():
        if k in plain:
            continue
        note = [f"# {c}" if c else "" for c in comments[k].split("\n")] if k in comments else []
        if isinstance(v, dict):
            nested = {a: b for a, b in v.items() if isinstance(b, dict) and k == "sections"}
            if nested:
                for a, b in nested.items():
                    lines += ["", *note, f"[{k}.{_key(a)}]"] + [f"{_key(x)} = {_value(y)}"
                                                               for x, y in b.items()]
                    note = []
                continue
            lines += ["", *note, f"[{k}]"] + [f"{_key(x)} = {_value(y)}" for x, y in v.items()]
        else:
            for i, e in enumerate(v):
                gap = [""] if i == 0 or k not in compact else []
                lines += gap + (note if i == 0 else []) + [f"[[{k}]]"] + [
                    f"{_key(x)} = {_value(y)}" for x, y in e.items()]
    return "\n".join(lines) + "\n"


def write_model(model, path, header: str = "") -> None:
    """Write ``model`` as TOML (or JSON for a ``.json`` path)."""
    d = model_dict(model)
    text = json.dumps(d, indent=1) if str(path).endswith(".json") else dumps_toml(d, header)
    with open(path, "w") as fh:
        fh.write(text)
