"""Robust placement search: the analytic error model screens, the Monte Carlo polishes and decides.

1. PSO swarms (:func:`jifem.optim.pso.pso_run_swarms`) on a per-entry criterion evaluated by the
   analytic estimator (``screen``: :mod:`jifem.error_model`, no draws).
2. The ``n_polish`` best personal bests are polished by Adam on the smoothed criterion
   evaluated by the Monte Carlo on fixed draws (``polish``: common random numbers, so the
   criterion is a deterministic, differentiable function of the layout;
   :func:`jifem.placement.search._refine_many`), keeping the best iterate by its true value.
3. The polished layouts are judged on other draws (``decide``); the best by that value is
   returned, with that value as the search's own estimate.

Why: the analytic model ranks layouts like the Monte Carlo (docs/placement.md) and costs no
draws, but it is off by a few percent, the size of the margins near the optimum, and an optimiser
finds such errors (the analytic optimum is about 6 % optimistic). Polishing on the Monte Carlo
removes them; the polish draws are then overfitted by about 1-2 %, so the decision and the
estimate come from draws the polish did not see, and an honest report measures the result on
fresh draws, used by neither.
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

#: Layouts polished on the Monte Carlo and judged at the end of a search; Adam steps each.
N_POLISH = 8
POLISH_STEPS = 40
LEARNING_RATE = 0.02


def place_robust(key, criterion: str, screen: Problem, polish: Problem, decide: Problem,
                 space: lay.LayoutSpace, *, n_swarms: int = 4, n_particles: int = 32,
                 n_iterations: int = 60, polish_steps: int = POLISH_STEPS,
                 n_polish: int = N_POLISH, learning_rate: float = LEARNING_RATE,
                 params: pso.PSOParams | None = None, chunk: int | None = None,
                 progress: Callable[[int, float], None] | None = None) -> PlacementResult:
    """Screen with ``screen`` (analytic), polish on ``polish`` and decide on ``decide`` (Monte
    Carlo, different draws); minimise.

    Args:
      key: PRNG key of the swarms.
      criterion: an order-invariant, minimised registry name ("robust_ratio", "robust_relative").
      screen: problem whose entry model is analytic (or any cheap estimator).
      polish: problem whose entry model is the Monte Carlo on fixed draws (differentiated).
      decide: problem whose entry model is the Monte Carlo on other draws.
      space: :class:`~jifem.placement.layout.LayoutSpace`.
      n_swarms, n_particles, n_iterations: PSO sizes.
      polish_steps, n_polish: Adam steps on ``polish`` of each of the ``n_polish`` best swarm
        personal bests (0 steps: they are judged as the swarms left them).
      learning_rate: Adam step on the sigmoid-reparametrised variables.
      chunk, progress: as in :func:`jifem.placement.search.place`.

    Returns:
      :class:`~jifem.placement.search.PlacementResult`; ``value`` is the ``decide`` estimate,
      ``pso_value`` the screening value of the returned layout's start.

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
    order = jnp.argsort(val)[:max(1, min(int(n_polish), pos.shape[0]))]
    starts, screened = pos[order], np.asarray(val[order])
    cands = starts
    if polish_steps > 0:
        out = _refine_many(entry, polish, space, starts, jnp.zeros((starts.shape[0],), jnp.int32),
                           lower, upper, polish_steps, optax.adam(learning_rate))
        evaluations += int(starts.shape[0] * polish_steps)
        cands = out.position

    @jax.jit
    def judge(zs, problem):
        def one(z):
            v = entry.value(lay.decode(z, space, 0), problem)
            return jnp.where(lay.feasible(z, space) & jnp.isfinite(v), v, jnp.inf)

        return jax.lax.map(one, zs)

    decided = np.asarray(judge(cands, decide))
    i = int(np.argmin(decided))
    best_z = cands[i]
    return PlacementResult(sites=lay.decode(best_z, space, 0), z=best_z, value=float(decided[i]),
                           choice=0, pso_value=float(screened[i]),
                           history=np.asarray(res.history), iterations=iterations,
                           evaluations=evaluations + int(cands.shape[0]),
                           seconds=time.perf_counter() - t0)
