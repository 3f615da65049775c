"""The direct placement criterion: tip reconstruction error under perturbations (docs/reference.md sections 4, 7).

For a nominal layout, every Monte-Carlo draw misplaces the gratings (:mod:`jifem.perturbation`),
reads the forward solver's exact strains at the actual sites (thin-wall shear flow, mean of the
two sides at a node), adds noise, and maps them through the fixed tip operator of the NOMINAL
layout (``jifem.inverse.cantilever_tip_operator``: the solver assumes the nominal
sites). The error of a draw is |(v, w)_reconstructed - (v, w)_forward| at the tip, mm. The
criterion is its 95th percentile over the draws (or the mean), worst over the load cases (paper:
A, B, C); minimise.

The chain of one draw (perturb -> strains -> noise -> operator) is :func:`jifem.montecarlo.outputs`,
the same as the robustness study's; the forward reference is
:func:`jifem.forward.reference.cantilever_reference`. The draws are fixed (common random
numbers), so the criterion is a deterministic function of the layout, differentiable end to end
(tip operator, forward fields at the perturbed sites, noise).
Draw columns are assigned to the gratings in order of increasing x (not row order), so the
estimate is exactly invariant under a permutation of the rows, like the quantity it estimates;
the search can then fix the tilted grating's row (see :mod:`jifem.placement.layout`).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from jifem.uncertainty import sampling as mc
from jifem import paper
from jifem.uncertainty import perturbation as pert
from jifem._typing import Array
from jifem.paper.reference import cantilever_reference
from jifem.inverse import cantilever_tip_operator
from jifem.materials import Material
from jifem.uncertainty.sampling import QUANTILE
from jifem.sections import CrossSection
from jifem.sensors import Sites

#: Draws used inside the search (the final report uses 1000, as the paper): 64, the value
#: ``jifem place --draws`` has always defaulted to, so its outputs do not change.
SEARCH_DRAWS = 64
#: Temperature of the soft maximum over load cases in the smoothed criterion, mm.
SOFT_MAX_TAU = 0.05


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class RobustModel:
    """Everything the robust criterion needs besides the layout (a pytree).

    Attributes:
      statistic: "quantile" or "mean" over the draws (static).
      form: section-strain form of the inverse fit (static).
      quantile: the quantile, e.g. 0.95.
      model: forward reference model (:class:`~jifem.forward.solve.ForwardModel`).
      solutions: forward solutions stacked over the load cases (leading axis n_cases).
      chain: the cantilever mesh as a chain (positions = x along the tube, mm).
      reference: (n_cases, 2) forward tip (v, w), mm.
      draws: :class:`~jifem.perturbation.Draws`, fixed, (n_draws, n_sites).
      perturbation: :class:`~jifem.perturbation.Perturbation`.
      section, material: of the tube (for the tip operator).
      length: tube length L, mm.
    """

    statistic: str = dataclasses.field(metadata=dict(static=True))
    form: str = dataclasses.field(metadata=dict(static=True))
    quantile: Array
    model: object
    solutions: object
    chain: object
    reference: Array
    draws: pert.Draws
    perturbation: pert.Perturbation
    section: CrossSection
    material: Material
    length: Array


def robust_model(key: Array, form: str, n_sites: int, *, n_draws: int = SEARCH_DRAWS,
                 cases=("A", "B", "C"), n_elements: int = paper.N_ELEMENTS,
                 perturbation: pert.Perturbation | None = None, statistic: str = "quantile",
                 quantile: float = QUANTILE) -> RobustModel:
    """Build the robust criterion's model for the paper's cantilever (build time).

    Args:
      key: PRNG key of the fixed draws.
      form: "end" or "distributed" inverse fit.
      n_sites: number of gratings.
      n_draws: Monte-Carlo draws (common random numbers).
      cases: load cases (paper: A, B, C).
      n_elements: forward mesh (paper: 200).
      perturbation: :class:`~jifem.perturbation.Perturbation` (default: the paper's).
      statistic: "quantile" or "mean".
      quantile: the quantile when statistic is "quantile".

    Raises:
      ValueError: on an unknown statistic or a quantile outside [0, 1].
    """
    if statistic not in ("quantile", "mean"):
        raise ValueError(f"statistic must be 'quantile' or 'mean', got {statistic!r}")
    if not 0.0 <= quantile <= 1.0:
        raise ValueError(f"quantile must lie in [0, 1], got {quantile}")
    ref = cantilever_reference(n_elements, tuple(cases))
    sols = [ref.solutions[c] for c in cases]
    stacked = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *sols)
    tip = jnp.stack([jnp.asarray(ref.tip[c][1:3]) for c in cases])
    f = jnp.result_type(float)
    return RobustModel(statistic=statistic, form=form, quantile=jnp.asarray(quantile, f),
                       model=ref.model, solutions=stacked, chain=ref.chain, reference=tip,
                       draws=pert.draw(key, n_draws, n_sites),
                       perturbation=pert.Perturbation() if perturbation is None else perturbation,
                       section=paper.section(), material=paper.material(),
                       length=jnp.asarray(paper.LENGTH, f))


def tip_error_components(sites: Sites, rm: RobustModel, reference: Array,
                         dofs: tuple[int, ...] = (1, 2)) -> tuple[Array, Array]:
    """Signed tip errors of every draw, load case and tip dof, and the layout's status.

    Args:
      sites: nominal layout (fields (n_sites,), mm, rad).
      rm: :class:`RobustModel` (its draws, forward solutions and perturbation).
      reference: (n_cases, len(dofs)) forward values of those tip dofs, mm or rad.
      dofs: tip dof indices (0..5 = u, v, w, theta_x, theta_y, theta_z), static.

    Returns:
      ((n_cases, n_draws, len(dofs)) reconstructed - forward; () bool: the operator is usable).
    """
    op = cantilever_tip_operator(sites.x, sites.theta, sites.beta, length=rm.length,
                                 section=rm.section, material=rm.material, form=rm.form)
    # Draw columns follow the gratings' x order: exact invariance under row permutations.
    rank = jnp.argsort(jnp.argsort(jax.lax.stop_gradient(sites.x)))
    d = rm.draws
    draws = pert.Draws(u=d.u[:, rank], z=d.z[:, rank], g=d.g[:, rank], tau=d.tau)
    length = jnp.broadcast_to(rm.length, sites.x.shape)
    G = op.G[jnp.asarray(dofs)]

    def case(sol, ref):
        setup = mc.MonteCarloSetup(model=rm.model, solution=sol, chain=rm.chain, s=sites.x,
                                   theta=sites.theta, beta=sites.beta, length=length,
                                   G=G, reference=ref)
        return mc.outputs(draws, setup, rm.perturbation) - ref  # (n_draws, len(dofs))

    return jax.vmap(case)(rm.solutions, reference), op.ok


def tip_error_norms(sites: Sites, rm: RobustModel) -> tuple[Array, Array]:
    """Tip error magnitude |(dv, dw)| of every draw and load case, and the layout's status.

    Args:
      sites: nominal layout (fields (n_sites,), mm, rad).
      rm: :class:`RobustModel`.

    Returns:
      ((n_cases, n_draws) |(dv, dw)|, mm; () bool: the tip operator is usable).
    """
    err, ok = tip_error_components(sites, rm, rm.reference, (1, 2))
    mag = jnp.sqrt(jnp.sum(err * err, axis=-1) + jnp.finfo(err.dtype).tiny)
    return mag, ok


def case_statistic(mag: Array, rm: RobustModel) -> Array:
    """The model's statistic (mean or quantile) over the last axis (the draws) of ``mag``."""
    if rm.statistic == "mean":
        return jnp.mean(mag, axis=-1)
    return jnp.quantile(mag, rm.quantile, axis=-1)


def _per_case(sites: Sites, rm: RobustModel) -> tuple[Array, Array]:
    mag, ok = tip_error_norms(sites, rm)
    return case_statistic(mag, rm), ok


def robust_value(sites: Sites, problem) -> Array:
    """The robust criterion (minimise): worst over load cases of the error statistic, mm.

    NaN where the nominal layout cannot be solved (the search treats it as the worst).

    Raises:
      ValueError: if ``problem.robust`` is None (static check).
    """
    rm = _model(problem)
    stat, ok = _per_case(sites, rm)
    return jnp.where(ok, jnp.max(stat), jnp.nan)


def robust_smooth(sites: Sites, problem) -> Array:
    """Smoothed robust criterion: soft maximum (log-sum-exp, tau = 0.05 mm) over load cases.

    An upper bound of :func:`robust_value` within tau log(n_cases).
    """
    rm = _model(problem)
    stat, ok = _per_case(sites, rm)
    val = SOFT_MAX_TAU * jax.nn.logsumexp(stat / SOFT_MAX_TAU)
    return jnp.where(ok, val, jnp.nan)


def _model(problem) -> RobustModel:
    if problem.robust is None:
        raise ValueError("the robust criterion needs a RobustModel: make_problem(form, "
                         "robust=jifem.placement.robust_model(key, form, n_sites))")
    if problem.robust.form != problem.form:
        raise ValueError(f"robust model built for form {problem.robust.form!r}, problem has "
                         f"{problem.form!r}")
    return problem.robust
