"""Robustness of a frame layout (``jifem robustness --model``): the RMSD (paper eq. 31) of the
reconstructed u, v, w at a model file's evaluation points, per load case, over Monte-Carlo draws
of the perturbation model (misplacement and strain noise), summarised by its 95th percentile,
mean and worst draw; the top-level "rmsd" takes the worst load case of each."""

from __future__ import annotations

import time

import jax
import numpy as np

from jifem.placement import frame_criterion as fc
from jifem.placement import frame_setup as fs
from jifem.uncertainty import perturbation as pert
from jifem.uncertainty.sampling import QUANTILE

DOFS = fc.DOFS


def summarize(rmsd: np.ndarray, load_names) -> dict:
    """{"rmsd": {dof: {"p95", "mean", "worst"}}, "per_load": [{"load", dof: {...}}]} of
    (n_loads, n_draws, 3) RMSD draws, mm; "rmsd" holds the worst load case of each statistic."""
    p95 = np.quantile(rmsd, QUANTILE, axis=1)
    mean, worst = rmsd.mean(axis=1), rmsd.max(axis=1)
    per_load = [{"load": name, **{d: {"p95": float(p95[i, k]), "mean": float(mean[i, k]),
                                      "worst": float(worst[i, k])} for k, d in enumerate(DOFS)}}
                for i, name in enumerate(load_names)]
    top = {d: {"p95": float(p95[:, k].max()), "mean": float(mean[:, k].max()),
               "worst": float(worst[:, k].max())} for k, d in enumerate(DOFS)}
    return {"rmsd": top, "per_load": per_load}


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
      {"rmsd", "per_load"} (:func:`summarize`) plus "layout", "forms", "draws", "seed",
      "seconds".
    """
    t0 = time.perf_counter()
    label, sites, form = fs.resolve_frame_layout(layout, model)
    forms = fs.layout_forms(model, sites, forms if forms is not None else form)
    problem = fs.model_problem(model, forms)
    fm = fc.frame_model(problem, np.asarray(sites.member), jax.random.key(seed),
                        estimator="montecarlo", n_draws=draws, perturbation=perturbation)
    rmsd, ok = jax.jit(fc.rmsd_draws)(sites, fm)
    if not bool(ok):
        raise ValueError(f"layout {label}: the inverse operator cannot be solved with forms "
                         f"{forms}")
    out = summarize(np.asarray(rmsd), problem.load_names)
    out.update(layout=label, forms=list(forms), draws=int(draws), seed=int(seed),
               seconds=time.perf_counter() - t0)
    return out
