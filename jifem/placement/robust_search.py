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
import optax

from jifem.optim import pso
from jifem.optim.refine import make_refiner
from jifem.placement import entry_criterion as ec
from jifem.placement import layout as lay
from jifem.placement.registry import Problem, get
from jifem.placement.search import PlacementResult

#: Layouts polished and judged at the end of a search; rounds of the corrected polish; Adam steps
#: per round; the first round's step (on the sigmoid-reparametrised variables), halved each round.
N_POLISH = 8
POLISH_ROUNDS = 4
POLISH_STEPS = 60
LEARNING_RATE = 0.02
STEP_DECAY = 0.5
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
    n = starts.shape[0]

    def ratios_of(z, problem):
        r, ok = ec.entry_ratios(lay.decode(z, space, 0), problem.entry, against)
        good = ok & lay.feasible(z, space) & jnp.all(jnp.isfinite(r))
        return jnp.where(good, r, jnp.inf)

    @jax.jit
    def measure(zs, problem):  # (n, n_cases, n_dofs) per-entry ratios, inf where unusable
        return jax.lax.map(lambda z: ratios_of(z, problem), zs)

    @jax.jit
    def steer(zs, corr, lr, problem):  # Adam on the corrected analytic ratios, per candidate
        def one(x0, c):
            def true_cost(z):
                return jnp.max(c * ratios_of(z, problem))

            def smooth_cost(z):
                r, _ = ec.entry_ratios(lay.decode(z, space, 0), problem.entry, against)
                return ec.SOFT_MAX_TAU * jax.nn.logsumexp(c * r / ec.SOFT_MAX_TAU)

            init, update = make_refiner(true_cost, smooth_cost, lower, upper, optax.adam(lr))
            s, _ = jax.lax.scan(lambda st_, _: update(st_), init(x0), None, length=polish_steps)
            return s.best_position

        return jax.vmap(one)(zs, corr)

    def worst(r):
        return np.max(np.asarray(r).reshape(n, -1), axis=1)

    cands = starts
    r_mc = r_best = measure(cands, polish)
    best_v = worst(r_mc)
    evaluations += n
    if polish_steps > 0:
        for k in range(int(polish_rounds)):
            corr = r_mc / measure(cands, screen)
            corr = jnp.where(jnp.isfinite(corr) & (corr > 0), corr, 1.0)
            moved = steer(cands, corr, learning_rate * STEP_DECAY ** k, screen)
            r_mc = measure(moved, polish)
            v = worst(r_mc)
            evaluations += n * (1 + int(polish_steps) + 1)
            better = jnp.asarray(v < best_v)
            cands = jnp.where(better[:, None], moved, cands)
            r_mc = jnp.where(better[:, None, None], r_mc, r_best)
            best_v = np.where(np.asarray(better), v, best_v)
            r_best = r_mc

    decided = worst(measure(cands, decide))
    i = int(np.argmin(decided))
    best_z = cands[i]
    return PlacementResult(sites=lay.decode(best_z, space, 0), z=best_z, value=float(decided[i]),
                           choice=0, pso_value=float(screened[i]), polish_value=float(best_v[i]),
                           history=np.asarray(res.history), iterations=iterations,
                           evaluations=evaluations + n, seconds=time.perf_counter() - t0,
                           reached=False)
