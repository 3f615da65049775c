"""The forward reference of the paper's cantilever: one model, its solutions for the load cases,
the mesh as a chain and the tip values (the paper's ANSYS column).

Built once at build time and shared by the robustness study (:mod:`jifem.studies.cantilever`)
and the studies of :mod:`jifem.studies`.
"""

from __future__ import annotations

from typing import NamedTuple

from jifem.forward.recovery import Chain, make_chain
from jifem.forward.solve import ForwardModel, build_model, solve
from jifem.paper import constants as paper
from jifem.paper.structures import cantilever_loads, paper_cantilever

__all__ = ["CantileverReference", "cantilever_reference"]


class CantileverReference(NamedTuple):
    """The forward reference of the cantilever (build once, reuse for every case and layout).

    Attributes:
      model: factored forward model of the ``n_elements`` mesh.
      chain: the mesh as one chain (beam-level positions = x along the tube, mm).
      solutions: load case name -> :class:`~jifem.forward.solve.ForwardSolution`.
      tip: load case name -> (6,) tip (u, v, w, theta_x, theta_y, theta_z), mm and rad.
    """

    model: ForwardModel
    chain: Chain
    solutions: dict
    tip: dict


def cantilever_reference(n_elements: int = paper.N_ELEMENTS,
                         cases=tuple(paper.LOAD_CASES)) -> CantileverReference:
    """Build and solve the paper's cantilever for the load cases (build time).

    Args:
      n_elements: forward mesh (paper: 200; fewer for quick tests, same total loads).
      cases: load case names ("A", "B", "C").

    Examples:
      >>> ref = cantilever_reference(20, cases=("A",))
      >>> ref.tip["A"].shape
      (6,)
    """
    frame = paper_cantilever(n_elements)
    model = build_model(frame)
    sols = {c: solve(model, cantilever_loads(frame, c)) for c in cases}
    tip = {c: sols[c].displacements[-1] for c in cases}
    return CantileverReference(model=model, chain=make_chain(frame), solutions=sols, tip=tip)
