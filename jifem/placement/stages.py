"""The stages of a placement search, each a small function with its own settings.

- :func:`swarm_starts`: PSO swarms (vmapped over particles and swarms), and the best distinct
  starts they leave (each swarm's best, then the best other personal bests);
- :func:`refine_many`: Adam on a smoothed criterion, per start, at its tilt choice;
- :func:`polish`: batched Nelder-Mead with successive halving on the true criterion;
- :func:`epigraph_polish`: proximal epigraph steps on the pieces of a max-min criterion (the gap);
- :func:`polish_and_decide`: the robust criteria's polish on the analytic model corrected by the
  Monte Carlo, then the decision on other draws.

Nelder-Mead polish of placement candidates:

The starts (the swarms' bests, one per swarm, so they are distinct) are polished together by
:mod:`jifem.optim.neldermead` on the true criterion at each start's tilt choice. The budget goes
where it pays by successive halving: all B starts run ``steps`` steps, the best B / factor of
them (by their current best value) ``factor_steps`` times as many more, and so on down to one
start, each round continuing the surviving simplices rather than restarting them. The polish
never returns a worse value than the best start's, and it stops (every round) as soon as a
start reaches the threshold.
"""

from __future__ import annotations

import functools
import time
from typing import Callable, NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np
import optax

from jifem._typing import Array
from jifem.config import compile_seconds
from jifem.optim import maxmin as mm
from jifem.optim import neldermead as nm
from jifem.optim import pso
from jifem.optim.refine import RefineResult, make_refiner
from jifem.optim.stored import pending, recorded_run, stored
from jifem.placement.configs import CorrectedConfig, SwarmConfig
from jifem.uncertainty.statistics import soft_max

__all__ = ["late", "pacer", "DEADLINE_STEPS", "PACE_MARGIN", "HALVING_FACTOR", "STEP_GROWTH", "EPIGRAPH_ROUNDS", "PolishResult", "halving_rounds",
           "polish", "EpigraphOutcome", "epigraph_polish", "SwarmStarts", "swarm_starts", "refine_many",
           "STEP_DECAY", "PolishOutcome",
           "polish_and_decide"]

#: A paced unit is expected to take this times its last unit's pace (a loaded machine's pace
#: varies from unit to unit: a 5-s gap search ended 10 ms past its deadline at 1.0).
PACE_MARGIN = 1.2
#: Default rounds: 8 times fewer starts, 4 times the steps, each round (few rounds: each batch
#: size is one more compilation).
HALVING_FACTOR = 8
STEP_GROWTH = 4
#: Rounds of the epigraph polish (a third round of 1/64 of the starts paid nothing measured).
EPIGRAPH_ROUNDS = 2
#: Steps per call of a round run under a deadline (how soon the epigraph polish sees it: one
#: step on the gap's 128 starts takes a fraction of a second on the 2 cores).
DEADLINE_STEPS = 2


class PolishResult(NamedTuple):
    """Outcome of :func:`polish`.

    Attributes:
      z: (2 m,) best layout found (mm, rad).
      choice: () its tilt choice (the start's, fixed during the polish).
      cost: () its cost (minimisation sense; <= the best start's cost).
      start_cost: () best cost among the starts.
      round_costs: best cost after each round (list of floats).
      evaluations: criterion evaluations spent (int).
      reached: whether the threshold was reached.
      survivors: (z (k, 2 m), choice (k,), cost (k,)) the last round's starts, best first.
    """

    z: Array
    choice: Array
    cost: Array
    start_cost: Array
    round_costs: list
    evaluations: int
    reached: bool
    survivors: tuple = ()


def halving_rounds(n_starts: int, steps: int, factor: int = HALVING_FACTOR,
                   growth: int = STEP_GROWTH) -> list[tuple[int, int]]:
    """Rounds (starts kept, steps) of successive halving: ``factor`` times fewer starts and
    ``growth`` times the steps each round, while at least one start is left.

    >>> halving_rounds(128, 200)
    [(128, 200), (16, 800), (2, 3200)]
    >>> halving_rounds(4, 100)
    [(4, 100)]
    """
    rounds, n, s = [], int(n_starts), int(steps)
    while n >= 1 and s > 0:
        rounds.append((n, s))
        n, s = n // factor, s * growth
    return rounds


