"""Exact local polish of placement candidates: batched Nelder-Mead with successive halving.

The starts (the swarms' bests, one per swarm, so they are distinct) are polished together by
:mod:`jifem.optim.neldermead` on the true criterion at each start's tilt choice. The budget goes
where it pays by successive halving: all B starts run ``steps`` steps, the best B / factor of
them (by their current best value) ``factor_steps`` times as many more, and so on down to one
start, each round continuing the surviving simplices rather than restarting them. The polish
never returns a worse value than the best start's, and it stops (every round) as soon as a
start reaches the threshold.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array
from jifem.optim import maxmin as mm
from jifem.optim import neldermead as nm
from jifem.placement import layout as lay

#: Default rounds: 8 times fewer starts, 4 times the steps, each round (few rounds: each batch
#: size is one more compilation).
HALVING_FACTOR = 8
STEP_GROWTH = 4
#: Rounds of the epigraph polish (a third round of 1/64 of the starts paid nothing measured).
EPIGRAPH_ROUNDS = 2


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


def make_fixed_cost(value_fn: lay.ValueFn, space: lay.LayoutSpace, sense: str):
    """(z, choice) -> () cost of the criterion at one tilt choice; +inf where infeasible."""
    lay._as_cost(jnp.zeros(()), sense)

    def cost(z, choice):
        c = lay._as_cost(value_fn(lay.decode(z, space, choice)), sense)
        return jnp.where(lay.feasible(z, space), c, jnp.inf)

    return cost


def _take(state: nm.NMState, idx: Array) -> nm.NMState:
    return nm.NMState(simplex=state.simplex[idx], values=state.values[idx],
                      evaluations=state.evaluations[idx], restarts=state.restarts[idx],
                      step=state.step)


def polish(cost, starts: Array, choices: Array, lower: Array, upper: Array,
           rounds: list[tuple[int, int]], params: nm.NMParams = nm.NMParams()) -> PolishResult:
    """Polish ``starts`` (B, 2 m) at fixed ``choices`` (B,) by successive-halving Nelder-Mead.

    Args:
      cost: (z, choice) -> () to minimise (:func:`make_fixed_cost`; static: the same function
        object reuses the compilation).
      starts: (B, 2 m) layouts. choices: (B,) int tilt choices.
      lower, upper: (2 m,) box.
      rounds: [(starts kept, steps), ...] (:func:`halving_rounds`); the first count is capped at B.
      params: :class:`~jifem.optim.neldermead.NMParams` (threshold in the cost's sense).

    Returns:
      :class:`PolishResult`.
    """
    state = nm.nm_init_jit(cost, starts, choices, lower, upper, params)
    start_cost = jnp.min(state.values[:, 0])
    spent = 0
    round_costs = []
    choices = jnp.asarray(choices)
    for n_keep, steps in rounds:
        n_keep = min(n_keep, state.values.shape[0])
        order = jnp.argsort(state.values[:, 0])[:n_keep]
        # simplices dropped here are paid for already
        spent += int(jnp.sum(state.evaluations)) - int(jnp.sum(state.evaluations[order]))
        state, choices = _take(state, order), choices[order]
        state = nm.nm_continue(state, cost, choices, lower, upper, params, n_steps=steps)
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


def make_fixed_pieces(pieces_fn, space: lay.LayoutSpace):
    """(z, choice) -> (k,) pieces of a max-min criterion at one tilt choice (registry
    ``pieces``); -inf everywhere where infeasible (the minimum is then the worst)."""

    def pieces(z, choice):
        p = pieces_fn(lay.decode(z, space, choice))
        return jnp.where(lay.feasible(z, space), p, -jnp.inf)

    return pieces


def periodic_mask(space: lay.LayoutSpace) -> np.ndarray:
    """(2 m,) bool: the angles wrap when their box is a whole turn (the paper's [-pi, pi])."""
    m = space.n_sensors
    turn = abs(float(space.theta_bounds[1] - space.theta_bounds[0]) - 2 * np.pi) < 1e-9
    return np.arange(2 * m) >= m if turn else np.zeros(2 * m, bool)


def epigraph_polish(pieces, starts: Array, choices: Array, lower: Array, upper: Array,
                    periodic, rounds: list[tuple[int, int]], sense: str,
                    params: mm.MaxMinParams = mm.MaxMinParams()) -> tuple[Array, Array, Array, int]:
    """Polish ``starts`` (B, 2 m) at fixed ``choices`` by proximal epigraph steps
    (:mod:`jifem.optim.maxmin`) on the pieces of a max-min criterion (maximised), by
    successive halving: ``rounds`` [(starts kept, steps), ...] as in :func:`polish`.

    Returns:
      (z (k, 2 m), choices (k,), cost (k,) in the minimisation sense, evaluations): the last
      round's points, best first; every cost <= its start's.
    """
    if sense != "max":
        raise ValueError("the epigraph polish maximises a minimum: sense must be 'max'")
    state = mm.maxmin_init_jit(pieces, starts, choices, lower, upper, params)
    periodic = jnp.asarray(periodic)
    spent = 0
    for n_keep, steps in rounds:
        order = jnp.argsort(-state.value)[:min(n_keep, state.value.shape[0])]
        spent += int(jnp.sum(state.evaluations)) - int(jnp.sum(state.evaluations[order]))
        state = jax.tree_util.tree_map(lambda a: a[order] if a.ndim else a, state)
        choices = choices[order]
        state = mm.maxmin_continue(state, pieces, choices, lower, upper, params,
                                   periodic=periodic, n_steps=steps)
        if float(jnp.max(state.value)) >= float(params.threshold):
            break
    spent += int(jnp.sum(state.evaluations))
    order = jnp.argsort(-state.value)
    z = mm.maxmin_position(state, lower, upper)[order]
    return z, choices[order], -state.value[order], spent
