"""Per-entry robust criteria: the worst, over load cases and tip dofs, of a per-entry error.

An entry is (load case c, tip dof k); v and w by default, loads A, B, C. For a nominal layout,
q_ck is a statistic of |error_ck| under the perturbation model (misplacement and strain noise,
:mod:`jifem.perturbation`): the 95th percentile by default, or the mean, or the worst of N
draws. Two unit-free criteria, both minimised:

- ``robust_relative``: max_ck q_ck / |u_ref,ck| (the worst percentage error, as a fraction);
- ``robust_ratio``: max_ck q_ck / q_ck(baseline), the worst ratio to a baseline layout's error
  ("improve my current layout everywhere": below 1 means better in every entry).

Two estimators of q_ck: ``"montecarlo"`` (fixed draws, common random numbers, as the ``robust``
criterion of :mod:`jifem.placement.robust_criterion`) and ``"analytic"`` (the moments of
:mod:`jifem.error_model` by per-site quadrature, then the Edgeworth quantile of |error|: no
draws, deterministic, smooth). The analytic estimate is good to a few percent (docs/placement.md);
the search uses it to screen and the Monte Carlo on many draws to decide
(:mod:`jifem.placement.robust_search`).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from jifem import uncertainty as mc
from jifem.uncertainty import moments as error_model
from jifem.uncertainty import perturbation as pert
from jifem._typing import Array
from jifem.inverse import cantilever_tip_operator
from jifem.placement import robust_criterion as rc
from jifem.sensors import Sites

#: Estimators of the per-entry statistic.
ESTIMATORS = ("analytic", "montecarlo")
#: Statistics over the perturbations: a quantile, the mean, or the worst of ``worst_of`` draws.
STATISTICS = ("quantile", "mean", "max")
#: Tip dofs of the entries by default: v, w.
DEFAULT_DOFS = (1, 2)
#: Temperature of the soft maximum over entries in the smoothed criteria (ratios, unit-free).
SOFT_MAX_TAU = 0.01


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class EntryModel:
    """What the per-entry criteria need besides the layout (a pytree).

    Attributes:
      estimator: "analytic" or "montecarlo" (static).
      statistic: "quantile", "mean" or "max" (static).
      dofs: tip dof indices of the entries (0..5 = u, v, w, theta_x, theta_y, theta_z; static).
      worst_of: N of the "max" statistic (static): the Monte Carlo takes the largest of its
        draws; the analytic model its quantile N / (N + 1).
      quantile: the quantile of the "quantile" statistic (e.g. 0.95).
      robust: the :class:`~jifem.placement.robust_criterion.RobustModel` (forward model, load
        cases, draws, perturbation, section, material).
      tip: (n_cases, 6) forward tip values, mm and rad.
      baseline: (n_cases, len(dofs)) the baseline layout's statistic per entry, or None.
    """

    estimator: str = dataclasses.field(metadata=dict(static=True))
    statistic: str = dataclasses.field(metadata=dict(static=True))
    dofs: tuple = dataclasses.field(metadata=dict(static=True))
    worst_of: int = dataclasses.field(metadata=dict(static=True))
    quantile: Array
    robust: rc.RobustModel
    tip: Array
    baseline: Array | None = None


def entry_model(key: Array, form: str, n_sites: int, *, estimator: str = "montecarlo",
                n_draws: int = rc.SEARCH_DRAWS, statistic: str = "quantile",
                quantile: float = rc.QUANTILE, dofs: tuple[int, ...] = DEFAULT_DOFS,
                worst_of: int = 1000, cases=("A", "B", "C"), n_elements: int | None = None,
                perturbation: pert.Perturbation | None = None,
                baseline: tuple[Sites, str] | None = None,
                like: EntryModel | None = None) -> EntryModel:
    """Build an :class:`EntryModel` for the paper's cantilever (build time).

    Args:
      key: PRNG key of the Monte-Carlo draws (also of the baseline's, common random numbers).
      form: "end" or "distributed" inverse fit; n_sites: number of gratings.
      estimator: "analytic" or "montecarlo".
      n_draws: Monte-Carlo draws (the analytic estimator keeps one, unused).
      statistic, quantile, worst_of: the per-entry statistic (see :class:`EntryModel`).
      dofs: tip dofs of the entries (default v, w).
      cases: load cases (paper: A, B, C); n_elements: forward mesh (default the paper's 200).
      perturbation: :class:`~jifem.perturbation.Perturbation` (default the paper's).
      baseline: (sites, form) of a baseline layout: its statistic per entry, with the same
        estimator and draws, becomes the denominator of ``robust_ratio``.
      like: an entry model whose forward model and solutions are reused (no new forward
        solve; ``cases``, ``n_elements`` and ``perturbation`` are then ``like``'s): only the
        draws, the estimator, the statistic and the baseline are new (the analytic estimator
        keeps ``like``'s draws, unused: nothing to draw or compile).

    Raises:
      ValueError: on an unknown estimator or statistic, a quantile outside (0, 1), bad dofs.
    """
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    if statistic not in STATISTICS:
        raise ValueError(f"statistic must be one of {STATISTICS}, got {statistic!r}")
    if not 0.0 < quantile < 1.0:
        raise ValueError(f"quantile must lie in (0, 1), got {quantile}")
    dofs = tuple(int(d) for d in dofs)
    if not dofs or any(d < 0 or d > 5 for d in dofs):
        raise ValueError(f"dofs must be tip dof indices in 0..5, got {dofs}")
    if worst_of < 1:
        raise ValueError(f"worst_of must be >= 1, got {worst_of}")
    kw = dict(cases=tuple(cases), perturbation=perturbation)
    if n_elements is not None:
        kw["n_elements"] = n_elements
    draws = 1 if estimator == "analytic" else int(n_draws)

    def build(m, f, base):
        if like is None:
            rm = rc.robust_model(key, f, m, n_draws=draws, **kw)
        else:
            same = estimator == "analytic" and m == like.robust.draws.z.shape[1]
            d = like.robust.draws if same else pert.draw(key, draws, m)  # analytic: unused
            rm = dataclasses.replace(like.robust, form=f, draws=d)
        tip = jnp.asarray(rm.solutions.displacements[:, -1, :])
        return EntryModel(estimator=estimator, statistic=statistic, dofs=dofs,
                          worst_of=int(worst_of), quantile=jnp.asarray(quantile, tip.dtype),
                          robust=rm, tip=tip, baseline=base)

    base = None
    if baseline is not None:
        b_sites, b_form = baseline
        bm = build(int(jnp.shape(b_sites.x)[0]), b_form, None)
        stat, ok = entry_statistics_jit(b_sites, bm)
        if not bool(ok):
            raise ValueError("the baseline layout cannot be solved with its form")
        base = stat
    return build(int(n_sites), form, base)


def _analytic_case(sites: Sites, G: Array, sol, tip_c: Array, em: EntryModel) -> Array:
    rm = em.robust
    setup = mc.MonteCarloSetup(model=rm.model, solution=sol, chain=rm.chain, s=sites.x,
                               theta=sites.theta, beta=sites.beta,
                               length=jnp.broadcast_to(rm.length, sites.x.shape), G=G,
                               reference=tip_c)
    mom = mc.setup_moments(setup, rm.perturbation)
    var = jnp.diagonal(mom.cov)
    if em.statistic == "mean":
        return error_model.folded_mean(mom.bias, var)
    p = em.quantile if em.statistic == "quantile" else em.worst_of / (em.worst_of + 1.0)
    return error_model.abs_quantile(mom.bias, var, p, mom.kappa3, mom.kappa4)


def _over_draws(mag: Array, em: EntryModel) -> Array:
    """(n_cases, n_draws, n_dofs) |error| -> (n_cases, n_dofs) the entry statistic."""
    if em.statistic == "mean":
        return jnp.mean(mag, axis=1)
    if em.statistic == "max":
        return jnp.max(mag, axis=1)
    return jnp.quantile(mag, em.quantile, axis=1)


def entry_report(sites: Sites, em: EntryModel) -> tuple[Array, Array, Array]:
    """Per-entry statistics and the ``robust`` criterion of the same Monte-Carlo draws, one pass.

    Args:
      sites: nominal layout.
      em: Monte-Carlo :class:`EntryModel`.

    Returns:
      ((n_cases, len(dofs)) q_ck as :func:`entry_statistics`; () the ``robust`` criterion of
      :mod:`jifem.placement.robust_criterion`: worst load of the statistic of |(dv, dw)|, mm;
      () bool ok).
    """
    rm = em.robust
    dofs = tuple(sorted(set(em.dofs) | {1, 2}))
    err, ok = rc.tip_error_components(sites, rm, em.tip[:, jnp.asarray(dofs)], dofs)
    stat = _over_draws(jnp.abs(err[..., jnp.asarray([dofs.index(d) for d in em.dofs])]), em)
    vw = err[..., jnp.asarray([dofs.index(1), dofs.index(2)])]
    norm = jnp.sqrt(jnp.sum(vw * vw, axis=-1) + jnp.finfo(err.dtype).tiny)
    return stat, jnp.max(rc.case_statistic(norm, rm)), ok


def entry_statistics(sites: Sites, em: EntryModel) -> tuple[Array, Array]:
    """The statistic q_ck of |error| of every load case and tip dof, and the layout's status.

    Args:
      sites: nominal layout (fields (n_sites,), mm, rad).
      em: :class:`EntryModel`.

    Returns:
      ((n_cases, len(dofs)) q_ck in mm or rad; () bool: the tip operator is usable).
    """
    dofs = jnp.asarray(em.dofs)
    ref = em.tip[:, dofs]
    rm = em.robust
    if em.estimator == "montecarlo":
        err, ok = rc.tip_error_components(sites, rm, ref, em.dofs)
        return _over_draws(jnp.abs(err), em), ok
    op = cantilever_tip_operator(sites.x, sites.theta, sites.beta, length=rm.length,
                                 section=rm.section, material=rm.material, form=rm.form)
    G = op.G[dofs]
    stat = jax.vmap(lambda sol, t: _analytic_case(sites, G, sol, t, em))(rm.solutions, ref)
    return stat, op.ok


#: :func:`entry_statistics` under one jit, shared by the baselines, the search's decision and the
#: report (one compilation per shape of the draws).
entry_statistics_jit = jax.jit(entry_statistics)


def entry_ratios(sites: Sites, em: EntryModel, against: str) -> tuple[Array, Array]:
    """q_ck divided by |u_ref,ck| (``against="reference"``) or by the baseline's q_ck
    (``"baseline"``); ((n_cases, len(dofs)), () ok)."""
    stat, ok = entry_statistics(sites, em)
    if against == "baseline":
        return stat / em.baseline, ok
    ref = jnp.abs(em.tip[:, jnp.asarray(em.dofs)])
    return stat / jnp.maximum(ref, jnp.finfo(ref.dtype).tiny), ok


def worst_ratio(sites: Sites, em: EntryModel, against: str) -> Array:
    """max over entries of :func:`entry_ratios` (NaN where the layout cannot be solved)."""
    r, ok = entry_ratios(sites, em, against)
    return jnp.where(ok, jnp.max(r), jnp.nan)


def soft_worst_ratio(sites: Sites, em: EntryModel, against: str) -> Array:
    """Soft maximum (log-sum-exp, tau = 0.01) of :func:`entry_ratios`: an upper bound of
    :func:`worst_ratio` within tau log(n_entries)."""
    r, ok = entry_ratios(sites, em, against)
    return jnp.where(ok, SOFT_MAX_TAU * jax.nn.logsumexp(r / SOFT_MAX_TAU), jnp.nan)


def model_of(problem, against: str) -> EntryModel:
    """The problem's :class:`EntryModel` (static checks).

    Raises:
      ValueError: no entry model, another form, or no baseline for ``against="baseline"``.
    """
    em = problem.entry
    if em is None:
        raise ValueError("the per-entry criteria need an EntryModel: make_problem(form, entry="
                         "jifem.placement.entry_criterion.entry_model(key, form, n_sites))")
    if em.robust.form != problem.form:
        raise ValueError(f"entry model built for form {em.robust.form!r}, problem has "
                         f"{problem.form!r}")
    if against == "baseline" and em.baseline is None:
        raise ValueError("robust_ratio needs a baseline: entry_model(..., baseline=(sites, form))")
    return em