def _take(state: nm.NMState, idx: Array) -> nm.NMState:
    return nm.NMState(simplex=state.simplex[idx], values=state.values[idx],
                      evaluations=state.evaluations[idx], restarts=state.restarts[idx],
                      step=state.step)


def late(deadline: float | None, need: float = 0.0, programs=()) -> bool:
    """Whether ``deadline`` (a :func:`time.perf_counter` value; None: never) has passed, or
    will have passed after ``need`` more seconds (the expected duration of the next unit of
    work, s) and the compilation of its ``programs`` (thunks, one call of a stored program
    each: :func:`jifem.optim.stored.pending`, 0 where compiled in this process or stored):
    every stage checks it before each unit and returns what it has (an anytime search)."""
    if deadline is None:
        return False
    now = time.perf_counter()
    for program in programs:
        if now + need > deadline:  # late already: nothing more is probed
            break
        need += pending(program, within=deadline - now - need)
    return now + need > deadline


def _late_first(deadline: float | None, unit) -> bool:
    """Whether a stage's first unit, whose pace nothing has measured yet, would end past
    ``deadline`` at its program's recorded run (:func:`jifem.optim.stored.recorded_run`, times
    :data:`PACE_MARGIN`), where that program ran in this process already: :func:`pending` then
    counts nothing for it (in a fresh process it counts the load and the recorded run). In the
    benchmark's process a robust search's first polish measurement (0.66 s) and decision were
    started 0.5 s before a 5-s deadline on an estimate of 0."""
    if deadline is None or pending(unit) != 0.0:
        return False
    return late(deadline, PACE_MARGIN * recorded_run(unit))


def pacer(deadline: float | None, work: float = 1.0) -> Callable[..., bool]:
    """A stop test for a loop of units of work under ``deadline``: ``stop(next_work,
    programs=())`` is :func:`late` with the need of the next unit estimated from the last one's
    seconds per unit of work (starts x steps, evaluations; 1 for equal units) times
    ``next_work``, its compilation left out (a first call compiles or loads its program, the
    next ones do not), and the compilation its ``programs`` still need added (thunks of the
    unit's stored programs: nothing where they are compiled in this process or lie in the
    program store). ``work`` is the work done between this call and the first ``stop`` (the
    stage's set-up, or its first unit)."""
    last = {"t": time.perf_counter(), "c": compile_seconds(), "work": float(work)}

    def stop(next_work: float = 1.0, programs=()) -> bool:
        if deadline is None:
            return False
        now, c = time.perf_counter(), compile_seconds()
        rate = max(now - last["t"] - (c - last["c"]), 0.0) / max(last["work"], 1e-12)
        last.update(t=now, c=c, work=float(next_work))
        return late(deadline, PACE_MARGIN * rate * float(next_work), programs)

    return stop


def polish(cost, starts: Array, choices: Array, lower: Array, upper: Array,
           rounds: list[tuple[int, int]], params: nm.NMParams = nm.NMParams(), *,
           deadline: float | None = None) -> PolishResult:
    """Polish ``starts`` (B, 2 m) at fixed ``choices`` (B,) by successive-halving Nelder-Mead.

    Args:
      cost: (z, choice) -> () to minimise, e.g. a :class:`jax.tree_util.Partial` of a
        module-level function and its data (traced: one compilation for every value of the
        data; any other callable is hashed, so the same function object reuses it).
      starts: (B, 2 m) layouts. choices: (B,) int tilt choices.
      lower, upper: (2 m,) box.
      rounds: [(starts kept, steps), ...] (:func:`halving_rounds`); the first count is capped at B.
      params: :class:`~jifem.optim.neldermead.NMParams` (threshold in the cost's sense).
      deadline: no round starts that would end after it (:func:`pacer`); the best so far is
        returned (its ``round_costs`` one per round run).

    Returns:
      :class:`PolishResult`.
    """
    stop = pacer(deadline, starts.shape[0] * (starts.shape[1] + 1))  # the simplices' vertices
    state = nm.nm_init_jit(cost, starts, choices, lower, upper, params)
    start_cost = jnp.min(state.values[:, 0])
    spent = 0
    round_costs = []
    choices = jnp.asarray(choices)
    for n_keep, steps in rounds:
        n_keep = min(n_keep, state.values.shape[0])
        if stop(2 * n_keep * steps):  # about two evaluations a step
            break
        order = jnp.argsort(state.values[:, 0])[:n_keep]
        # simplices dropped here are paid for already
        spent += int(jnp.sum(state.evaluations)) - int(jnp.sum(state.evaluations[order]))
        state, choices = _take(state, order), choices[order]
        state = nm.nm_continue(state, cost, choices, params, lower, upper, n_steps=steps)
        best = float(jnp.min(state.values[:, 0]))
        round_costs.append(best)
        if best <= float(params.threshold):
            break
    spent += int(jnp.sum(state.evaluations))
    order = jnp.argsort(state.values[:, 0])
    b = int(order[0])
    cost_b = state.values[b, 0]
    return PolishResult(z=state.simplex[b, 0], choice=choices[b], cost=cost_b,
                        start_cost=start_cost, round_costs=round_costs, evaluations=spent,
                        reached=bool(cost_b <= float(params.threshold)),
                        survivors=(state.simplex[order, 0], choices[order],
                                   state.values[order, 0]))


