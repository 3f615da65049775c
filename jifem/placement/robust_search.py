"""Robust placement search: the analytic error model screens and steers, the Monte Carlo decides.

1. PSO swarms (:func:`jifem.optim.pso.pso_run_swarms`) on a per-entry criterion evaluated by the
   analytic estimator (``screen``: :mod:`jifem.error_model`, no draws), then Adam refinement of
   the best particles on its smoothed variant (as :func:`jifem.placement.search.place`).
2. The ``n_candidates`` best layouts (refined and swarm personal bests) are evaluated by the
   Monte Carlo on many draws (``decide``, e.g. 4000, common random numbers with its baseline);
   the best by that value is returned, with that value as the search's own estimate.

Why both: the analytic model ranks layouts like the Monte Carlo (docs/placement.md) and costs no
draws, but it is off by a few percent, the size of the margins near the optimum, and an optimiser
finds such errors. The decision on many draws removes them; an honest report then measures the
result on fresh draws, not used here.
"""

from __future__ import annotations

import time
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jifem.optim import pso
from jifem.placement import layout as lay
from jifem.placement.registry import Problem, get
from jifem.placement.search import PlacementResult, _refine_many

#: Layouts the Monte Carlo judges at the end of a search.
N_CANDIDATES = 24


def place_robust(key, criterion: str, screen: Problem, decide: Problem, space: lay.LayoutSpace, *,
                 n_swarms: int = 4, n_particles: int = 32, n_iterations: int = 60,
                 refine_steps: int = 40, n_refine: int = 8, n_candidates: int = N_CANDIDATES,
                 learning_rate: float = 0.01, params: pso.PSOParams | None = None,
                 chunk: int | None = None,
                 progress: Callable[[int, float], None] | None = None) -> PlacementResult:
    """Screen with ``screen`` (analytic), decide with ``decide`` (Monte Carlo); minimise.

    Args:
      key: PRNG key of the swarms.
      criterion: an order-invariant, minimised registry name ("robust_ratio", "robust_relative").
      screen: problem whose entry model is analytic (or any cheap estimator).
      decide: problem whose entry model is the Monte Carlo on many draws.
      space: :class:`~jifem.placement.layout.LayoutSpace`.
      n_swarms, n_particles, n_iterations: PSO sizes; refine_steps, n_refine: Adam refinement.
      n_candidates: layouts judged by ``decide`` (the refined ones first, then the best personal
        bests of the swarms).
      learning_rate: Adam step on the sigmoid-reparametrised variables.
      chunk, progress: as in :func:`jifem.placement.search.place`.

    Returns:
      :class:`~jifem.placement.search.PlacementResult`; ``value`` is the ``decide`` estimate,
      ``pso_value`` the screening value of the returned layout.

    Raises:
      ValueError: on a criterion that is maximised or depends on the row order.
    """
    t0 = time.perf_counter()
    entry = get(criterion)
    if entry.sense != "min" or not entry.order_invariant:
        raise ValueError(f"place_robust needs a minimised, order-invariant criterion, got "
                         f"{criterion!r}")
    params = pso.PSOParams() if params is None else params
    lower, upper = lay.bounds(space)

    def screen_fn(s):
        return entry.value(s, screen)

    objective = lay.make_objective(screen_fn, space, "min", all_choices=False)
    keys = jax.random.split(key, n_swarms)
    cb = None if progress is None else (
        lambda done, st: progress(done, float(jnp.min(st.global_best_value))))
    res = pso.pso_run_swarms(keys, objective, lower, upper, params, n_particles, n_iterations,
                             shard=False, chunk=chunk, callback=cb)
    st = res.state
    iterations = np.asarray(st.step)
    evaluations = int(n_particles * np.sum(1 + iterations))
    pos = st.best_position.reshape(-1, space.n_dims)
    val = st.best_value.reshape(-1)
    order = jnp.argsort(val)
    cands = [pos[order[:n_candidates]]]
    n_refine = int(min(n_refine, pos.shape[0]))
    if refine_steps > 0 and n_refine > 0:
        starts = pos[order[:n_refine]]
        out = _refine_many(entry, screen, space, starts, jnp.zeros((n_refine,), jnp.int32),
                           lower, upper, refine_steps, optax.adam(learning_rate))
        evaluations += n_refine * refine_steps
        cands.insert(0, out.position)
    cands = jnp.concatenate(cands)[:max(n_candidates, 1)]

    @jax.jit
    def judge(zs, problem):
        def one(z):
            v = entry.value(lay.decode(z, space, 0), problem)
            return jnp.where(lay.feasible(z, space) & jnp.isfinite(v), v, jnp.inf)

        return jax.lax.map(one, zs)

    decided = np.asarray(judge(cands, decide))
    i = int(np.argmin(decided))
    best_z = cands[i]
    sites = lay.decode(best_z, space, 0)
    screened = float(jax.jit(screen_fn)(sites))
    history = np.asarray(res.history)
    return PlacementResult(sites=sites, z=best_z, value=float(decided[i]), choice=0,
                           pso_value=screened, history=history, iterations=iterations,
                           evaluations=evaluations + int(cands.shape[0]),
                           seconds=time.perf_counter() - t0)
