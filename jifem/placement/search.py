"""Placement search: PSO swarms over layouts, then optax refinement and a Nelder-Mead polish.

``place(key, "gap", problem, space)`` runs ``n_swarms`` independent swarms (vmapped over keys,
sharded over devices when there are several). For a criterion that depends on the row order
(the gap) the tilt slot is a per-particle search variable (:mod:`jifem.placement.tilt_slot`: one
evaluation per particle, not m). The swarms' bests (one per swarm: distinct starts) then get
their best tilt choice over all choices, optionally ``refine_steps`` Adam steps on the smoothed
criterion (:mod:`jifem.optim.refine`), and an exact polish of the true criterion by batched
Nelder-Mead with successive halving (:mod:`jifem.placement.polish`). The best layout by the true
criterion is returned with its tilt choice re-optimised over all choices. A threshold stops the
swarms (at the next chunk), the refinement's selection and the polish as soon as it is reached.
"""

from __future__ import annotations

import time
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jifem import distributed
from jifem._typing import Array
from jifem.optim import maxmin as mm
from jifem.optim import neldermead as nm
from jifem.optim import pso
from jifem.optim.refine import RefineResult, make_refiner
from jifem.placement import layout as lay
from jifem.placement import polish as pl
from jifem.placement import tilt_slot
from jifem.placement.registry import Problem, check_sensor_count, evaluate_all, get
from jifem.sensors import Sites


class PlacementResult(NamedTuple):
    """Outcome of :func:`place`.

    Attributes:
      sites: the best layout (:class:`~jifem.sensors.Sites`, mm, rad, rows in order).
      z: (2 m,) its search vector.
      value: its true criterion value (in the criterion's own sense).
      choice: index of its tilt choice (:func:`jifem.placement.layout.tilt_choices`).
      pso_value: best value found by the swarms alone (before refinement and polish).
      polish_value: best value after the polish (the swarms' value when there is none).
      history: (n_swarms, n_iterations) best value of each swarm after each iteration, in the
        criterion's sense.
      iterations: (n_swarms,) iterations each swarm performed (fewer if it hit the threshold).
      evaluations: number of (layout, tilt choice) criterion evaluations, refinement and
        polish included.
      seconds: wall time of the search (compilation included).
      reached: whether the threshold was reached (False without one).
    """

    sites: Sites
    z: Array
    value: float
    choice: int
    pso_value: float
    polish_value: float
    history: np.ndarray
    iterations: np.ndarray
    evaluations: int
    seconds: float
    reached: bool


#: Iterations per jitted chunk when a threshold may stop the swarms.
CHUNK = 25


def _sign(sense: str) -> float:
    return -1.0 if sense == "max" else 1.0