class EpigraphOutcome(NamedTuple):
    """Outcome of :func:`epigraph_polish`.

    Attributes:
      z: (k, 2 m) the last round's points, best first. choices: (k,) their tilt choices.
      cost: (k,) their costs in the minimisation sense (each <= its start's).
      evaluations: criterion evaluations spent.
      steps: the steps each round ran (one per round run; fewer than asked where a deadline
        cut it).
    """

    z: Array
    choices: Array
    cost: Array
    evaluations: int
    steps: tuple = ()


def epigraph_polish(pieces, starts: Array, choices: Array, lower: Array, upper: Array,
                    periodic, rounds: list[tuple[int, int]], sense: str,
                    params: mm.MaxMinParams = mm.MaxMinParams(), *,
                    deadline: float | None = None) -> EpigraphOutcome:
    """Polish ``starts`` (B, 2 m) at fixed ``choices`` by proximal epigraph steps
    (:mod:`jifem.optim.maxmin`) on the pieces of a max-min criterion (maximised), by
    successive halving: ``rounds`` [(starts kept, steps), ...] as in :func:`polish`.

    Args:
      pieces: (z, choice) -> (k,) the pieces (a Partial of a module-level function and its
        data reuses one compilation, as in :func:`polish`).
      starts: (B, 2 m) layouts. choices: (B,) int tilt choices.
      lower, upper: (2 m,) box. periodic: (2 m,) bool, coordinates that wrap.
      rounds: [(starts kept, steps), ...]. sense: must be "max".
      params: :class:`~jifem.optim.maxmin.MaxMinParams` (threshold in the criterion's sense).
      deadline: a round runs in pieces of :data:`DEADLINE_STEPS` steps, and no piece starts
        that would end after it (:func:`pacer`: the time of the last piece, or of the start's
        evaluation for the first, per start and step; the state carries over exactly). A round
        before the last hands its best starts on to the last round at once (:func:`_hand_on`)
        where the rest of the schedule (its steps left and the later rounds', starts x steps,
        at its last piece's pace, or before its first piece at its program's recorded first
        run) and the first calls of the programs still to run would not
        fit, while the last round's first call does.

    Returns:
      :class:`EpigraphOutcome`.
    """
    if sense != "max":
        raise ValueError("the epigraph polish maximises a minimum: sense must be 'max'")
    stop = pacer(deadline, starts.shape[0])  # the start's evaluation: about one step each
    state = mm.maxmin_init_jit(pieces, starts, choices, lower, upper, params)
    periodic = jnp.asarray(periodic)
    spent, ran, cut = 0, [], False
    rounds = [(min(n, starts.shape[0]), k) for n, k in rounds]
    for r, (n_keep, steps) in enumerate(rounds):
        order = jnp.argsort(-state.value)[:n_keep]
        kept = jax.tree_util.tree_map(lambda a: a[order] if a.ndim else a, state)
        later = sum(n * k for n, k in rounds[r + 1:])  # start-steps of the rounds after it
        done, pace = 0, None
        while done < steps:  # under a deadline in pieces of DEADLINE_STEPS, paced between
            n = steps if deadline is None else min(DEADLINE_STEPS, steps - done)
            if done == 0:
                spent += (int(jnp.sum(state.evaluations))
                          - int(jnp.sum(state.evaluations[order])))
                state, choices = kept, choices[order]
            if later and deadline is not None:
                if pace is None:  # before the round's first piece: its program's recorded run
                    pace = recorded_run(lambda n=n: mm.maxmin_continue(
                        state, pieces, choices, params, lower, upper, periodic,
                        n_steps=n)) / (n_keep * n)
                if _hand_on(state, choices, rounds[-1][0], deadline,
                            pace * ((steps - done) * n_keep + later), pieces, params, lower,
                            upper, periodic):
                    break  # the best starts go on to the last round now
            # a round's first piece is a new program (its batch): its compilation counts
            if stop(order.shape[0] * n, [
                    lambda n=n: mm.maxmin_continue(state, pieces, choices, params, lower,
                                                   upper, periodic, n_steps=n)]):
                cut = True
                break
            t, c = time.perf_counter(), compile_seconds()
            state = mm.maxmin_continue(state, pieces, choices, params, lower, upper, periodic,
                                       n_steps=n)
            if deadline is not None:  # the pace of the piece itself, not of its dispatch
                state = jax.block_until_ready(state)
                pace = max(time.perf_counter() - t - (compile_seconds() - c), 0.0) / (
                    n_keep * n)
            done += n
        ran.append(done)
        if cut or float(jnp.max(state.value)) >= float(params.threshold):
            break
    spent += int(jnp.sum(state.evaluations))
    order = jnp.argsort(-state.value)
    z = mm.maxmin_position(state, lower, upper)[order]
    return EpigraphOutcome(z, choices[order], -state.value[order], spent, tuple(ran))


