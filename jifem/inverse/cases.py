"""The paper's reconstructions: the cantilever tip (Tables 2-4) and the wing spar (Section 4.2).

Strains come from the forward solver (:mod:`jifem.forward`, thin-wall shear-flow grating model by
default, the paper's 200-element reference mesh), the inverse model is the layout's form with one
inverse element per section, and the reference is the forward solution.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from jifem import paper
from jifem.frame import DOF_NAMES
from jifem.inverse.operator import build_operator, reconstruct
from jifem.sensors import make_sites

#: |reference| below this (mm or rad) counts as zero: no percentage error (paper eq. 28).
ZERO_TOL = 1e-6


class TipResult(NamedTuple):
    """Tip of the cantilever: iFEM, reference and errors per dof (mm, rad; dicts by DOF_NAMES).

    pct_error is 100 |ifem - ref| / |ref| (paper eq. 28), None where |ref| < ZERO_TOL.
    """

    ifem: dict
    reference: dict
    abs_error: dict
    pct_error: dict


def tip_errors(ifem, reference) -> TipResult:
    """:class:`TipResult` from two (6,) arrays."""
    ifem, ref = np.asarray(ifem, float), np.asarray(reference, float)
    err = np.abs(ifem - ref)
    pct = [None if abs(r) < ZERO_TOL else float(100 * e / abs(r)) for e, r in zip(err, ref)]
    as_dict = lambda a: dict(zip(DOF_NAMES, (float(v) for v in a)))  # noqa: E731
    return TipResult(ifem=as_dict(ifem), reference=as_dict(ref), abs_error=as_dict(err),
                     pct_error=dict(zip(DOF_NAMES, pct)))


def cantilever_tip(case: str, layout: str, solve: str = "global", n_elements: int = paper.N_ELEMENTS,
                   shear_model: str = "flow") -> TipResult:
    """Tables 2-4: iFEM tip of the paper's cantilever under load ``case`` with ``layout``.

    One inverse element of 660 mm (the layout's form and element, jifem.paper.LAYOUT_FORM),
    clamped at x = 0; strains from the forward model of ``n_elements`` elements.

    Raises:
      ValueError: on an unknown case, layout, solve or shear model.
    """
    from jifem.inverse.meshes import cantilever_inverse_frame
    from jifem.forward import (build_model, cantilever_loads,
                               locate_sites, paper_cantilever, site_strains, solve as fsolve)
    sites = paper.layout_sites(layout)
    fine = paper_cantilever(n_elements)
    model = build_model(fine)
    sol = fsolve(model, cantilever_loads(fine, case))
    inv = cantilever_inverse_frame()
    eps = site_strains(model, sol, locate_sites(fine, inv, sites), shear_model)
    op = build_operator(inv, sites, paper.LAYOUT_FORM[layout], solve=solve)
    tip = reconstruct(op, eps).nodes[-1]
    return tip_errors(tip, sol.displacements[-1])


def spar_sites(boundaries, layout: str = "C4"):
    """``layout`` (Table 1 pattern, x as a fraction of each section) on every section of a spar
    whose section boundaries are ``boundaries`` (mm): member k holds gratings 8k..8k+7 for C4."""
    xs, th, be, mem = [], [], [], []
    for m, Lm in enumerate(np.diff(np.asarray(boundaries, float))):
        s = paper.layout_sites(layout, Lm)
        xs.append(np.asarray(s.x)), th.append(np.asarray(s.theta)), be.append(np.asarray(s.beta))
        mem.append(np.full(s.n_sites, m))
    return make_sites(np.concatenate(xs), np.concatenate(th), np.concatenate(be),
                      np.concatenate(mem))


class WingResult(NamedTuple):
    """Wing main spar at the evaluation points, one row per load step.

    Attributes:
      loads: list of (kind, kg).
      eval_x: (n_eval,) mm. reference: (n_steps, n_eval, 6) forward; by_solve: {solve: (n_steps,
      n_eval, 6)} iFEM; rmsd: {solve: (n_steps, 6)} paper eq. 31 per dof.
    """

    loads: list
    eval_x: np.ndarray
    reference: np.ndarray
    by_solve: dict
    rmsd: dict


def wing_spar(loads=None, layout: str = "C4", shear_model: str = "flow",
              solves=("global", "sequential"), elements=None) -> WingResult:
    """Section 4.2: the wing frame's main spar, 8 gratings per section (``layout`` pattern),
    reconstructed section by section and globally, against the forward frame.

    Args:
      loads: sequence of (kind, kg) with kind "tip"/"distributed" (default: Table 8's first and
        last step of each kind).
      elements: inverse element per member (default the layout form's).
    """
    from jifem.inverse.meshes import wing_inverse_frame
    from jifem.forward import (build_model, locate_sites, site_strains, solve as fsolve,
                               wing_frame, wing_loads)
    loads = loads or [("tip", paper.WING_TIP_KG[0]), ("tip", paper.WING_TIP_KG[-1]),
                      ("distributed", paper.WING_DISTRIBUTED_KG[0]),
                      ("distributed", paper.WING_DISTRIBUTED_KG[-1])]
    wing = wing_frame()
    inv = wing_inverse_frame()
    model = build_model(wing.frame)
    bounds = np.asarray(inv.frame.nodes)[:, 0]
    sites = spar_sites(bounds, layout)
    fine_sites = locate_sites(wing.frame, inv.frame, sites)
    x = np.asarray(inv.eval_x)
    m = np.clip(np.searchsorted(bounds, x, side="right") - 1, 0, bounds.size - 2)
    points = [(int(k), float(xx - bounds[k])) for k, xx in zip(m, x)]
    ops = {s: build_operator(inv.frame, sites, paper.LAYOUT_FORM[layout], solve=s,
                             points=points, elements=elements) for s in solves}
    main_x = np.asarray(wing.frame.nodes)[wing.main_nodes, 0]
    refs, outs = [], {s: [] for s in solves}
    for kind, kg in loads:
        sol = fsolve(model, wing_loads(wing, kind, kg))
        eps = site_strains(model, sol, fine_sites, shear_model)
        d = np.asarray(sol.displacements)[wing.main_nodes]  # (n_main, 6)
        refs.append(np.stack([np.interp(x, main_x, d[:, k]) for k in range(6)], axis=-1))
        for s in solves:
            outs[s].append(np.asarray(reconstruct(ops[s], eps).points))
    ref = np.stack(refs)
    by = {s: np.stack(v) for s, v in outs.items()}
    rmsd = {s: np.sqrt(np.mean((v - ref) ** 2, axis=1)) for s, v in by.items()}
    return WingResult(loads=list(loads), eval_x=x, reference=ref, by_solve=by, rmsd=rmsd)
