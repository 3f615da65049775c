"""The forward side of a model file: the structure where it differs from the inverse frame, and
the load cases (docs/model-file.md, tables ``[forward]``, ``[[forward_members]]``, ``[[loads]]``).

The forward frame of a model is its inverse frame's nodes and members plus ``[forward] nodes``
(numbered after the top-level ``nodes``) and ``[[forward_members]]`` (e.g. a wing's rear spar and
ribs), every member cut into ``elements`` equal forward elements, held by ``[supports]`` and
``[forward] supports``. A ``[forward]`` node that lies on an inverse member (a joint: a rib's end on
a spar that one inverse element spans) cuts that member's forward frame there: the member's
*pieces* (:func:`member_pieces`) are the stretches between its joints, each cut into ``elements``
elements; the axial misplacement of a grating and a layout's axial bounds are fractions of the
piece it lies on (the structural member between two joints), not of the inverse member. Members of the load cases are numbered the same way: the ``[[members]]``
entries first, then the ``[[forward_members]]``. Loads act in global axes: nodal forces in N (and
moments in N mm), distributed loads in N/mm along a whole member.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from jifem.forward.assembly import Loads
from jifem.forward.member_chain import subdivide
from jifem.frame import Frame, default_orientation, make_frame, member_axes
from jifem.materials import Material
from jifem.sections import CrossSection

__all__ = ["DEFAULT_ELEMENTS", "ForwardSpec", "LoadCase", "JOINT_TOL", "member_pieces",
           "forward_frame", "forward_loads", "model_forward", "model_pieces"]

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


#: Relative tolerance (of the frame's extent) of a joint lying on an inverse member.
JOINT_TOL = 1e-7


def _joints(inverse: Frame, extra_nodes) -> list:
    """Per inverse member: [(position along it in mm, node index), ...] of the extra nodes
    strictly inside it, ordered from its start (numpy)."""
    nodes = np.asarray(inverse.nodes, float)
    extra = np.asarray(extra_nodes, float).reshape(-1, 3)
    every = np.concatenate([nodes, extra])
    tol = JOINT_TOL * max(float(np.ptp(every, axis=0).max()), 1.0)
    out = []
    for a, b in np.asarray(inverse.members):
        d = nodes[b] - nodes[a]
        L = float(np.linalg.norm(d))
        rel = extra - nodes[a]
        s = rel @ (d / L)
        off = np.linalg.norm(rel - np.outer(s, d / L), axis=1)
        inside = np.flatnonzero((off <= tol) & (s > tol) & (s < L - tol))
        inside = inside[np.argsort(s[inside])]
        out.append([(float(s[i]), nodes.shape[0] + int(i)) for i in inside])
    return out


def member_pieces(inverse: Frame, extra_nodes=None) -> tuple:
    """Per inverse member, the boundaries of its pieces along it: (0, joints..., L) in mm, where
    the joints are the ``extra_nodes`` (a model's ``[forward] nodes``) lying inside it
    (numpy; tuples of floats). A member without joints is one piece, (0, L)."""
    L = np.asarray(member_axes(inverse, np)[0])
    joints = _joints(inverse, np.zeros((0, 3)) if extra_nodes is None else extra_nodes)
    return tuple((0.0, *[s for s, _ in j], float(L[m])) for m, j in enumerate(joints))


def forward_frame(inverse: Frame, spec: ForwardSpec, inverse_supports: dict) -> Frame:
    """The forward frame: inverse members (cut at their joints) and nodes, the extra ones, every
    piece and extra member cut into elements.

    Raises:
      ValueError: on an inconsistent frame (see :func:`jifem.frame.make_frame`).
    """
    n_inv = inverse.n_members
    nodes = np.concatenate([np.asarray(inverse.nodes), spec.nodes.reshape(-1, 3)])
    joints = _joints(inverse, spec.nodes)
    members, sec, orient, elements = [], [], [], []
    for m, (a, b) in enumerate(np.asarray(inverse.members)):
        chain = [int(a)] + [n for _, n in joints[m]] + [int(b)]
        section = CrossSection(**{f: np.asarray(getattr(inverse.section, f))[m]
                                  for f in CrossSection.__dataclass_fields__})
        for p, q in zip(chain[:-1], chain[1:]):
            members.append((p, q))
            sec.append(section)
            orient.append(np.asarray(inverse.orientation)[m])
            elements.append(int(spec.elements[m]))
    mat = Material(**{f: float(np.ravel(getattr(inverse.material, f))[0])
                      for f in Material.__dataclass_fields__})
    for (a, b), s, e in zip(spec.members, spec.sections, spec.elements[n_inv:]):
        d = nodes[b] - nodes[a]
        members.append((int(a), int(b)))
        sec.append(s)
        orient.append(default_orientation(d / max(np.linalg.norm(d), 1e-300)))
        elements.append(int(e))
    supports = dict(inverse_supports)
    supports.update(spec.supports)
    frame = make_frame(nodes, np.asarray(members, np.int64).reshape(-1, 2), sec, mat,
                       np.asarray(orient), supports)
    return subdivide(frame, elements)


def forward_loads(frame: Frame, spec: ForwardSpec, cases, inverse: Frame | None = None
                  ) -> list[Loads]:
    """:class:`~jifem.forward.assembly.Loads` of every load case on the forward frame of
    :func:`forward_frame` (a member's distributed load on all of its elements, on every piece of
    an inverse member cut at joints; ``inverse``: the inverse frame, needed where it has
    joints)."""
    n_inv = spec.elements.size - spec.members.shape[0]
    pieces = ([1] * n_inv if inverse is None
              else [len(p) - 1 for p in member_pieces(inverse, spec.nodes)])
    per_member = np.asarray(spec.elements[:n_inv]) * np.asarray(pieces)
    src = np.repeat(np.arange(spec.elements.size),
                    np.concatenate([per_member, spec.elements[n_inv:]]).astype(int))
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
    """The forward frame of a :class:`~jifem.io.model_file.MonitorModel` and its load
    cases' :class:`~jifem.forward.assembly.Loads` (build time)."""
    frame = forward_frame(model.frame, model.forward, model.supports or {})
    return frame, forward_loads(frame, model.forward, model.loads, model.frame)


def model_pieces(model) -> tuple:
    """:func:`member_pieces` of a model: its inverse members cut at the ``[forward]`` nodes on
    them."""
    return member_pieces(model.frame, None if model.forward is None else model.forward.nodes)
