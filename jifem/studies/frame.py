"""Robustness of a frame layout (``jifem robustness --model``): the RMSD (paper eq. 31) of the
reconstructed u, v, w at a model file's evaluation points, per load case, over Monte-Carlo draws
of the perturbation model (misplacement and strain noise), summarised by its 95th percentile,
mean and worst draw; the top-level "rmsd" takes the worst load case of each."""

from __future__ import annotations

import time

import jax
import numpy as np

from jifem.uncertainty import perturbation as pert
from jifem.placement import baselines as bl
from jifem.placement import criteria as rc
from jifem.placement.problem import model_problem
from jifem.placement.report import summarize_rmsd

__all__ = ["DOFS", "frame_robustness"]

DOFS = rc.DOFS


def frame_robustness(model, layout: str, *, draws: int = 1000, seed: int = 0, forms=None,
                     perturbation: pert.Perturbation | None = None) -> dict:
    """Monte Carlo of a frame layout on a model file's structure and load cases (mm).

    Args:
      model: :class:`~jifem.io.model_file.MonitorModel` with ``[[loads]]`` and
        ``[[points]]``.
      layout: "C1".."C4" (repeated per member) or a file of [member, x_over_L, theta_deg,
        beta_deg] rows (e.g. ``jifem place --model --json``'s output).
      draws: Monte-Carlo draws; seed: their PRNG seed.
      forms: one form for all members (default: the pattern's, else the model's where the
        member has enough gratings, else "end").

    Returns:
      {"rmsd", "per_load"} (:func:`jifem.placement.report.summarize_rmsd`) plus "layout",
      "forms", "draws", "seed", "seconds".
    """
    t0 = time.perf_counter()
    structure = bl.structure_of(model)
    label, sites, form = bl.resolve_layout(layout, structure)
    forms = bl.layout_forms(structure, sites, forms if forms is not None else form)
    problem = model_problem(model, forms)
    fm = rc.robust_model(problem, np.asarray(sites.member), jax.random.key(seed),
                         estimator="montecarlo", n_draws=draws, perturbation=perturbation)
    rmsd, ok = jax.jit(rc.rmsd_draws)(sites, fm)
    if not bool(ok):
        raise ValueError(f"layout {label}: the inverse operator cannot be solved with forms "
                         f"{forms}")
    out = summarize_rmsd(np.asarray(rmsd), problem.load_names)
    out.update(layout=label, forms=list(forms), draws=int(draws), seed=int(seed),
               seconds=time.perf_counter() - t0)
    return out