def _hand_on(state, choices, n_last, deadline, rest, pieces, params, lower, upper, periodic):
    """Whether a round before the last hands its best starts on to the last round now: the last
    round's first call fits before ``deadline``, but the rest of the schedule (``rest`` s at the
    round's measured pace; before its first piece, at its program's recorded first run,
    :func:`jifem.optim.stored.recorded_run`, 0 where none is recorded) with the first calls of this round's piece
    program and of the last round's (their loads and first runs where this process has not run
    them, :func:`jifem.optim.stored.pending`) does not. Short of time, the steps go to the last
    round's few best starts, where they climb furthest."""
    def piece(st, ch):
        return lambda: mm.maxmin_continue(st, pieces, ch, params, lower, upper, periodic,
                                          n_steps=DEADLINE_STEPS)

    best = jax.tree_util.tree_map(lambda a: a[:n_last] if a.ndim else a, state)
    last = piece(best, choices[:n_last])
    return not late(deadline, 0.0, [last]) and late(deadline, rest, [piece(state, choices), last])


class SwarmStarts(NamedTuple):
    """Outcome of :func:`swarm_starts`.

    Attributes:
      result: the :class:`~jifem.optim.pso.PSOResult` of the swarms; None when a gate stopped
        their start (then no starts: ``starts`` (0, n_dims)).
      starts: (k, n_dims) the best distinct starts: each swarm's best (best first), then the
        best other personal bests.
      costs: (k,) their costs (minimisation sense).
      evaluations: objective evaluations of the swarms.
    """

    result: pso.PSOResult
    starts: Array
    costs: Array
    evaluations: int


