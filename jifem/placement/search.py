"""Placement search: the stages of :mod:`jifem.placement.stages` on one layout space and problem.

Two pipelines over the same space, problem and criteria registry:

- :func:`place` (the A-matrix criteria: gap, cond, sigma_min, logdet; any registry criterion)
  runs ``n_swarms`` independent swarms (vmapped over keys,
sharded over devices when there are several). For a criterion that depends on the row order
(the gap) the tilt slot is a per-particle search variable (:func:`jifem.placement.space.make_slot_objective`: one
evaluation per particle, not m). The swarms' bests (one per swarm: distinct starts) then get
their best tilt choice over all choices, optionally ``refine_steps`` Adam steps on the smoothed
criterion (:mod:`jifem.optim.refine`), and an exact polish of the true criterion by batched
Nelder-Mead with successive halving (:func:`jifem.placement.stages.polish`). The best layout by the true
criterion is returned with its tilt choice re-optimised over all choices. A threshold stops the
swarms (at the next chunk), the refinement's selection and the polish as soon as it is reached.

- :func:`place_robust` (the robust ratio criteria, on any tube or frame) runs, for each member
  assignment (:func:`jifem.placement.space.layout_spaces`), PSO swarms on the analytic worst ratio;
  their ``n_candidates`` best personal bests (and the baseline, when it lies in the space) are
  polished on the analytic model corrected entry by entry by the Monte Carlo on fixed draws and
  judged on other draws (common random numbers with the baseline's)
  (:func:`jifem.placement.stages.polish_and_decide`); the best by that value over every space is
  returned.
"""

from __future__ import annotations

import functools
import time
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.tree_util import Partial

from jifem import distributed
from jifem._typing import Array
from jifem.optim import maxmin as mm
from jifem.optim import pso
from jifem.optim.stored import pending, stored
from jifem.placement import configs as cf
from jifem.placement import criteria as rc
from jifem.placement import space as sp
from jifem.placement import stages as st_
from jifem.placement.problem import PlacementProblem
from jifem.placement import greedy
from jifem.placement.held import skipped_stages
from jifem.placement.registry import Problem, check_sensor_count, evaluate_all, get, problem_of
from jifem.sensors import Sites

__all__ = ["PlacementResult", "place", "summary", "RobustPlacement", "place_robust",
           "held_layout", "rank_spaces", "SCREEN"]


