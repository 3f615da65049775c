"""The layouts a search is judged against: the paper's Table 1 patterns repeated on every piece of
every inverse member, or a layout file, with the forms each was meant for."""

from __future__ import annotations

import json
import pathlib
from typing import NamedTuple

import numpy as np

from jifem import paper
from jifem.frame import member_axes
from jifem.frame import Frame
from jifem.io.model_forward import model_pieces
from jifem.io.layout_file import read_layout_file
from jifem.placement import space as sp
from jifem.section_fits import FORMS

__all__ = ["Structure", "structure_of", "repeated_pattern", "layout_forms", "resolve_layout"]


class Structure(NamedTuple):
    """What a baseline needs of a structure: the inverse frame, each member's pieces between
    joints (0, ..., L) in mm, and each member's form. A
    :class:`~jifem.placement.problem.PlacementProblem` is one too."""

    inverse: Frame
    pieces: tuple
    forms: tuple


def structure_of(model) -> Structure:
    """The :class:`Structure` of a :class:`~jifem.io.model_file.MonitorModel` (no forward
    solve)."""
    return Structure(inverse=model.frame, pieces=model_pieces(model), forms=tuple(model.forms))


def repeated_pattern(pattern: str, structure) -> tuple:
    """A Table 1 pattern ("C1".."C4") repeated on every piece of every inverse member (x as
    fractions of each piece, the paper's way for the wing: on a model of one member per
    section, once per member), and its form.

    Raises:
      ValueError: an unknown pattern.
    """
    if pattern not in paper.LAYOUTS:
        raise ValueError(f"unknown pattern {pattern!r}; choose from {sorted(paper.LAYOUTS)}, or "
                         "give a layout file")
    L = np.asarray(member_axes(structure.inverse, np)[0])
    rows = [[m, (p[k] + r[0] * (p[k + 1] - p[k])) / L[m], *r[1:]]
            for m, p in enumerate(structure.pieces) for k in range(len(p) - 1)
            for r in paper.LAYOUTS[pattern]]
    return (sp.sites_from_rows(np.asarray(rows, float), structure.inverse),
            paper.LAYOUT_FORM[pattern])


def layout_forms(structure, sites, forms=None) -> tuple:
    """Forms per inverse member for a layout: ``forms`` (one name, or one per member) when
    given, else the model's where the member carries enough gratings for it, else "end"."""
    n = structure.inverse.n_members
    if forms is not None:
        return (forms,) * n if isinstance(forms, str) else tuple(forms)
    counts = np.bincount(np.asarray(sites.member), minlength=n)
    return tuple(f if counts[m] >= FORMS[f] else "end" for m, f in enumerate(structure.forms))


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


def resolve_layout(layout: str, structure) -> tuple[str, object, str | tuple | None]:
    """(label, sites grouped by member, forms or None) of ``--layout``: "C1".."C4" (the pattern
    repeated per member, and its form) or a file of rows [member, x_over_L, theta_deg,
    beta_deg] (the JSON ``jifem place --model --json`` prints, with the forms per member it was
    searched with, or CSV: None).

    Raises:
      ValueError: an unknown name, a member index that does not exist, a grating outside its
        member; FileNotFoundError.
    """
    if layout in paper.LAYOUTS:
        sites, form = repeated_pattern(layout, structure)
        return f"{layout} repeated", sites, form
    if not pathlib.Path(layout).exists():
        raise FileNotFoundError(f"layout {layout!r}: neither a Table 1 name "
                                f"({', '.join(sorted(paper.LAYOUTS))}) nor a file")
    frame = structure.inverse
    rows = read_layout_file(layout, width=4)
    sites = sp.sort_by_member(sp.sites_from_rows(rows, frame, layout))
    return layout, sites, _file_forms(layout, frame.n_members)
