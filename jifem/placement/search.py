"""Placement search: PSO swarms over layouts, then optax refinement of the best particles.

``place(key, "gap", problem, space)`` runs ``n_swarms`` independent swarms (vmapped over keys,
sharded over devices when there are several), takes the ``n_refine`` best personal bests of all
swarms, refines each at its best tilt choice with Adam on the criterion's smoothed variant
(sigmoid-bounded, keeping the best iterate by the true value), and returns the best layout by
the true criterion with its tilt choice re-optimised over all choices.
"""

from __future__ import annotations

import time
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jifem._typing import Array
from jifem.optim import pso
from jifem.optim.refine import RefineResult, make_refiner
from jifem.placement import layout as lay
from jifem.placement.registry import Problem, check_sensor_count, evaluate_all, get
from jifem.sensors import Sites


class PlacementResult(NamedTuple):
    """Outcome of :func:`place`.

    Attributes:
      sites: the best layout (:class:`~jifem.sensors.Sites`, mm, rad, rows in order).
      z: (2 m,) its search vector.
      value: its true criterion value (in the criterion's own sense).
      choice: index of its tilt choice (:func:`jifem.placement.layout.tilt_choices`).
      pso_value: best value found by the swarms alone (before refinement).
      history: (n_swarms, n_iterations) best value of each swarm after each iteration, in the
        criterion's sense.
      iterations: (n_swarms,) iterations each swarm performed (fewer if it hit the threshold).
      evaluations: number of (layout, tilt choice) criterion evaluations, refinement included.
      seconds: wall time of the search (compilation included).
    """

    sites: Sites
    z: Array
    value: float
    choice: int
    pso_value: float
    history: np.ndarray
    iterations: np.ndarray
    evaluations: int
    seconds: float


def _sign(sense: str) -> float:
    return -1.0 if sense == "max" else 1.0


def place(key: Array, criterion: str, problem: Problem, space: lay.LayoutSpace, *,
          n_swarms: int = 4, n_particles: int = pso.N_PARTICLES,
          n_iterations: int = pso.N_ITERATIONS, refine_steps: int = 200, n_refine: int = 8,
          params: pso.PSOParams | None = None, threshold: float | None = None,
          learning_rate: float = 0.02, shard: bool | None = None, chunk: int | None = None,
          progress: Callable[[int, float], None] | None = None) -> PlacementResult:
    """Search the best layout of ``criterion`` (a registry name).

    Args:
      key: PRNG key (split: swarms, refinement).
      criterion: registry name ("gap", "cond", "sigma_min", "logdet", "robust").
      problem: :class:`~jifem.placement.registry.Problem`.
      space: :class:`~jifem.placement.layout.LayoutSpace`; its ``n_sensors`` must suit the
        criterion and the problem's form (:func:`~jifem.placement.registry.check_sensor_count`).
      n_swarms, n_particles, n_iterations: PSO sizes (per swarm).
      refine_steps: Adam steps per refined start (0: no refinement).
      n_refine: number of best particles refined.
      params: :class:`~jifem.optim.pso.PSOParams` (its threshold is overridden by ``threshold``).
      threshold: stop a swarm once its best reaches this value, in the criterion's sense
        (paper: M = 1000 for the gap); None: never stop.
      learning_rate: Adam step on the sigmoid-reparametrised variables.
      shard: passed to :func:`~jifem.optim.pso.pso_run_swarms`; None: shard over several
        devices when the swarms divide evenly and the objective has no LAPACK ``eig`` call.
      chunk: iterations per jitted call (for ``progress``).
      progress: called as ``progress(iterations_done, best_value_so_far)``.

    Returns:
      :class:`PlacementResult`.

    Raises:
      ValueError: unknown criterion, a sensor count it cannot use, or the robust criterion
        without a robust model.
    """
    t0 = time.perf_counter()
    entry = get(criterion)
    check_sensor_count(problem.form, space.n_sensors, criterion)
    if criterion == "robust" and problem.robust is None:
        raise ValueError("the robust criterion needs a robust model: "
                         "make_problem(..., robust=jifem.placement.robust_model(...))")
    sign = _sign(entry.sense)
    all_choices = not entry.order_invariant
    n_choices = lay.tilt_choices(space).shape[0] if all_choices else 1
    params = pso.PSOParams() if params is None else params
    if threshold is not None:
        params = params._replace(threshold=sign * float(threshold))
    lower, upper = lay.bounds(space)

    def value_fn(s):
        return entry.value(s, problem)

    objective = lay.make_objective(value_fn, space, entry.sense, all_choices)
    if shard is None and jax.device_count() > 1:
        # LAPACK geev hangs when sharded; several swarms that don't divide evenly can't shard.
        shard = (n_swarms % jax.device_count() == 0
                 and not pso.uses_host_eig(objective, space.n_dims, lower.dtype))
    k_swarm, _ = jax.random.split(key)
    keys = jax.random.split(k_swarm, n_swarms)

    cb = None
    if progress is not None:
        def cb(done, states):
            progress(done, sign * float(jnp.min(states.global_best_value)))

    res = pso.pso_run_swarms(keys, objective, lower, upper, params, n_particles, n_iterations,
                             shard=shard, chunk=chunk, callback=cb)
    st = res.state
    pso_cost = float(jnp.min(st.global_best_value))
    iterations = np.asarray(st.step)
    evaluations = int(n_choices * n_particles * np.sum(1 + iterations))

    choose = jax.jit(jax.vmap(lambda z: lay.best_choice(value_fn, z, space, entry.sense,
                                                        all_choices)))

    # Starts: the n_refine best personal bests over all swarms (the global best included).
    pos = st.best_position.reshape(-1, space.n_dims)
    val = st.best_value.reshape(-1)
    n_refine = int(min(n_refine, pos.shape[0]))
    order = jnp.argsort(val)[:n_refine]
    starts = pos[order]
    best_z = st.global_best_position[jnp.argmin(st.global_best_value)]
    best_cost = pso_cost

    if refine_steps > 0 and n_refine > 0 and np.isfinite(pso_cost):
        choices = choose(starts)[0]
        opt = optax.adam(learning_rate)
        out = _refine_many(entry, problem, space, starts, choices, lower, upper, refine_steps, opt)
        evaluations += int(n_refine * refine_steps)
        # Re-optimise the tilt choice at the refined layouts.
        costs = sign * choose(out.position)[1]
        costs = jnp.where(jnp.isfinite(costs), costs, jnp.inf)
        i = int(jnp.argmin(costs))
        if float(costs[i]) <= best_cost:
            best_cost, best_z = float(costs[i]), out.position[i]

    choice, value = choose(best_z[None])
    choice, value = int(choice[0]), value[0]
    sites = lay.decode(best_z, space, choice)
    return PlacementResult(sites=sites, z=best_z, value=float(value), choice=choice,
                           pso_value=sign * pso_cost, history=sign * np.asarray(res.history),
                           iterations=iterations, evaluations=evaluations,
                           seconds=time.perf_counter() - t0)


