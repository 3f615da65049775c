"""The forward side of a model file: the structure where it differs from the inverse frame, and
the load cases (docs/model-file.md, tables ``[forward]``, ``[[forward_members]]``, ``[[loads]]``).

The forward frame of a model is its inverse frame's nodes and members plus ``[forward] nodes``
(numbered after the top-level ``nodes``) and ``[[forward_members]]`` (e.g. a wing's rear spar and
ribs), every member cut into ``elements`` equal forward elements, held by ``[supports]`` and
``[forward] supports``. Members of the load cases are numbered the same way: the ``[[members]]``
entries first, then the ``[[forward_members]]``. Loads act in global axes: nodal forces in N (and
moments in N mm), distributed loads in N/mm along a whole member.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from jifem.forward.assembly import Loads
from jifem.forward.member_chain import subdivide
from jifem.frame import Frame, default_orientation, make_frame
from jifem.materials import Material
from jifem.sections import CrossSection

#: Forward elements per member when the file gives none.
DEFAULT_ELEMENTS = 20


class ForwardSpec(NamedTuple):
    """The forward tables of a model file, parsed (numpy).

    Attributes:
      nodes: (k, 3) extra nodes, mm, numbered after the inverse frame's.
      members: (j, 2) extra members' node indices. sections: their sections (CrossSection).
      section_names: their section names in the file.
      elements: (n_inverse + j,) forward elements per member, inverse members first.
      supports: {node: support} of the extra supports.
    """

    nodes: np.ndarray
    members: np.ndarray
    sections: tuple
    section_names: tuple
    elements: np.ndarray
    supports: dict


class LoadCase(NamedTuple):
    """One ``[[loads]]`` entry: its name, nodal rows [node, Fx, Fy, Fz, Mx, My, Mz] (N, N mm)
    and distributed rows [member, qx, qy, qz] (N/mm), global axes."""

    name: str
    nodal: np.ndarray
    distributed: np.ndarray


def forward_frame(inverse: Frame, spec: ForwardSpec, inverse_supports: dict) -> Frame:
    """The forward frame: inverse members and nodes, the extra ones, cut into elements.

    Raises:
      ValueError: on an inconsistent frame (see :func:`jifem.frame.make_frame`).
    """
    n_inv = inverse.n_members
    nodes = np.concatenate([np.asarray(inverse.nodes), spec.nodes.reshape(-1, 3)])
    members = np.concatenate([np.asarray(inverse.members), spec.members.reshape(-1, 2)])
    sec = [CrossSection(**{f: np.asarray(getattr(inverse.section, f))[m]
                           for f in CrossSection.__dataclass_fields__}) for m in range(n_inv)]
    mat = Material(**{f: float(np.ravel(getattr(inverse.material, f))[0])
                      for f in Material.__dataclass_fields__})
    orient = [np.asarray(inverse.orientation)[m] for m in range(n_inv)]
    for a, b in spec.members:
        d = nodes[b] - nodes[a]
        orient.append(default_orientation(d / max(np.linalg.norm(d), 1e-300)))
    supports = dict(inverse_supports)
    supports.update(spec.supports)
    frame = make_frame(nodes, members, sec + list(spec.sections), mat, np.asarray(orient),
                       supports)
    return subdivide(frame, spec.elements)


def forward_loads(frame: Frame, spec: ForwardSpec, cases) -> list[Loads]:
    """:class:`~jifem.forward.assembly.Loads` of every load case on the forward frame of
    :func:`forward_frame` (a member's distributed load on all of its elements)."""
    src = np.repeat(np.arange(spec.elements.size), spec.elements)
    out = []
    for case in cases:
        nodal = np.zeros((frame.n_nodes, 6))
        for row in case.nodal:
            nodal[int(row[0]), :len(row) - 1] += row[1:]
        q = np.zeros((spec.elements.size, 3))
        for row in case.distributed:
            q[int(row[0])] += row[1:]
        out.append(Loads(nodal=nodal, member_uniform=q[src]))
    return out


def model_forward(model) -> tuple[Frame, list[Loads]]:
    """The forward frame of a :class:`~jifem.inverse.model_file.MonitorModel` and its load
    cases' :class:`~jifem.forward.assembly.Loads` (build time)."""
    frame = forward_frame(model.frame, model.forward, model.supports or {})
    return frame, forward_loads(frame, model.forward, model.loads)
