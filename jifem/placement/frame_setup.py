"""A model file's frame placement problem: its inverse frame, forward frame, load cases and
evaluation points (:mod:`jifem.inverse.model_forward`) as a
:class:`~jifem.placement.frame_criterion.FrameProblem`, and the paper's baseline layouts over it."""

from __future__ import annotations

import json
import pathlib

import numpy as np

from jifem import paper
from jifem.frame import member_axes
from jifem.io.model_forward import model_forward, model_pieces
from jifem.io.layout_file import read_layout_file
from jifem.placement import frame_criterion as fc
from jifem.placement import frame_layout as fl
from jifem.section_fits import FORMS


def model_problem(model, forms=None) -> fc.FrameProblem:
    """The :class:`~jifem.placement.frame_criterion.FrameProblem` of a
    :class:`~jifem.inverse.model_file.MonitorModel` (build time).

    Raises:
      ValueError: a model without ``[[loads]]`` or without ``[[points]]``, naming the file.

    ``forms`` (one per member) replaces the model's.
    """
    where = f"model file {model.source}" if model.source else "model file"
    if not model.loads:
        raise ValueError(f"{where} has no [[loads]]: placement over a frame needs its load cases "
                         "(docs/model-file.md)")
    if not model.points:
        raise ValueError(f"{where} has no [[points]]: placement over a frame needs evaluation "
                         "points for the RMSD")
    forward, loads = model_forward(model)
    forms = model.forms if forms is None else forms
    return fc.frame_problem(model.frame, forms, model.points, forward, loads,
                            [c.name for c in model.loads], solve=model.solve,
                            elements=model.elements, pieces=model_pieces(model))


def check_same_cases(problem: fc.FrameProblem, other: fc.FrameProblem, where: str = "model",
                     other_where: str = "baseline model") -> None:
    """Check that two problems share their load cases and evaluation points (by name and
    count; the baseline of one judged on the other's inverse frame).

    Raises:
      ValueError: naming what differs.
    """
    if tuple(problem.load_names) != tuple(other.load_names):
        raise ValueError(f"{other_where} has load cases {list(other.load_names)}, {where} has "
                         f"{list(problem.load_names)}: a baseline from another model needs the "
                         "same [[loads]]")
    if len(problem.points) != len(other.points):
        raise ValueError(f"{other_where} has {len(other.points)} [[points]], {where} has "
                         f"{len(problem.points)}: a baseline from another model needs the same "
                         "evaluation points")
    if not np.allclose(problem.reference, other.reference, rtol=1e-6, atol=1e-9):
        raise ValueError(f"{other_where} and {where} give different forward displacements at "
                         "the points: a baseline from another model needs the same structure, "
                         "loads and points")


def repeated_pattern(pattern: str, model) -> tuple:
    """A Table 1 pattern ("C1".."C4") repeated on every piece of every inverse member (x as
    fractions of each piece, the paper's way for the wing: on a model of one member per
    section, once per member), and its form.

    Raises:
      ValueError: an unknown pattern.
    """
    if pattern not in paper.LAYOUTS:
        raise ValueError(f"unknown pattern {pattern!r}; choose from {sorted(paper.LAYOUTS)}, or "
                         "give a layout file")
    L = np.asarray(member_axes(model.frame, np)[0])
    rows = [[m, (p[k] + r[0] * (p[k + 1] - p[k])) / L[m], *r[1:]]
            for m, p in enumerate(model_pieces(model)) for k in range(len(p) - 1)
            for r in paper.LAYOUTS[pattern]]
    return fl.sites_from_rows(np.asarray(rows, float), model.frame), paper.LAYOUT_FORM[pattern]


def layout_forms(model, sites, forms=None) -> tuple:
    """Forms per inverse member for a layout: ``forms`` (one name, or one per member) when
    given, else the model's where the member carries enough gratings for it, else "end"."""
    n = model.frame.n_members
    if forms is not None:
        return (forms,) * n if isinstance(forms, str) else tuple(forms)
    counts = np.bincount(np.asarray(sites.member), minlength=n)
    return tuple(f if counts[m] >= FORMS[f] else "end" for m, f in enumerate(model.forms))


def _file_forms(path: str, n_members: int) -> tuple | None:
    """The forms a ``jifem place --model --json`` file was searched with (its criteria's
    "forms", one per inverse member), or None (CSV, other JSON)."""
    try:
        obj = json.loads(pathlib.Path(path).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None
    forms = obj.get("criteria", {}).get("forms") if isinstance(obj, dict) else None
    if (isinstance(forms, list) and len(forms) == n_members
            and all(f in FORMS for f in forms)):
        return tuple(forms)
    return None


def resolve_frame_layout(layout: str, model) -> tuple[str, object, str | tuple | None]:
    """(label, sites grouped by member, forms or None) of ``--layout``: "C1".."C4" (the pattern
    repeated per member, and its form) or a file of rows [member, x_over_L, theta_deg,
    beta_deg] (the JSON ``jifem place --model --json`` prints, with the forms per member it was
    searched with, or CSV: None).

    Raises:
      ValueError: an unknown name, a member index that does not exist, a grating outside its
        member; FileNotFoundError.
    """
    if layout in paper.LAYOUTS:
        sites, form = repeated_pattern(layout, model)
        return f"{layout} repeated", sites, form
    if not pathlib.Path(layout).exists():
        raise FileNotFoundError(f"layout {layout!r}: neither a Table 1 name "
                                f"({', '.join(sorted(paper.LAYOUTS))}) nor a file")
    rows = read_layout_file(layout, width=4)
    sites = fl.sort_by_member(fl.sites_from_rows(rows, model.frame, layout))
    return layout, sites, _file_forms(layout, model.frame.n_members)