def place(key: Array, criterion: str, problem: Problem, space: lay.LayoutSpace, *,
          n_swarms: int = 4, n_particles: int = pso.N_PARTICLES,
          n_iterations: int = pso.N_ITERATIONS, refine_steps: int = 200, n_refine: int = 8,
          polish_steps: int = 0, n_polish: int | None = None, epigraph_steps: int = 0,
          n_epigraph: int = 16, slot_search: bool = True,
          params: pso.PSOParams | None = None, polish_params: nm.NMParams | None = None,
          threshold: float | None = None, learning_rate: float = 0.02,
          shard: bool | None = None, chunk: int | None = None,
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
      n_refine: number of best starts refined by Adam.
      polish_steps: Nelder-Mead steps of the first successive-halving round (0: no polish);
        later rounds keep 1/8 of the starts for 4 times the steps
        (:func:`~jifem.placement.polish.halving_rounds`).
      n_polish: starts of the polish (default: one per swarm).
      epigraph_steps: for a max-min criterion (the gap), proximal epigraph steps
        (:mod:`jifem.optim.maxmin`) of the first round on the ``n_epigraph`` best starts (after
        the Nelder-Mead polish if there is one); a second round keeps 1/8 of them for 4 times
        the steps (0: none).
      slot_search: for a criterion that depends on the row order, search the tilt slot as a
        per-particle variable (one evaluation per particle) instead of evaluating every slot
        at every particle (m evaluations). Ignored for order-invariant criteria (one slot).
      params: :class:`~jifem.optim.pso.PSOParams` (its threshold is overridden by ``threshold``).
      polish_params: :class:`~jifem.optim.neldermead.NMParams` (threshold overridden too).
      threshold: stop the whole search once its best reaches this value, in the criterion's
        sense (paper: M = 1000 for the gap); None: never stop.
      learning_rate: Adam step on the sigmoid-reparametrised variables.
      shard: passed to :func:`~jifem.optim.pso.pso_run_swarms`; None: shard over several
        devices when the swarms divide evenly and the objective has no LAPACK ``eig`` call.
      chunk: iterations per jitted call (progress, and how soon a threshold stops the swarms;
        default 25 with a threshold, else all at once).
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
    slots = all_choices and slot_search
    n_choices = lay.tilt_choices(space).shape[0] if all_choices else 1
    params = pso.PSOParams() if params is None else params
    polish_params = nm.NMParams() if polish_params is None else polish_params
    cut = -np.inf if threshold is None else sign * float(threshold)
    if threshold is not None:
        params = params._replace(threshold=cut)
        polish_params = polish_params._replace(threshold=cut)
        chunk = CHUNK if chunk is None else chunk
    lower, upper = lay.bounds(space)

    def value_fn(s):
        return entry.value(s, problem)

    if slots:
        objective = tilt_slot.make_slot_objective(value_fn, space, entry.sense)
        s_lower, s_upper = tilt_slot.slot_bounds(space)
    else:
        objective = lay.make_objective(value_fn, space, entry.sense, all_choices)
        s_lower, s_upper = lower, upper
    if shard is None and jax.local_device_count() > 1:
        # LAPACK geev hangs when sharded; this process's swarms must divide evenly to shard.
        shard = (distributed.block(n_swarms).size % jax.local_device_count() == 0
                 and not pso.uses_host_eig(objective, s_lower.shape[0], lower.dtype))
    k_swarm, _ = jax.random.split(key)
    keys = jax.random.split(k_swarm, n_swarms)

    cb = None
    if progress is not None or threshold is not None:
        def cb(done, states):
            best = float(jnp.min(states.global_best_value))
            if progress is not None:
                progress(done, sign * best)
            return best <= cut  # stop every swarm once one reached the threshold

    res = pso.pso_run_swarms(keys, objective, s_lower, s_upper, params, n_particles,
                             n_iterations, shard=shard, chunk=chunk, callback=cb)
    st = res.state
    pso_cost = float(jnp.min(st.global_best_value))
    iterations = np.asarray(st.step)
    per_point = 1 if slots else n_choices
    evaluations = int(per_point * n_particles * np.sum(1 + iterations))

    choose = jax.jit(jax.vmap(lambda z: lay.best_choice(value_fn, z, space, entry.sense,
                                                        all_choices)))
    n_dims = space.n_dims
    best_z = st.global_best_position[jnp.argmin(st.global_best_value)][:n_dims]
    best_cost = pso_cost

    # Starts: each swarm's best (distinct), then the best other personal bests if more are asked.
    n_starts = max(n_refine if refine_steps > 0 else 0,
                   (n_polish or n_swarms) if polish_steps > 0 else 0,
                   n_epigraph if epigraph_steps > 0 and entry.pieces is not None else 0)
    g_order = jnp.argsort(st.global_best_value)
    starts = st.global_best_position[g_order][:, :n_dims]
    if n_starts > n_swarms:
        pos = st.best_position.reshape(-1, st.best_position.shape[-1])[:, :n_dims]
        val = st.best_value.reshape(-1)
        extra = pos[jnp.argsort(val)[: n_starts - n_swarms]]
        starts = jnp.concatenate([starts, extra])
    starts = starts[:n_starts]
    search_on = n_starts > 0 and np.isfinite(pso_cost) and not pso_cost <= cut
    if search_on:
        choices, vals = choose(starts)
        costs = jnp.where(jnp.isfinite(vals), sign * vals, jnp.inf)
        evaluations += int(n_starts * n_choices) if all_choices else 0

    if search_on and refine_steps > 0 and n_refine > 0:
        r = int(min(n_refine, n_starts))
        opt = optax.adam(learning_rate)
        out = _refine_many(entry, problem, space, starts[:r], choices[:r], lower, upper,
                           refine_steps, opt)
        evaluations += int(r * refine_steps)
        starts = starts.at[:r].set(out.position)
        costs = costs.at[:r].set(out.value)
        search_on = not float(jnp.min(costs)) <= cut

    if search_on and polish_steps > 0:
        cost_fn = pl.make_fixed_cost(value_fn, space, entry.sense)
        rounds = pl.halving_rounds(n_starts, polish_steps)
        out = pl.polish(cost_fn, starts, choices, lower, upper, rounds, polish_params)
        evaluations += out.evaluations
        starts, choices, costs = out.survivors

    if (search_on and epigraph_steps > 0 and n_epigraph > 0 and entry.pieces is not None
            and not float(jnp.min(costs)) <= cut):
        order = jnp.argsort(costs)[:n_epigraph]
        pieces = pl.make_fixed_pieces(lambda s: entry.pieces(s, problem), space)
        mp = mm.MaxMinParams(threshold=np.inf if threshold is None else float(threshold))
        z_e, c_e, cost_e, ev = pl.epigraph_polish(pieces, starts[order], choices[order], lower,
                                                  upper, pl.periodic_mask(space),
                                                  pl.halving_rounds(int(order.shape[0]),
                                                                    epigraph_steps)
                                                  [:pl.EPIGRAPH_ROUNDS],
                                                  entry.sense, mp)
        evaluations += ev
        starts, choices, costs = z_e, c_e, cost_e

    if search_on:
        # Re-optimise the tilt choice at the best candidate.
        i = int(jnp.argmin(costs))
        c_best, v_best = choose(starts[i][None])
        evaluations += n_choices if all_choices else 0
        cost_i = sign * float(v_best[0])
        if np.isfinite(cost_i) and cost_i <= best_cost:
            best_cost, best_z = cost_i, starts[i]

    choice, value = choose(best_z[None])
    choice, value = int(choice[0]), value[0]
    sites = lay.decode(best_z, space, choice)
    return PlacementResult(sites=sites, z=best_z, value=float(value), choice=choice,
                           pso_value=sign * pso_cost, polish_value=sign * best_cost,
                           history=sign * np.asarray(res.history),
                           iterations=iterations, evaluations=evaluations,
                           seconds=time.perf_counter() - t0,
                           reached=bool(sign * float(value) <= cut))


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