def swarm_starts(key: Array, objective, lower: Array, upper: Array, n_starts: int,
                 swarm: SwarmConfig = SwarmConfig(), *, shard: bool | None = False,
                 chunk: int | None = None, callback=None, n_dims: int | None = None,
                 personal: bool = False, seeds: Array | None = None,
                 gate=None) -> SwarmStarts:
    """Run ``swarm.n_swarms`` swarms (one key each, split from ``key``) and keep the
    ``n_starts`` best distinct starts.

    Args:
      key: PRNG key. objective: z -> () cost to minimise (a Partial of a
        module-level function and its data reuses one compilation across searches).
      lower, upper: (d,) the box. n_starts: starts kept.
      swarm: :class:`~jifem.placement.configs.SwarmConfig`, the swarms' sizes and
        hyperparameters.
      shard, chunk, callback, gate: as :func:`jifem.optim.pso.pso_run_swarms` (a gate that
        stops the swarms' start leaves no starts).
      n_dims: keep only the first ``n_dims`` coordinates (a tilt slot coordinate dropped).
      personal: rank every personal best of every swarm together (the robust searches) instead
        of each swarm's best first.
      seeds: (k, objective's n_dims) the first particles of every swarm (None: uniform).
    """
    chex.assert_shape([lower, upper], (lower.shape[0],))
    n_particles = int(swarm.n_particles)
    res = pso.pso_run_swarms(jax.random.split(key, swarm.n_swarms), objective, lower, upper,
                             swarm.params, n_particles=n_particles,
                             n_iterations=swarm.n_iterations, shard=shard, chunk=chunk,
                             callback=callback, seeds=seeds, gate=gate)
    if res is None:
        d = lower.shape[0] if n_dims is None else n_dims
        return SwarmStarts(None, jnp.zeros((0, d), lower.dtype), jnp.zeros((0,), lower.dtype), 0)
    st = res.state
    d = st.best_position.shape[-1] if n_dims is None else n_dims
    evaluations = int(n_particles * np.sum(1 + np.asarray(st.step)))
    # the ranking on the host: each eager jnp op of a fresh process is lowered and compiled (or
    # loaded) on its first call, about 30-50 ms each (a 5-s gap command spent 0.34 s here)
    best_pos = np.asarray(st.best_position)
    pos = best_pos.reshape(-1, best_pos.shape[-1])[:, :d]
    val = np.asarray(st.best_value).reshape(-1)
    n_starts = max(1, int(n_starts))
    if personal:
        order = np.argsort(val, kind="stable")[:min(n_starts, pos.shape[0])]
        return SwarmStarts(res, jnp.asarray(pos[order]), jnp.asarray(val[order]), evaluations)
    g_val = np.asarray(st.global_best_value)
    g_order = np.argsort(g_val, kind="stable")
    starts = np.asarray(st.global_best_position)[g_order][:, :d]
    costs = g_val[g_order]
    if n_starts > g_val.shape[0]:
        extra = np.argsort(val, kind="stable")[: n_starts - g_val.shape[0]]
        starts = np.concatenate([starts, pos[extra]])
        costs = np.concatenate([costs, val[extra]])
    return SwarmStarts(res, jnp.asarray(starts[:n_starts]), jnp.asarray(costs[:n_starts]),
                       evaluations)


def refine_many(true_cost, smooth_cost, starts: Array, choices: Array, lower: Array,
                upper: Array, n_steps: int, learning_rate: float, problem) -> RefineResult:
    """Adam on ``smooth_cost`` from each start at its own (fixed) tilt choice, keeping the best
    iterate by ``true_cost``; vmapped, one jit per pair of cost functions.

    Args:
      true_cost, smooth_cost: (z, choice, problem) -> () to minimise (module-level functions or
        functions kept between calls: the jit is cached on them).
      starts: (B, n_dims). choices: (B,) int. lower, upper: (n_dims,) box.
      n_steps: Adam steps. learning_rate: on the sigmoid-reparametrised variables.
      problem: a pytree passed to the costs (traced, not closed over).
    """
    chex.assert_rank(starts, 2)
    chex.assert_shape([lower, upper], (starts.shape[1],))
    chex.assert_shape(choices, (starts.shape[0],))
    return _refine_jit(true_cost, smooth_cost, int(n_steps))(
        starts, jnp.asarray(choices), lower, upper, jnp.asarray(learning_rate), problem)


@functools.lru_cache(maxsize=32)
def _refine_jit(true_cost, smooth_cost, n_steps):
    @jax.jit
    def run(starts, choices, lower, upper, lr, problem):
        def one(x0, c):
            init, update = make_refiner(lambda z: true_cost(z, c, problem),
                                        lambda z: smooth_cost(z, c, problem), lower, upper,
                                        optax.adam(lr))
            s0 = init(x0)
            s, (h, sh) = jax.lax.scan(lambda st, _: update(st), s0, None, length=n_steps)
            return RefineResult(position=s.best_position, value=s.best_value,
                                initial_value=s0.best_value, history=h, smooth_history=sh)

        return jax.vmap(one)(starts, choices)

    return run


#: Rounds of the corrected polish; Adam steps per round; the first round's step (on the
#: sigmoid-reparametrised variables), halved each round.
STEP_DECAY = 0.5

#: r(z, model) -> (per-entry ratios (...,), () bool: the layout is usable).
RatioFn = Callable[[Array, object], tuple[Array, Array]]