def _refine_many(entry, problem, space, starts, choices, lower, upper, n_steps, opt) -> RefineResult:
    """Refine each start at its own (fixed) tilt choice; vmapped, one jit."""
    sign = _sign(entry.sense)

    @jax.jit
    def run(starts, choices, problem):
        def one(x0, c):
            def true_cost(z):
                v = sign * entry.value(lay.decode(z, space, c), problem)
                return jnp.where(lay.feasible(z, space), v, jnp.inf)

            def smooth_cost(z):
                return sign * entry.smooth(lay.decode(z, space, c), problem)

            init, update = make_refiner(true_cost, smooth_cost, lower, upper, opt)
            s0 = init(x0)
            s, (h, sh) = jax.lax.scan(lambda st, _: update(st), s0, None, length=n_steps)
            return RefineResult(position=s.best_position, value=s.best_value,
                                initial_value=s0.best_value, history=h, smooth_history=sh)

        return jax.vmap(one)(starts, choices)

    return run(starts, choices, problem)


def summary(result: PlacementResult, problem: Problem, length: float) -> dict:
    """The ``jifem place --json`` object of a search (JSON-able).

    Args:
      result: from :func:`place`.
      problem: the problem every criterion is evaluated on (e.g. one whose robust model has
        more, fresh draws than the search's).
      length: member length L, mm (the layout rows give x / L).

    Returns:
      {"best": the search's value, "layout": rows [x/L, theta deg, beta deg]
      (:func:`~jifem.placement.layout.layout_rows`), "criteria": every registry criterion that
      applies (:func:`~jifem.placement.registry.evaluate_all`), "evaluations": criterion
      evaluations, "seconds": the search's wall time, s}.
    """
    return {"best": result.value,
            "layout": lay.layout_rows(result.sites, length),
            "criteria": evaluate_all(result.sites, problem),
            "evaluations": result.evaluations,
            "seconds": result.seconds}
