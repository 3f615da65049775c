"""Robust placement search: the analytic error model screens and steers, the Monte Carlo decides.

1. PSO swarms (:func:`jifem.optim.pso.pso_run_swarms`) on a per-entry criterion evaluated by the
   analytic estimator (``screen``: :mod:`jifem.error_model`, no draws).
2. The ``n_polish`` best personal bests are polished in ``polish_rounds`` rounds. Each round
   measures every candidate's per-entry ratios on the Monte Carlo with fixed draws (``polish``,
   values only, no gradient) and divides them by the analytic ones: a correction factor per
   entry, c_ck = r_ck(MC) / r_ck(analytic). Then ``polish_steps`` Adam steps minimise the soft
   maximum of the corrected analytic ratios c_ck r_ck(analytic; z), which equal the Monte Carlo's
   at the round's start and have the analytic model's smooth gradient. The step size halves
   each round (a shrinking trust region); each candidate keeps its best iterate by the Monte
   Carlo.
3. The polished layouts are judged on other draws (``decide``); the best by that value is
   returned, with that value as the search's own estimate.

Steps 2 and 3 are :func:`jifem.placement.corrected_polish.polish_and_decide`, shared with the
frame search (:mod:`jifem.placement.frame_search`).

Why: the analytic model ranks layouts like the Monte Carlo (docs/placement.md) and costs no
draws, but it is off by a few percent per entry, the size of the margins near the optimum, and an
optimiser finds such errors. The error varies slowly with the layout, so a per-entry factor
measured at the current point removes it near that point (space mapping). Differentiating the
Monte Carlo itself (the previous polish) costs a value and gradient through every draw per step
and follows the draws' quantile noise; the corrected model needs the Monte Carlo once per round,
so it can use more draws for the same time. The decision and the estimate come from draws the
polish did not see; an honest report measures the result on fresh draws, used by neither.
"""

from __future__ import annotations

import time
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from jifem.optim import pso
from jifem.placement import corrected_polish as cp
from jifem.placement import entry_criterion as ec
from jifem.placement import layout as lay
from jifem.placement.registry import Problem, get
from jifem.placement.search import PlacementResult

#: Layouts polished and judged at the end of a search. The polish's rounds, Adam steps per round
#: and first step are :mod:`jifem.placement.corrected_polish`'s.
N_POLISH = 8
POLISH_ROUNDS = cp.POLISH_ROUNDS
POLISH_STEPS = cp.POLISH_STEPS
LEARNING_RATE = cp.LEARNING_RATE
#: What each per-entry criterion divides by (:func:`jifem.placement.entry_criterion.entry_ratios`).
AGAINST = {"robust_ratio": "baseline", "robust_relative": "reference"}


def place_robust(key, criterion: str, screen: Problem, polish: Problem, decide: Problem,
                 space: lay.LayoutSpace, *, n_swarms: int = 4, n_particles: int = 32,
                 n_iterations: int = 60, polish_steps: int = POLISH_STEPS,
                 polish_rounds: int = POLISH_ROUNDS, n_polish: int = N_POLISH,
                 learning_rate: float = LEARNING_RATE,
                 params: pso.PSOParams | None = None, chunk: int | None = None,
                 progress: Callable[[int, float], None] | None = None) -> PlacementResult:
    """Screen with ``screen`` (analytic), correct the polish with ``polish`` and decide on
    ``decide`` (Monte Carlo, different draws); minimise.

    Args:
      key: PRNG key of the swarms.
      criterion: a per-entry registry name, "robust_ratio" or "robust_relative".
      screen: problem whose entry model is analytic (it also steers the polish).
      polish: problem whose entry model is the Monte Carlo on fixed draws (the corrections).
      decide: problem whose entry model is the Monte Carlo on other draws.
      space: :class:`~jifem.placement.layout.LayoutSpace`.
      n_swarms, n_particles, n_iterations: PSO sizes.
      polish_steps, polish_rounds, n_polish: Adam steps per round and rounds of the corrected
        polish of each of the ``n_polish`` best swarm personal bests (0 steps or rounds: they
        are judged as the swarms left them).
      learning_rate: Adam step of the first round, halved each round.
      chunk, progress: as in :func:`jifem.placement.search.place`.

    Returns:
      :class:`~jifem.placement.search.PlacementResult`; ``value`` is the ``decide`` estimate,
      ``pso_value`` the screening value of the returned layout's start, ``polish_value`` its
      value on the ``polish`` draws.

    Raises:
      ValueError: on a criterion that is not per-entry.
    """
    t0 = time.perf_counter()
    if criterion not in AGAINST:
        raise ValueError(f"place_robust needs a per-entry criterion {tuple(AGAINST)}, got "
                         f"{criterion!r}")
    against = AGAINST[criterion]
    entry = get(criterion)
    for p in (screen, polish, decide):
        ec.model_of(p, against)  # static checks, before any work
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

    def ratios_of(z, problem):
        r, ok = ec.entry_ratios(lay.decode(z, space, 0), problem.entry, against)
        return r, ok & lay.feasible(z, space)

    out = cp.polish_and_decide(ratios_of, starts, lower, upper, screen, polish, decide,
                               polish_steps=polish_steps, polish_rounds=polish_rounds,
                               learning_rate=learning_rate, tau=ec.SOFT_MAX_TAU)
    evaluations += out.evaluations
    i = int(np.argmin(out.decided))
    best_z = out.z[i]
    return PlacementResult(sites=lay.decode(best_z, space, 0), z=best_z,
                           value=float(out.decided[i]), choice=0, pso_value=float(screened[i]),
                           polish_value=float(out.polished[i]), history=np.asarray(res.history),
                           iterations=iterations, evaluations=evaluations,
                           seconds=time.perf_counter() - t0, reached=False)