class PolishOutcome(NamedTuple):
    """Outcome of :func:`polish_and_decide`.

    Attributes:
      z: (n, n_dims) the polished candidates.
      polished: (n,) their worst ratio on the ``polish`` draws (numpy; NaN where a deadline
        left no time to measure them).
      decided: (n,) their worst ratio on the ``decide`` draws (numpy; +inf where unusable or
        not decided before a deadline).
      evaluations: criterion evaluations spent (measurements and Adam steps).
      rounds: rounds of the polish run. n_decided: candidates decided.
    """

    z: Array
    polished: np.ndarray
    decided: np.ndarray
    evaluations: int
    rounds: int = 0
    n_decided: int = 0


def polish_and_decide(ratios: RatioFn, starts: Array, lower: Array, upper: Array, screen,
                      polish, decide,
                      config: CorrectedConfig = CorrectedConfig(), *,
                      deadline: float | None = None,
                      first_value: float | None = None) -> PolishOutcome:
    """Polish ``starts`` on the analytic model corrected by the Monte Carlo, then judge them.

    Args:
      ratios: r(z, model) -> (per-entry ratios, usable), traceable; the worst entry is minimised
        (a module-level function: the jitted measurement and steps are cached on it, and
        ``model`` is passed to them as a pytree, never closed over).
      starts: (n, n_dims) candidate search vectors (the first, e.g. the baseline, is decided
        first under a deadline).
      lower, upper: (n_dims,) box of the search vector.
      screen: model of the analytic estimator (it steers the polish).
      polish: model of the Monte Carlo on fixed draws (the corrections), or a function of no
        arguments that builds it when it is first needed (under a deadline, only while its
        build fits: :func:`late` of the call, e.g. a stored value's load).
      decide: model of the Monte Carlo on other draws (the decision), or a function that builds
        it, as ``polish``.
      config: :class:`~jifem.placement.configs.CorrectedConfig` (its ``steps`` per round,
        ``rounds``, ``learning_rate`` and ``tau``; ``steps=0``: the candidates are judged as
        they are; its draws and candidates are the caller's, who built the models and starts).
      deadline: no build, measurement or round of the polish starts that would end after it
        (:func:`pacer`, :func:`late` with the unit's programs); the decision then measures one
        candidate at a time, the first and the best polished first, while they fit (the rest
        stay undecided, +inf).
      first_value: the first start's worst ratio on any draws when it is known without
        measuring it (the baseline against its own entries on the same draws: 1); under a
        deadline it is then not measured, unless the polish moved it. None: measured like the
        others.

    Returns:
      :class:`PolishOutcome`.
    """
    chex.assert_rank(starts, 2)
    chex.assert_shape([lower, upper], (starts.shape[1],))
    polish_steps, polish_rounds = int(config.steps), int(config.rounds)
    learning_rate, tau = float(config.learning_rate), float(config.tau)
    n = starts.shape[0]
    measure, steer = _corrected_jits(ratios, int(polish_steps), float(tau))
    lower, upper = jnp.asarray(lower), jnp.asarray(upper)
    models = {"polish": polish, "decide": decide}

    def built(which):
        """The model, built now if it is a builder; None where its build does not fit."""
        m = models[which]
        if callable(m):
            if late(deadline, 0.0, [m]):
                return None
            m = models[which] = m()
        return m

    def worst(r):
        return np.max(np.asarray(r).reshape(n, -1), axis=1)

    cands = starts
    evaluations, rounds = 0, 0
    best_v = np.full(n, np.nan)
    start_v = np.nan
    shifted = np.zeros(n, bool)  # candidates the polish moved from their start
    stop = pacer(deadline, 1.0 / 3.0)  # a round: about three times the measurement below
    # a program not compiled yet (nor stored) adds its compilation to the need of its unit
    polish = built("polish") if n else None
    if polish is not None and not late(deadline, 0.0, [lambda: measure(cands, polish)]) and not (
            _late_first(deadline, lambda: measure(cands, polish))):
        r_mc = r_best = measure(cands, polish)
        best_v = worst(r_mc)
        start_v = float(best_v[0])  # the first start's own, should the polished one not fit
        evaluations = n
        for k in range(int(polish_rounds) if polish_steps > 0 else 0):
            lr = jnp.asarray(learning_rate * STEP_DECAY ** k)
            if stop(1.0, [lambda: measure(cands, screen),
                          lambda: steer(cands, r_mc, lr, lower, upper, screen)]):
                break
            corr = r_mc / measure(cands, screen)
            corr = jnp.where(jnp.isfinite(corr) & (corr > 0), corr, 1.0)
            moved = steer(cands, corr, lr, lower, upper, screen)
            r_mc = measure(moved, polish)
            v = worst(r_mc)
            evaluations += n * (1 + int(polish_steps) + 1)
            better = np.asarray(v < best_v)
            keep = jnp.asarray(better).reshape((n,) + (1,) * (r_mc.ndim - 1))
            cands = jnp.where(jnp.asarray(better)[:, None], moved, cands)
            r_mc = jnp.where(keep, r_mc, r_best)
            best_v = np.where(better, v, best_v)
            shifted |= better
            r_best = r_mc
            rounds += 1
    if deadline is None:
        decided = worst(measure(cands, built("decide")))
        return PolishOutcome(z=cands, polished=best_v, decided=decided,
                             evaluations=evaluations + n, rounds=rounds, n_decided=n)
    # Anytime: one candidate at a time (one program for any n), the first (the baseline) and
    # the best polished first, the others best polished first, while they fit.
    ranked = [int(i) for i in np.argsort(np.nan_to_num(best_v, nan=np.inf), kind="stable")]
    decided = np.full(n, np.inf)
    # the first start's known value holds where the polish left it in place (a polished
    # baseline is a candidate like the others: it was the best decided of a C4 search)
    known = first_value is not None and n > 0 and not shifted[0]
    if known:
        decided[0] = float(first_value)
    queue = ([] if known or n == 0 else [0]) + [i for i in ranked if i != 0]
    n_decided = 1 if known else 0
    stop = pacer(deadline)  # its first test: the measurement's load and recorded run
    for k, i in enumerate(queue):
        decide = built("decide")
        if decide is None:
            break

        def unit(i=i, decide=decide):
            return measure(cands[i][None], decide)

        if stop(1.0, [unit]) or (k == 0 and _late_first(deadline, unit)):
            break
        decided[i] = float(np.max(np.asarray(measure(cands[i][None], decide))))
        n_decided += 1
    if first_value is not None and n > 0 and not np.isfinite(decided[0]):
        # the polished first start did not fit: the start itself, at its known value
        cands = cands.at[0].set(starts[0])
        decided[0], best_v[0] = float(first_value), start_v
        n_decided += 1
        known = True
    return PolishOutcome(z=cands, polished=best_v, decided=decided,
                         evaluations=evaluations + n_decided - int(known), rounds=rounds,
                         n_decided=n_decided)


