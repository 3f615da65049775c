"""Inverse frames of the paper's structures: one inverse element per member.

The layouts' sites (member, x in mm) refer to these frames; the forward (reference) meshes of
the same structures are in :mod:`jifem.forward.builders` and share their section boundaries
(:func:`jifem.frame.span_boundaries`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from jifem import paper
from jifem._typing import Array
from jifem.frame import Frame, line_frame, span_boundaries
from jifem.materials import Material
from jifem.sections import tube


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
    :func:`jifem.forward.wing_frame`; span, section_length, radius and thickness in mm."""
    b = span_boundaries(float(span), int(n_sections), section_length)
    frame = line_frame(b, tube(main_radius, thickness), material or paper.material(),
                       supports={0: "clamped"})
    eval_x = float(span) * np.arange(1, n_eval + 1) / n_eval
    return WingInverse(frame=frame, eval_x=eval_x)
