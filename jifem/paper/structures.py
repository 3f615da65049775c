"""The paper's structures: the cantilever tube and a two-spar wing frame, as forward (reference)
meshes and as inverse frames (one inverse element per member).

Cantilever (docs/reference.md section 7): along global X from a clamp at node 0, local y = Y, local z = Z.
Load cases A, B, C as in :data:`jifem.paper.LOAD_CASES`. Cases B and C put a force on every free
node of the paper's 200-element mesh; for ``n_elements != 200`` the per-node force is scaled by
200 / n_elements, so that the total force (and, in the limit, its distribution) stays the paper's.
C's four 150 N forces go to the nodes nearest x = 0.245 L, 0.495 L, 0.745 L, 0.995 L (on the
200-element mesh these are nodes 49, 99, 149, 199 exactly).

Wing (docs/reference.md section 7, paper Section 4.2): main spar (R = 13) on the global X axis, rear spar
(R = 11.5) parallel to it at z = chord, both t = 1.5, clamped at the root; ribs between the spars
at the section boundaries. The section boundaries default to span * k / n_sections (three
sections of 666.7 mm for the 2 m spar: the paper's "L = 666 mm", rounded so that the three
inverse members reach the tip); give ``section_length`` for other boundaries (the last section
then takes the rest of the span). Loads act in global -Y (weight): the main deflection is v.

Inverse frames (:func:`cantilever_inverse_frame`, :func:`wing_inverse_frame`): the layouts' sites
(member, x in mm) refer to these; they share the forward meshes' section boundaries
(:func:`jifem.frame.span_boundaries`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from jifem._typing import Array
from jifem.forward.assembly import Loads
from jifem.frame import Frame, line_frame, make_frame, span_boundaries
from jifem.materials import Material
from jifem.paper import constants as paper
from jifem.sections import tube

__all__ = ["paper_cantilever", "cantilever_loads", "Wing", "wing_frame", "wing_loads",
           "cantilever_inverse_frame", "WingInverse", "wing_inverse_frame"]


def paper_cantilever(n_elements: int = paper.N_ELEMENTS) -> Frame:
    """The paper's cantilever tube (L = 660, R = 13, t = 1.5, E = 75 GPa, k2 = 0.531) as
    ``n_elements`` equal members along global X, clamped at node 0 (x = 0), tip = last node.

    Raises:
      ValueError: if n_elements < 1.
    """
    n = int(n_elements)
    if n < 1:
        raise ValueError(f"n_elements must be >= 1, got {n_elements}")
    return line_frame(np.linspace(0.0, paper.LENGTH, n + 1), paper.section(), paper.material(),
                      supports={0: "clamped"})


def cantilever_loads(frame: Frame, case: str) -> Loads:
    """Load case "A", "B" or "C" (docs/reference.md section 7) on a cantilever from :func:`paper_cantilever`.

    A: tip force F_Y = -100 N, F_Z = 80 N. B: F_Y = -1 N, F_Z = 1.5 N per free node. C: F_Y = +1 N
    per free node, plus F_Z = 150 N at the nodes nearest x = 0.245 L, 0.495 L, 0.745 L, 0.995 L.
    The per-node forces are for the paper's 200 free nodes; with n free nodes each is multiplied
    by 200 / n (same total).

    Args:
      frame: a straight cantilever along global X, clamped at x = 0 (the tip is the node of
        largest x).
      case: "A", "B" or "C".

    Returns:
      :class:`~jifem.forward.assembly.Loads` (nodal only).

    Raises:
      ValueError: on an unknown case.
    """
    if case not in paper.LOAD_CASES:
        raise ValueError(f"unknown load case {case!r}; choose from {sorted(paper.LOAD_CASES)}")
    spec = paper.LOAD_CASES[case]
    nodes = np.asarray(frame.nodes)
    x = nodes[:, 0] - nodes[:, 0].min()
    length = float(x.max())
    free = np.flatnonzero(~np.asarray(frame.fixed).any(axis=1))
    nodal = np.zeros((frame.n_nodes, 6))
    tip = int(np.argmax(x))
    nodal[tip, :3] += spec["tip"]
    nodal[free, :3] += np.asarray(spec["per_node"]) * (paper.N_ELEMENTS / free.size)
    for xl, force in spec["point"]:
        k = free[np.argmin(np.abs(x[free] - xl * length))]
        nodal[k, :3] += force
    return Loads(nodal=nodal, member_uniform=np.zeros((frame.n_members, 3)))


class Wing(NamedTuple):
    """A two-spar wing frame and its bookkeeping (numpy arrays).

    Attributes:
      frame: the :class:`~jifem.frame.Frame`.
      main_nodes: (n_main,) node indices of the main spar, root to tip.
      rear_nodes: (n_main,) node indices of the rear spar, root to tip.
      main_members: (n_main - 1,) member indices of the main spar, root to tip (a chain).
      rear_members: (n_main - 1,) member indices of the rear spar.
      rib_members: (n_ribs * rib_elements,) member indices of the ribs.
      boundaries: (n_sections + 1,) x of the section boundaries (rib positions), mm.
    """

    frame: Frame
    main_nodes: np.ndarray
    rear_nodes: np.ndarray
    main_members: np.ndarray
    rear_members: np.ndarray
    rib_members: np.ndarray
    boundaries: np.ndarray


def wing_frame(span: float = paper.WING["span"], n_sections: int = paper.WING["n_sections"],
               section_length: float | None = None, chord: float = 200.0,
               elements_per_section: int = 20, main_radius: float = paper.WING["main_radius"],
               rear_radius: float = paper.WING["rear_radius"],
               thickness: float = paper.WING["thickness"], rib_radius: float | None = None,
               rib_thickness: float | None = None, rib_elements: int = 1,
               material: Material | None = None) -> Wing:
    """Two tubular spars joined by tubular ribs at the section boundaries, clamped at the root.

    Args:
      span: spar length along global X, mm.
      n_sections: number of sections (ribs at their boundaries, the root included).
      section_length: length of a section, mm; default span / n_sections.
      chord: spar separation along global Z, mm.
      elements_per_section: spar elements per section.
      main_radius, rear_radius, thickness: spar tubes, mm.
      rib_radius, rib_thickness: rib tube, mm; default the rear spar's.
      rib_elements: elements per rib.
      material: default the paper's aluminium.

    Returns:
      :class:`Wing`. Nodes: main spar 0..n_main-1, then rear spar, then interior rib nodes.

    Raises:
      ValueError: on inconsistent dimensions.
    """
    b = span_boundaries(float(span), int(n_sections), section_length)
    n_el = int(elements_per_section)
    if n_el < 1 or rib_elements < 1 or chord <= 0:
        raise ValueError("elements_per_section, rib_elements and chord must be positive")
    xs = np.concatenate([np.linspace(b[k], b[k + 1], n_el + 1)[:-1] for k in range(len(b) - 1)]
                        + [[b[-1]]])
    n_main = xs.size
    zeros = np.zeros(n_main)
    main = np.stack([xs, zeros, zeros], axis=1)
    rear = np.stack([xs, zeros, zeros + chord], axis=1)
    nodes = [main, rear]
    main_nodes, rear_nodes = np.arange(n_main), n_main + np.arange(n_main)
    conn = [np.stack([main_nodes[:-1], main_nodes[1:]], 1), np.stack([rear_nodes[:-1],
                                                                      rear_nodes[1:]], 1)]
    mat = material or paper.material()
    s_main, s_rear = tube(main_radius, thickness), tube(rear_radius, thickness)
    s_rib = tube(rib_radius or rear_radius, rib_thickness or thickness)
    sections = [s_main] * (n_main - 1) + [s_rear] * (n_main - 1)
    next_node = 2 * n_main
    rib_conn = []
    for bx in b:
        i = int(np.argmin(np.abs(xs - bx)))
        chain = [main_nodes[i]]
        for j in range(1, rib_elements):
            nodes.append(np.array([[xs[i], 0.0, chord * j / rib_elements]]))
            chain.append(next_node)
            next_node += 1
        chain.append(rear_nodes[i])
        rib_conn += [(a, c) for a, c in zip(chain[:-1], chain[1:])]
    conn.append(np.asarray(rib_conn, np.int64))
    sections += [s_rib] * len(rib_conn)
    members = np.concatenate(conn)
    frame = make_frame(np.concatenate(nodes), members, sections, mat,
                       supports={int(main_nodes[0]): "clamped", int(rear_nodes[0]): "clamped"})
    n_sp = n_main - 1
    return Wing(frame=frame, main_nodes=main_nodes, rear_nodes=rear_nodes,
                main_members=np.arange(n_sp), rear_members=n_sp + np.arange(n_sp),
                rib_members=2 * n_sp + np.arange(len(rib_conn)), boundaries=b)


def wing_loads(wing: Wing, kind: str, kg: float, member_load: bool = False) -> Loads:
    """A Table 8 load step on the wing's main spar, in global -Y (weight kg * g).

    Args:
      wing: from :func:`wing_frame`.
      kind: "tip" (all on the main spar's tip node) or "distributed" (spread equally over the
        main spar's free nodes; with ``member_load=True`` as a uniform line load on its members).
      kg: mass, kg (e.g. :data:`jifem.paper.WING_TIP_KG`, :data:`~jifem.paper.WING_DISTRIBUTED_KG`).

    Returns:
      :class:`~jifem.forward.assembly.Loads`.

    Raises:
      ValueError: on an unknown kind.
    """
    frame = wing.frame
    W = float(kg) * paper.GRAVITY  # N
    nodal = np.zeros((frame.n_nodes, 6))
    uniform = np.zeros((frame.n_members, 3))
    if kind == "tip":
        nodal[wing.main_nodes[-1], 1] = -W
    elif kind == "distributed":
        if member_load:
            span = float(wing.boundaries[-1] - wing.boundaries[0])
            uniform[wing.main_members, 1] = -W / span
        else:
            free = wing.main_nodes[~np.asarray(frame.fixed)[wing.main_nodes].any(axis=1)]
            nodal[free, 1] = -W / free.size
    else:
        raise ValueError(f"unknown wing load kind {kind!r}; choose 'tip' or 'distributed'")
    return Loads(nodal=nodal, member_uniform=uniform)


def cantilever_inverse_frame() -> Frame:
    """The paper's cantilever tube as ONE member of 660 mm (nodes 0 and 1) along global X,
    clamped at node 0: the frame the inverse model and the layouts' sites refer to (member 0,
    x in mm)."""
    return line_frame(np.array([0.0, paper.LENGTH]), paper.section(), paper.material(),
                      supports={0: "clamped"})


class WingInverse(NamedTuple):
    """The inverse model of the wing's main spar.

    Attributes:
      frame: the main spar as one member per section, clamped at the root.
      eval_x: (n_eval,) positions along the main spar for the RMSD (paper eq. 31), mm.
    """

    frame: Frame
    eval_x: Array


def wing_inverse_frame(span: float = paper.WING["span"],
                       n_sections: int = paper.WING["n_sections"],
                       section_length: float | None = None, n_eval: int = 16,
                       main_radius: float = paper.WING["main_radius"],
                       thickness: float = paper.WING["thickness"],
                       material: Material | None = None) -> WingInverse:
    """The main spar as ``n_sections`` members (~666 mm), clamped at the root, with ``n_eval``
    evaluation points x = span k / n_eval, k = 1..n_eval (the paper's 16 nodes; the clamped root,
    where every displacement is zero, is left out). Same boundaries as
    :func:`wing_frame`; span, section_length, radius and thickness in mm."""
    b = span_boundaries(float(span), int(n_sections), section_length)
    frame = line_frame(b, tube(main_radius, thickness), material or paper.material(),
                       supports={0: "clamped"})
    eval_x = float(span) * np.arange(1, n_eval + 1) / n_eval
    return WingInverse(frame=frame, eval_x=eval_x)