class PlacementResult(NamedTuple):
    """Outcome of :func:`place`.

    Attributes:
      sites: the best layout (:class:`~jifem.sensors.Sites`, mm, rad, rows in order).
      z: (2 m,) its search vector.
      value: its true criterion value (in the criterion's own sense).
      choice: index of its tilt choice (:func:`jifem.placement.space.tilt_choices`).
      pso_value: best value found by the swarms alone (before refinement and polish).
      polish_value: best value after the polish (the swarms' value when there is none).
      history: (n_swarms, n_iterations) best value of each swarm after each iteration, in the
        criterion's sense.
      iterations: (n_swarms,) iterations each swarm performed (fewer if it hit the threshold).
      evaluations: number of (layout, tilt choice) criterion evaluations, refinement and
        polish included.
      seconds: wall time of the search (compilation included).
      reached: whether the threshold was reached (False without one).
      skipped: what a deadline cut, one line each (e.g. "swarm iterations 11-25 of 25");
        empty without one or when nothing was cut.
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
    skipped: tuple = ()


#: Iterations per jitted chunk when a threshold may stop the swarms.
CHUNK = 25


def _sign(sense: str) -> float:
    return -1.0 if sense == "max" else 1.0


def place(key: Array, criterion: str, problem: Problem, space: sp.LayoutSpace, *,
          swarm: cf.SwarmConfig = cf.SwarmConfig(),
          refine: cf.RefineConfig = cf.RefineConfig(steps=200),
          polish: cf.PolishConfig = cf.PolishConfig(),
          epigraph: cf.EpigraphConfig = cf.EpigraphConfig(), slot_search: bool = True,
          threshold: float | None = None, shard: bool | None = None, chunk: int | None = None,
          progress: Callable[[int, float], None] | None = None,
          deadline: float | None = None, init: str = "random") -> PlacementResult:
    """Search the best layout of ``criterion`` (a registry name).

    Args:
      key: PRNG key (split: swarms, refinement).
      criterion: registry name ("gap", "cond", "sigma_min", "logdet", "robust").
      problem: :class:`~jifem.placement.registry.Problem`.
      space: :class:`~jifem.placement.space.LayoutSpace` (one member); its ``n_sensors`` must suit the
        criterion and the problem's form (:func:`~jifem.placement.registry.check_sensor_count`).
      swarm: :class:`~jifem.placement.configs.SwarmConfig` (sizes per swarm, PSO parameters;
        their threshold is overridden by ``threshold``).
      refine: :class:`~jifem.placement.configs.RefineConfig`, Adam on the smoothed criterion
        from the best starts (``steps=0``: none).
      polish: :class:`~jifem.placement.configs.PolishConfig`, batched Nelder-Mead by
        successive halving (``steps=0``: none; its threshold is overridden too).
      epigraph: :class:`~jifem.placement.configs.EpigraphConfig`, for a max-min criterion (the
        gap), proximal epigraph steps after the Nelder-Mead polish if there is one (``steps=0``:
        none).
      slot_search: for a criterion that depends on the row order, search the tilt slot as a
        per-particle variable (one evaluation per particle) instead of evaluating every slot
        at every particle (m evaluations). Ignored for order-invariant criteria (one slot).
      threshold: stop the whole search once its best reaches this value, in the criterion's
        sense (paper: M = 1000 for the gap); None: never stop.
      shard: passed to :func:`~jifem.optim.pso.pso_run_swarms`; None: shard over several
        devices when the swarms divide evenly and the objective has no LAPACK ``eig`` call.
      chunk: iterations per jitted call (progress, and how soon a threshold stops the swarms;
        default 25 with a threshold, else all at once).
      progress: called as ``progress(iterations_done, best_value_so_far)``.
      deadline: a :func:`time.perf_counter` value (None: none): the swarms stop at the first
        chunk (default 25 iterations) that ends past it and no later stage starts after it,
        so the search returns the best layout found by then (an anytime search; the swarms'
        first chunk always runs).
      init: "random" (uniform particles) or "greedy": the first particle of every swarm at the
        greedy D-optimal layout of the space (:func:`jifem.placement.greedy.greedy_d_optimal`;
        its best tilt slot).

    Returns:
      :class:`PlacementResult`.

    Raises:
      ValueError: unknown criterion, a sensor count it cannot use, or the robust criterion
        without a robust model.
    """
    t0 = time.perf_counter()
    entry = get(criterion)
    _check_init(init)
    if len(space.members) != 1 or problem.n_members != 1:
        raise ValueError("place searches one member; frames: place_robust over layout_spaces")
    check_sensor_count(problem.form, space.n_sensors, criterion)
    if criterion.startswith("robust") and problem.robust is None:
        raise ValueError("the robust criteria need a robust model: "
                         "registry.problem_of(..., robust=criteria.robust_model(...))")
    sign = _sign(entry.sense)
    all_choices = not entry.order_invariant
    slots = all_choices and slot_search
    n_choices = sp.n_choices(space) if all_choices else 1
    n_swarms, n_particles, n_iterations, params = swarm
    refine_steps, n_refine, learning_rate = refine
    polish_steps, n_polish, polish_params = polish
    epigraph_steps, n_epigraph = epigraph
    cut = -np.inf if threshold is None else sign * float(threshold)
    if threshold is not None:
        params = params._replace(threshold=cut)
        polish_params = polish_params._replace(threshold=cut)
    if threshold is not None or deadline is not None:
        chunk = CHUNK if chunk is None else chunk
    lower, upper = sp.bounds(space)
    # Every cost of the stages is a Partial of one function per criterion with the data
    # (space, problem) as its traced argument: a later search compiles nothing again.
    fns = _costs(criterion, all_choices)
    data = (space, problem)
    if slots:
        objective = Partial(fns.slot_objective, data)
        s_lower, s_upper = sp.slot_bounds(space)
    else:
        objective = Partial(fns.objective, data)
        s_lower, s_upper = lower, upper
    if shard is None and jax.local_device_count() > 1:
        # LAPACK geev hangs when sharded; this process's swarms must divide evenly to shard.
        shard = (distributed.block(n_swarms).size % jax.local_device_count() == 0
                 and not pso.uses_host_eig(objective, s_lower.shape[0], lower.dtype))
    k_swarm, _ = jax.random.split(key)

    cb = None
    stop = st_.pacer(_swarm_deadline(deadline, refine_steps * n_refine + polish_steps
                                     + (epigraph_steps * n_epigraph if entry.pieces is not None
                                        else 0)))
    if progress is not None or threshold is not None or deadline is not None:
        def cb(done, states):
            best = float(np.min(np.asarray(states.global_best_value)))  # no eager jnp op
            if progress is not None:
                progress(done, sign * best)
            # stop every swarm once one reached the threshold, or before a chunk that would
            # end past the deadline
            return best <= cut or stop()

    n_dims = space.n_dims
    # Starts: each swarm's best (distinct), then the best other personal bests if more are asked.
    n_starts = max(n_refine if refine_steps > 0 else 0,
                   (n_polish or n_swarms) if polish_steps > 0 else 0,
                   n_epigraph if epigraph_steps > 0 and entry.pieces is not None else 0)
    seeds = None
    if init == "greedy":
        z0 = jnp.asarray(greedy.seed_vector(problem, space), lower.dtype)
        if slots:  # its best tilt slot, mid-interval
            z0 = jnp.append(z0, 0.5 + _choose(z0[None], data, criterion, all_choices)[0][0])
        seeds = z0[None]
    sw = st_.swarm_starts(k_swarm, objective, s_lower, s_upper, max(n_starts, 1),
                          swarm._replace(params=params), shard=shard, chunk=chunk, callback=cb,
                          n_dims=n_dims, seeds=seeds)
    res, st = sw.result, sw.result.state
    g_val = np.asarray(st.global_best_value)  # the glue on the host: no eager jnp op to compile
    pso_cost = float(np.min(g_val))
    iterations = np.asarray(st.step)
    per_point = 1 if slots else n_choices
    evaluations = int(per_point * n_particles * np.sum(1 + iterations))

    def choose(zs):
        return _choose(zs, data, criterion, all_choices)

    if deadline is not None:  # the last tilt choice's program, compiled at the end if not stored
        deadline -= pending(lambda: choose(jnp.zeros((1, n_dims), lower.dtype)),
                            within=deadline - time.perf_counter())

    best_z = jnp.asarray(np.asarray(st.global_best_position)[int(np.argmin(g_val))][:n_dims])
    best_cost = pso_cost
    starts = jnp.asarray(np.asarray(sw.starts)[:n_starts])
    search_on = n_starts > 0 and np.isfinite(pso_cost) and not pso_cost <= cut
    if search_on:
        t_choose = time.perf_counter()
        choices, vals = jax.block_until_ready(choose(starts))
        if deadline is not None:  # the two tilt choices at the end, each about this long,
            # and the stages' tails (sorting, positions, a few small calls): one more
            deadline -= 3.0 * (time.perf_counter() - t_choose)
        vals = np.asarray(vals)
        costs = np.where(np.isfinite(vals), sign * vals, np.inf)
        evaluations += int(n_starts * n_choices) if all_choices else 0

    skipped = list(_swarm_skipped(iterations, n_iterations,
                                  None if pso_cost <= cut else deadline))
    if search_on and refine_steps > 0 and n_refine > 0 and st_.late(deadline):
        skipped.append("refinement")
    if search_on and refine_steps > 0 and n_refine > 0 and not st_.late(deadline):
        r = int(min(n_refine, n_starts))
        true_cost, smooth_cost = _refine_costs(criterion)
        out = st_.refine_many(true_cost, smooth_cost, starts[:r], choices[:r], lower, upper,
                              refine_steps, learning_rate, (space, problem))
        evaluations += int(r * refine_steps)
        starts = starts.at[:r].set(out.position)
        costs = np.asarray(costs).copy()
        costs[:r] = np.asarray(out.value)
        search_on = not float(np.min(np.asarray(costs))) <= cut

    if search_on and polish_steps > 0:
        rounds = st_.halving_rounds(n_starts, polish_steps)
        out = st_.polish(Partial(fns.fixed_cost, data), starts, choices, lower, upper, rounds,
                         polish_params, deadline=deadline)
        if deadline is not None and len(out.round_costs) < len(rounds) and not out.reached:
            skipped.append(f"polish rounds {len(out.round_costs) + 1}-{len(rounds)} of "
                           f"{len(rounds)}")
        evaluations += out.evaluations
        starts, choices, costs = out.survivors

    if (search_on and epigraph_steps > 0 and n_epigraph > 0 and entry.pieces is not None
            and not float(np.min(np.asarray(costs))) <= cut):
        order = np.argsort(np.asarray(costs), kind="stable")[:n_epigraph]
        starts, choices = np.asarray(starts), np.asarray(choices)
        pieces = Partial(fns.fixed_pieces, data)
        mp = mm.MaxMinParams(threshold=np.inf if threshold is None else float(threshold))
        e_rounds = st_.halving_rounds(int(order.shape[0]), epigraph_steps)[:st_.EPIGRAPH_ROUNDS]
        # its set-up evaluates every start: about one step each, and its program's compilation
        if st_.late(deadline, 0.0, [lambda: mm.maxmin_init_jit(
                pieces, starts[order], choices[order], lower, upper, mp)]):
            skipped += _epigraph_skipped((), e_rounds)
        else:
            ep = st_.epigraph_polish(pieces, starts[order], choices[order], lower, upper,
                                     sp.periodic_mask(space), e_rounds, entry.sense, mp,
                                     deadline=deadline)
            evaluations += ep.evaluations
            starts, choices, costs = ep.z, ep.choices, ep.cost
            if deadline is not None and not float(np.min(np.asarray(costs))) <= cut:
                skipped += _epigraph_skipped(ep.steps, e_rounds)

    if search_on:
        # Re-optimise the tilt choice at the best candidate.
        i = int(np.argmin(np.asarray(costs)))
        c_best, v_best = choose(jnp.asarray(np.asarray(starts)[i][None]))
        evaluations += n_choices if all_choices else 0
        cost_i = sign * float(v_best[0])
        if np.isfinite(cost_i) and cost_i <= best_cost:
            best_cost, best_z = cost_i, starts[i]

    choice, value = choose(best_z[None])
    choice, value = int(choice[0]), value[0]
    sites = sp.decode(best_z, space, choice)
    return PlacementResult(sites=sites, z=best_z, value=float(value), choice=choice,
                           pso_value=sign * pso_cost, polish_value=sign * best_cost,
                           history=sign * np.asarray(res.history),
                           iterations=iterations, evaluations=evaluations,
                           seconds=time.perf_counter() - t0,
                           reached=bool(sign * float(value) <= cut), skipped=tuple(skipped))


#: Under a deadline, the share of the time left at the swarms' start that they may use when a
#: refinement, polish or epigraph stage follows (those climb where the swarms only found the
#: basin: the gap's epigraph steps take it from about 85 to 128 at the default sizes).
SWARM_SHARE = 0.5


def _swarm_deadline(deadline: float | None, later_work: int) -> float | None:
    """The swarms' own deadline: :data:`SWARM_SHARE` of the time left when later stages have
    work (``later_work`` > 0), else ``deadline``."""
    if deadline is None or later_work <= 0:
        return deadline
    now = time.perf_counter()
    return now + SWARM_SHARE * max(deadline - now, 0.0)


def _swarm_skipped(iterations, n_iterations: int, deadline) -> tuple[str, ...]:
    """The swarm iterations a deadline cut (none without one)."""
    done = int(np.max(iterations))
    if deadline is None or done >= n_iterations:
        return ()
    return (f"swarm iterations {done + 1}-{n_iterations} of {n_iterations}",)


def _epigraph_skipped(steps, rounds) -> list[str]:
    """The epigraph steps a deadline cut: per round, the steps not run."""
    out = []
    for r, (_, asked) in enumerate(rounds):
        done = steps[r] if r < len(steps) else 0
        if done < asked:
            out.append(f"epigraph round {r + 1}: steps {done + 1}-{asked} of {asked}")
    return out


def _check_init(init: str) -> None:
    if init not in greedy.INITS:
        raise ValueError(f"unknown init {init!r}; choose from {list(greedy.INITS)}")


class _Costs(NamedTuple):
    """The functions of (data = (space, problem), ...) a search of one criterion evaluates
    (:func:`_costs`); stages take them as ``Partial(fn, data)``."""

    objective: Callable  # (data, z (n_dims,)) -> () swarm cost, best tilt choice (or choice 0)
    slot_objective: Callable  # (data, y (n_dims + 1,)) -> () swarm cost at the slot floor(s)
    fixed_cost: Callable  # (data, z, choice) -> () cost at one tilt choice
    fixed_pieces: Callable | None  # (data, z, choice) -> (k,) pieces of a max-min criterion


@functools.lru_cache(maxsize=None)
def _costs(criterion: str, all_choices: bool) -> _Costs:
    """The stages' costs of a registry criterion, one set per (name, all_choices), so that the
    jits that take them (as pytree arguments) are reused across searches."""
    entry = get(criterion)

    def objective(data, z):
        space, problem = data
        return sp.make_objective(lambda s: entry.value(s, problem), space, entry.sense,
                                 all_choices)(z)

    def slot_objective(data, y):
        space, problem = data
        return sp.make_slot_objective(lambda s: entry.value(s, problem), space, entry.sense)(y)

    def fixed_cost(data, z, choice):
        space, problem = data
        return sp.make_fixed_cost(lambda s: entry.value(s, problem), space, entry.sense)(z,
                                                                                          choice)

    def fixed_pieces(data, z, choice):
        space, problem = data
        return sp.make_fixed_pieces(lambda s: entry.pieces(s, problem), space)(z, choice)

    return _Costs(objective, slot_objective, fixed_cost,
                  None if entry.pieces is None else fixed_pieces)


def _choose_impl(zs, data, criterion, all_choices):
    """Best tilt choice and its value at each of zs (B, n_dims): ((B,), (B,))."""
    space, problem = data
    entry = get(criterion)
    return jax.vmap(lambda z: sp.best_choice(lambda s: entry.value(s, problem), z, space,
                                             entry.sense, all_choices))(zs)


_CHOOSE_STATIC = ("criterion", "all_choices")
_choose = stored(jax.jit(_choose_impl, static_argnames=_CHOOSE_STATIC), _choose_impl,
                 _CHOOSE_STATIC)  # stored across processes


@functools.lru_cache(maxsize=None)
def _refine_costs(criterion: str):
    """(true, smooth) costs (z, choice, (space, problem)) -> () of a registry criterion, one
    pair per name (so the refinement's jit is cached across searches)."""
    entry = get(criterion)
    sign = _sign(entry.sense)

    def true_cost(z, c, data):
        space, problem = data
        v = sign * entry.value(sp.decode(z, space, c), problem)
        return jnp.where(sp.feasible(z, space), v, jnp.inf)

    def smooth_cost(z, c, data):
        space, problem = data
        return sign * entry.smooth(sp.decode(z, space, c), problem)

    return true_cost, smooth_cost


def summary(result: PlacementResult | RobustPlacement, problem: Problem, length: float,
            criteria: bool = True) -> dict:
    """The ``jifem place --json`` object of a search (JSON-able).

    Args:
      result: from :func:`place` or :func:`place_robust` (its sites, value, evaluations and
        seconds).
      problem: the problem every criterion is evaluated on (e.g. one whose robust model has
        more, fresh draws than the search's).
      length: member length L, mm (the layout rows give x / L).
      criteria: False: ``"criteria"`` is empty (a budget that leaves no time to evaluate them).

    Returns:
      {"best": the search's value, "layout": rows [x/L, theta deg, beta deg]
      (:func:`tube_rows`), "criteria": every registry criterion that
      applies (:func:`~jifem.placement.registry.evaluate_all`), "evaluations": criterion
      evaluations, "seconds": the search's wall time, s}.
    """
    return {"best": result.value,
            "layout": tube_rows(result.sites, length),
            "criteria": evaluate_all(result.sites, problem) if criteria else {},
            "evaluations": result.evaluations,
            "seconds": result.seconds}


def tube_rows(sites: Sites, length: float) -> list[list[float]]:
    """Rows [x/L, theta_deg, beta_deg] of a one-member layout, as the paper prints them."""
    x = np.asarray(sites.x) / float(length)
    th = np.rad2deg(np.asarray(sites.theta))
    be = np.rad2deg(np.asarray(sites.beta))
    return [[float(a), float(b), float(c)] for a, b, c in zip(x, th, be)]


class RobustPlacement(NamedTuple):
    """Outcome of :func:`place_robust`.

    Attributes:
      sites: the best layout (rows grouped by member; mm, rad). space: its
        :class:`~jifem.placement.space.LayoutSpace`. problem: its problem (its members'
        forms).
      sensors: the searched point sensors at their best places
        (:class:`~jifem.sensors.PointSensors`), or None when the space searches none.
      value: its Monte-Carlo worst ratio to the baseline (the decision's draws).
      screened: its analytic worst ratio. polished: its worst ratio on the polish's draws.
      n_spaces: member assignments searched (after the screen, if any; fewer past a deadline).
      evaluations: criterion evaluations (screen, PSO, polish, decision).
      seconds: wall time, compilation included.
      skipped: what a deadline cut, one line each (e.g. "decision of candidates 4-9 of 9");
        empty without one or when nothing was cut.
    """

    sites: Sites
    space: sp.LayoutSpace
    problem: PlacementProblem
    value: float
    screened: float
    polished: float
    n_spaces: int
    evaluations: int
    seconds: float
    sensors: Any = None
    skipped: tuple = ()
    passes: int = 1


def _starts(key, space, screen, swarm: cf.SwarmConfig, n_starts, start, chunk=None,
            callback=None, seeds=None, gate=None, screen_start=True):
    """(starts (k, n_dims), screened values (k,), evaluations, PSO result): the swarms'
    ``n_starts`` best personal bests on the analytic worst ratio of model ``screen`` (the
    swarms' first particles at ``seeds``), and ``start`` (the baseline) first when given.
    ``gate`` as :func:`jifem.optim.pso.pso_run_swarms`: where it stops the swarms' start, the
    seeds are the starts (PSO result None). ``screen_start=False``: the start's screened value
    is not measured (NaN)."""
    lower, upper = sp.bounds(space)
    cost = Partial(_screen_cost, data=(space, screen))  # traced data: one compilation
    sw = st_.swarm_starts(key, cost, lower, upper, n_starts, swarm, chunk=chunk,
                          callback=callback, personal=True, seeds=seeds, gate=gate)
    starts, screened = sw.starts, np.asarray(sw.costs)
    if sw.result is None and seeds is not None:  # the swarms never started: their seeds
        starts = jnp.asarray(seeds, starts.dtype).reshape(-1, starts.shape[1])
        screened = np.full(starts.shape[0], np.nan)
    if start is not None:
        starts = jnp.concatenate([jnp.asarray(start, starts.dtype)[None], starts])
        first = float(_screen_jit(start, (space, screen))) if screen_start else np.nan
        screened = np.concatenate([[first], screened])
    return starts, screened, sw.evaluations, sw.result


def _layout(z, space, fm):
    """(sites, model with z's point sensors) of search vector z: the gratings
    (:func:`~jifem.placement.space.decode`) and the searched sensors' x
    (:func:`~jifem.placement.space.decode_sensors`, :func:`~jifem.placement.criteria.with_sensors`)."""
    return sp.decode(z, space), rc.with_sensors(fm, sp.decode_sensors(z, space))


def _screen_cost(z, data):
    """The analytic worst ratio of search vector z in (space, model) ``data``; +inf where
    unusable or infeasible."""
    space, fm = data
    v = rc.worst_ratio(*_layout(z, space, fm))
    return jnp.where(jnp.isfinite(v) & sp.feasible(z, space), v, jnp.inf)


_screen_jit = stored(jax.jit(_screen_cost), _screen_cost)  # stored across processes
_worst_ratio_jit = stored(jax.jit(rc.worst_ratio), rc.worst_ratio)


def _space_ratios(z, data):
    """Per-entry ratios of search vector z in (space, model) ``data`` (the corrected polish's
    ratio function)."""
    space, fm = data
    r, ok = rc.entry_ratios(*_layout(z, space, fm))
    return r, ok & sp.feasible(z, space)


#: The short screen of :func:`rank_spaces`: one small swarm per member assignment.
SCREEN = cf.SwarmConfig(n_swarms=1, n_particles=16, n_iterations=20)


def rank_spaces(key: Array, problem: PlacementProblem, spaces, baseline: Sites | None, *,
                screen: cf.SwarmConfig = SCREEN, against: str = "entry",
                baseline_problem: PlacementProblem | None = None, model: dict | None = None,
                problems=None, log: Callable[[str], None] | None = None
                ) -> tuple[np.ndarray, np.ndarray, int]:
    """Screen member assignments cheaply: a short PSO on the analytic worst ratio per space.

    Args:
      key: PRNG key of the swarms (folded with each space's index).
      problem, spaces, baseline, against, baseline_problem, model, problems, log: as in
        :func:`place_robust`.
      screen: :class:`~jifem.placement.configs.SwarmConfig` of the short PSO per space.

    Returns:
      (order (n_spaces,) of the spaces, best first; their best analytic worst ratio (n_spaces,)
      in ``spaces`` order; evaluations).
    """
    model = {} if model is None else dict(model)
    values, evaluations = [], 0
    problems = [problem] * len(spaces) if problems is None else list(problems)
    for i, space in enumerate(spaces):
        analytic = rc.robust_model(problems[i], space.site_member(), baseline=baseline,
                                   against=against, baseline_problem=baseline_problem,
                                   sensors=sp.space_sensors(space), **model)
        _, screened, n_eval, _ = _starts(jax.random.fold_in(key, i), space, analytic, screen, 1,
                                         None if baseline is None else sp.encode(baseline, space))
        values.append(float(np.min(screened)))
        evaluations += n_eval
        if log is not None:
            log(f"screened member assignment {i + 1}/{len(spaces)} (counts {list(space.counts)}, "
                f"forms {list(problems[i].forms)}): analytic worst ratio {values[-1]:.4g}")
    values = np.asarray(values)
    return np.argsort(values, kind="stable"), values, evaluations


def place_robust(key: Array, problem: PlacementProblem, spaces, baseline: Sites | None, *,
                 swarm: cf.SwarmConfig = cf.SwarmConfig(2, 24, 30),
                 corrected: cf.CorrectedConfig = cf.CorrectedConfig(),
                 screen: cf.SwarmConfig = SCREEN, against: str = "entry",
                 n_spaces: int | None = None,
                 baseline_problem: PlacementProblem | None = None, model: dict | None = None,
                 chunk: int | None = None,
                 progress: Callable[[int, float], None] | None = None,
                 problems=None, log: Callable[[str], None] | None = None,
                 deadline: float | None = None, init: str = "random",
                 restarts: int = 0) -> RobustPlacement:
    """Search the layout that minimises the worst ratio of its error statistic to
    ``baseline``'s (or, ``against="reference"``, to the forward values), over any tube or frame.

    Args:
      key: PRNG key (split: swarms, polish draws, decision draws).
      problem: :class:`~jifem.placement.problem.PlacementProblem`.
      spaces: :class:`~jifem.placement.space.LayoutSpace` list (one per member
        assignment, :func:`~jifem.placement.space.layout_spaces`).
      baseline: the layout to beat (rows grouped by member), e.g. the paper's pattern repeated;
        None with ``against="reference"``.
      swarm: :class:`~jifem.placement.configs.SwarmConfig` of the PSO per space (on the analytic
        worst ratio).
      corrected: :class:`~jifem.placement.configs.CorrectedConfig`: candidates per space, the
        corrected polish (steps per round, rounds, learning rate, ``polish_draws``) and the
        decision's ``draws``
        (:func:`~jifem.placement.stages.polish_and_decide`).
      screen: :class:`~jifem.placement.configs.SwarmConfig` of :func:`rank_spaces`'s short
        screen (used only with ``n_spaces``).
      against: what each entry is divided by, "entry", "dof" or "reference"
        (:func:`~jifem.placement.criteria.robust_model`).
      n_spaces: search only this many member assignments, the best by :func:`rank_spaces`'s
        short screen (None: every one; the screen is skipped when there are no more).
      baseline_problem: the problem the baseline is evaluated on when its forms differ from
        ``problem``'s (:func:`~jifem.placement.criteria.robust_model`).
      model: further keywords of :func:`~jifem.placement.criteria.robust_model` (statistic,
        quantile, worst_of, dofs, perturbation), the same for the screen, polish and decision.
      chunk, progress: PSO iterations per jitted call, and ``progress(iterations_done,
        best_screened_value)`` (the first space's swarms).
      problems: one problem per space, for spaces of different forms (default ``problem`` for
        every one): the inverse form of each member becomes one more choice of the search.
      log: called with a line of text at each stage (the screen of each member assignment, the
        search of each), for progress on long runs.
      deadline: a :func:`time.perf_counter` value (None: none): the swarms stop at the first
        chunk that ends past it (default 25 iterations), no round of the corrected polish and no
        further member assignment starts after it; the candidates so far (the baseline first,
        where it lies in the space) are decided and the best returned (an anytime search).
      init: "random" or "greedy": the first particle of every swarm of each space at its
        greedy D-optimal layout (:func:`jifem.placement.greedy.greedy_d_optimal`, on the
        space's problem's sections).
      restarts: up to this many more passes of the whole search (every member assignment), each
        with its own swarm keys and the same polish and decision draws, so that their decided
        values compare on common random numbers; the best over every pass is returned. Under a
        ``deadline`` a pass starts only after a pass the deadline did not cut, while it is
        expected to end in time (the last pass's seconds, compilation left out, times
        :data:`~jifem.placement.stages.PACE_MARGIN`): a
        long budget buys more independent searches (a search's value varies from seed to seed
        more than a longer schedule improves it). 0: one pass.

    Returns:
      :class:`RobustPlacement` (``passes``: the passes run).
    """
    t0 = time.perf_counter()
    _check_init(init)
    k_search, k_polish, k_decide = jax.random.split(key, 3)
    decide_draws = int(corrected.draws)
    polish_draws = decide_draws if corrected.polish_draws is None else int(corrected.polish_draws)
    best, evaluations = None, 0
    spaces = list(spaces)
    problems = [problem] * len(spaces) if problems is None else list(problems)
    if len(problems) != len(spaces):
        raise ValueError(f"problems: one per space ({len(spaces)}), got {len(problems)}")
    if n_spaces is not None and len(spaces) > n_spaces:
        order, _, evaluations = rank_spaces(jax.random.fold_in(k_search, len(spaces)), problem,
                                            spaces, baseline, screen=screen, against=against,
                                            baseline_problem=baseline_problem, model=model,
                                            problems=problems, log=log)
        keep = sorted(order[:max(int(n_spaces), 1)])
        spaces, problems = [spaces[i] for i in keep], [problems[i] for i in keep]
    model = {} if model is None else dict(model)
    if deadline is not None and chunk is None:
        chunk = CHUNK

    models: dict = {}  # each space's error models, built once for every pass

    def one_pass(k_search, best, skipped, progress=None):
        """One search of every member assignment: (best, evaluations, searched)."""
        return _robust_pass(k_search, k_polish, k_decide, spaces, problems, baseline, best,
                            skipped, models, swarm=swarm, corrected=corrected, against=against,
                            baseline_problem=baseline_problem, model=model, chunk=chunk,
                            progress=progress, log=log, deadline=deadline, init=init,
                            polish_draws=polish_draws, decide_draws=decide_draws)

    skipped = []
    more = st_.pacer(deadline)  # a pass's pace, from the last one
    best, n_eval, searched = one_pass(k_search, None, skipped, progress)
    evaluations += n_eval
    passes, cut = 1, bool(skipped)
    while passes <= int(restarts) and not cut and not more():  # the last pass whole, another fits
        if log is not None:
            log(f"pass {passes + 1} of at most {int(restarts) + 1} (another seed)")
        cut_lines: list = []
        best, n_eval, _ = one_pass(jax.random.fold_in(k_search, RESTART_SALT + passes), best,
                                   cut_lines)
        evaluations += n_eval
        passes, cut = passes + 1, bool(cut_lines)
    if best is None:  # a deadline before any layout was held: the first space's start
        held = _held(spaces[0], problems[0], baseline, None, None, init, swarm, corrected)
        best = (held.value, held.sites, spaces[0], np.nan, np.nan, problems[0], None)
    value, sites, space, screened, polished, problem, sensors = best
    return RobustPlacement(sites=sites, space=space, problem=problem, value=value,
                           screened=screened, polished=polished, n_spaces=searched,
                           evaluations=evaluations, seconds=time.perf_counter() - t0,
                           sensors=sensors, skipped=tuple(skipped), passes=passes)


#: Folded into the swarm key of each pass after the first (:func:`place_robust`'s
#: ``restarts``): keys no member assignment's own fold (its index) takes.
RESTART_SALT = 1 << 20


def _memo(models: dict, key, build):
    """A thunk of ``build()`` kept in ``models`` under ``key`` once built (the passes of
    :func:`place_robust` share each space's error models; a probe of
    :func:`~jifem.optim.stored.pending` raises out of ``build`` and keeps nothing)."""
    def thunk():
        if key not in models:
            models[key] = build()
        return models[key]
    return thunk


def _robust_pass(k_search, k_polish, k_decide, spaces, problems, baseline, best, skipped,
                 models, *, swarm, corrected, against, baseline_problem, model, chunk, progress,
                 log, deadline, init, polish_draws, decide_draws):
    """One pass of :func:`place_robust` over ``spaces``: (best tuple (value, sites, space,
    screened, polished, problem, sensors) or None, evaluations, spaces searched), ``best``
    the best of the passes before, what a deadline cut appended to ``skipped``, each space's
    error models kept in ``models`` for the next pass."""
    paced = deadline is not None
    evaluations = 0

    def gate(program) -> bool:  # a unit of the swarms, stopped where it would end too late
        return st_.late(deadline, 0.0, [program])

    searched = 0
    for i, (space, problem) in enumerate(zip(spaces, problems)):
        if best is not None and st_.late(deadline):
            skipped.append(f"member assignments {i + 1}-{len(spaces)} of {len(spaces)}")
            break
        searched += 1
        if log is not None:
            log(f"searching member assignment {i + 1}/{len(spaces)} (counts "
                f"{list(space.counts)}, forms {list(problem.forms)})")
        member = space.site_member()
        kw = dict(baseline=baseline, against=against, baseline_problem=baseline_problem,
                  sensors=sp.space_sensors(space), **model)
        start = None if baseline is None else sp.encode(baseline, space)
        # the start's worst ratio on any draws, known: the baseline against its own entries
        first_value = (1.0 if start is not None and against == "entry" and space.n_point == 0
                       and not model.get("fail_safe") else None)

        analytic_model = _memo(models, ("analytic", i), lambda problem=problem, member=member,
                               kw=kw: rc.robust_model(problem, member, **kw))

        if paced and st_.late(deadline, 0.0, [analytic_model]):  # its build or load
            held = _held(space, problem, baseline, start, first_value, init, swarm, corrected)
            skipped += _where(held.skipped, i if len(spaces) > 1 else None)
            if best is None or held.value < best[0]:
                best = (held.value, held.sites, space, np.nan, np.nan, problem, None)
            continue
        analytic = analytic_model()

        polish_model = _memo(models, ("polish", i), lambda problem=problem, member=member, kw=kw: (
            space, rc.robust_model(problem, member, k_polish, estimator="montecarlo",
                                   n_draws=polish_draws, **kw)))
        decide_model = _memo(models, ("decide", i), lambda problem=problem, member=member, kw=kw: (
            space, rc.robust_model(problem, member, k_decide, estimator="montecarlo",
                                   n_draws=decide_draws, **kw)))

        cb = None
        if (progress is not None and i == 0) or deadline is not None:
            def cb(done, states, first=i == 0, stop=st_.pacer(deadline)):
                # waits for the chunk: the pacer measures its work, not its dispatch (JAX
                # returns at once; unwaited, a 5-s search's chunks were paced at 4 ms and it
                # ended 7.6 s late)
                best = float(jnp.min(states.global_best_value))
                if progress is not None and first:
                    progress(done, best)
                return stop()  # before a chunk that would end past the deadline
        seeds = None
        if init == "greedy":
            seeds = greedy.seed_vector(problem_of(problem), space)[None]
        starts, screened, n_eval, pso_res = _starts(jax.random.fold_in(k_search, i), space,
                                                    analytic, swarm, int(corrected.candidates),
                                                    start, chunk, cb, seeds,
                                                    gate if paced else None,
                                                    screen_start=not paced)
        lower, upper = sp.bounds(space)
        out = st_.polish_and_decide(_space_ratios, starts, lower, upper, (space, analytic),
                                    polish_model if paced else polish_model(),
                                    decide_model if paced else decide_model(), corrected,
                                    deadline=deadline,
                                    first_value=first_value if paced else None)
        if deadline is not None:
            done = -1 if pso_res is None else int(np.max(np.asarray(pso_res.state.step)))
            skipped += _robust_skipped(done, swarm, corrected, out, starts.shape[0],
                                       i if len(spaces) > 1 else None)
        evaluations += n_eval + out.evaluations
        if starts.shape[0] == 0:  # nothing held: no baseline in the space, no seed, no swarm
            continue
        j = int(np.argmin(out.decided))
        if best is None or out.decided[j] < best[0]:
            sites, fm = _layout(out.z[j], space, analytic)
            screened_j = (np.nan if paced and st_.late(deadline, 0.0, [
                lambda: _worst_ratio_jit(sites, fm)]) else float(_worst_ratio_jit(sites, fm)))
            best = (float(out.decided[j]), sites, space, screened_j, float(out.polished[j]),
                    problem, sp.decode_sensors(out.z[j], space))
    return best, evaluations, searched


def _where(lines, space) -> list[str]:
    """``lines`` prefixed "assignment k: " when there are several member assignments."""
    return list(lines) if space is None else [f"assignment {space + 1}: {x}" for x in lines]


def held_layout(space: sp.LayoutSpace, problem: PlacementProblem | None, baseline: Sites | None,
                against: str = "entry", init: str = "random",
                swarm: cf.SwarmConfig = cf.SwarmConfig(2, 24, 30),
                corrected: cf.CorrectedConfig = cf.CorrectedConfig()) -> RobustPlacement:
    """What :func:`place_robust` returns when a deadline fits none of its units (not even the
    build of its analytic model; a command may call it before building its problem): the
    baseline where it lies in the space, its value 1 against its own entries (else NaN), else
    the greedy start (``init="greedy"`` and a problem), else the middle of the space's box;
    every stage named in ``skipped``. Arguments as :func:`place_robust`'s."""
    start = None if baseline is None else sp.encode(baseline, space)
    first = (1.0 if start is not None and against == "entry" and space.n_point == 0 else None)
    return _held(space, problem, baseline, start, first, init, swarm, corrected)


def _held(space, problem, baseline, start, first_value, init, swarm: cf.SwarmConfig,
          corrected: cf.CorrectedConfig) -> RobustPlacement:
    """:func:`held_layout` with the start (the baseline's z or None) and its known value."""
    if start is not None:
        sites, value = baseline, np.nan if first_value is None else float(first_value)
    else:
        if init == "greedy" and problem is not None:
            z = greedy.seed_vector(problem_of(problem), space)
        else:
            lower, upper = (np.asarray(b) for b in sp.bounds(space))
            z = 0.5 * (lower + upper)
        sites, value = sp.decode(jnp.asarray(z), space), np.nan
    skipped = skipped_stages(swarm.n_iterations, corrected.rounds, corrected.steps,
                             "baseline" if start is not None else "start")
    return RobustPlacement(sites=sites, space=space, problem=problem, value=value,
                           screened=np.nan, polished=np.nan, n_spaces=0, evaluations=0,
                           seconds=0.0, skipped=tuple(skipped))


def _robust_skipped(iterations: int, swarm: cf.SwarmConfig, corrected: cf.CorrectedConfig,
                    out: st_.PolishOutcome, n_candidates: int, space) -> list[str]:
    """What a deadline cut in one member assignment's search (the swarms ran ``iterations``;
    -1: their start did not run either): swarm iterations, polish rounds, the decision of
    candidates ("assignment k: ..." when there are several)."""
    if iterations < 0:
        lines = skipped_stages(swarm.n_iterations, 0, 0)[:1]
    else:
        lines = list(_swarm_skipped(iterations, swarm.n_iterations, True))
    if corrected.steps > 0 and out.rounds < corrected.rounds:
        lines.append(f"polish rounds {out.rounds + 1}-{corrected.rounds} of "
                     f"{corrected.rounds}" + ("" if np.all(np.isfinite(out.polished))
                                              else " (and its first measurement)"))
    if out.n_decided < n_candidates:
        lines.append(f"decision of candidates {out.n_decided + 1}-{n_candidates} of "
                     f"{n_candidates} (decided first: the baseline where there is one, then "
                     f"the best polished)")
    return _where(lines, space)