def _masked(ratios, z, model):
    r, ok = ratios(z, model)
    return jnp.where(ok & jnp.all(jnp.isfinite(r)), r, jnp.inf)


def _measure_impl(zs, model, ratios):
    """(n, ...) per-entry ratios of zs (n, n_dims), inf where unusable."""
    return jax.lax.map(lambda z: _masked(ratios, z, model), zs)


def _steer_impl(zs, corr, lr, lower, upper, model, ratios, polish_steps, tau):
    """Adam on the corrected analytic ratios from each of zs: (n, n_dims)."""
    def one(x0, c):
        def true_cost(z):
            return jnp.max(c * _masked(ratios, z, model))

        def smooth_cost(z):
            r, _ = ratios(z, model)
            return soft_max(c * r, tau)

        init, update = make_refiner(true_cost, smooth_cost, lower, upper, optax.adam(lr))
        s, _ = jax.lax.scan(lambda st_, _: update(st_), init(x0), None, length=polish_steps)
        return s.best_position

    return jax.vmap(one)(zs, corr)


_MEASURE_STATIC = ("ratios",)
_STEER_STATIC = ("ratios", "polish_steps", "tau")
# Stored across processes when the command line switches the store on (jifem.optim.stored):
# the ratio function is a module-level function (named), the models are traced pytrees.
_measure = stored(jax.jit(_measure_impl, static_argnames=_MEASURE_STATIC), _measure_impl,
                  _MEASURE_STATIC)
_steer = stored(jax.jit(_steer_impl, static_argnames=_STEER_STATIC), _steer_impl,
                _STEER_STATIC)


def _corrected_jits(ratios: RatioFn, polish_steps: int, tau: float):
    """(measure, steer) of :func:`polish_and_decide` for one ratio function."""

    def measure(zs, model):
        return _measure(zs, model, ratios=ratios)

    def steer(zs, corr, lr, lower, upper, model):
        return _steer(zs, corr, lr, lower, upper, model, ratios=ratios,
                      polish_steps=polish_steps, tau=tau)

    return measure, steer
