"""Gradient refinement with optax inside a box (docs/reference.md section 5).

Minimisation of a smoothed cost under the bounds, through the sigmoid reparametrisation
x = lower + (upper - lower) sigmoid(u), iterated by ``lax.scan``. The true (unsmoothed) cost is
evaluated at every iterate and the best iterate by the true cost is kept, starting with the
starting point itself: refinement never returns a worse true value than it got.

Non-finite gradients (a degenerate layout) are replaced by zeros, so one bad step cannot poison
the optimiser state.
"""

from __future__ import annotations

import functools
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import optax

from jifem._typing import Array, ArrayLike
from jifem.optim.objective import as_objective

__all__ = ["DEFAULT_LEARNING_RATE", "N_STEPS", "RefineState", "RefineResult", "to_box",
           "from_box", "make_refiner", "refine"]

Cost = Callable[[Array], Array]  # (n_dims,) -> () to minimise

#: Default optimiser: Adam on the unconstrained variable u (sigmoid scale, O(1)).
DEFAULT_LEARNING_RATE = 0.02
N_STEPS = 200


class RefineState(NamedTuple):
    """State of one refinement.

    Attributes:
      u: (n_dims,) unconstrained variable.
      opt_state: optax state.
      best_position: (n_dims,) best iterate by the true cost (in the box).
      best_value: () true cost there (+inf where not finite).
      step: () int32.
    """

    u: Array
    opt_state: optax.OptState
    best_position: Array
    best_value: Array
    step: Array


class RefineResult(NamedTuple):
    """Result of :func:`refine`.

    Attributes:
      position: (n_dims,) best iterate by the true cost.
      value: () its true cost (<= initial_value).
      initial_value: () true cost of the starting point.
      history: (n_steps,) true cost of each iterate.
      smooth_history: (n_steps,) smoothed cost of each iterate.
    """

    position: Array
    value: Array
    initial_value: Array
    history: Array
    smooth_history: Array


def _finite(v: Array) -> Array:
    return jnp.where(jnp.isfinite(v), v, jnp.inf)


def to_box(u: ArrayLike, lower: ArrayLike, upper: ArrayLike) -> Array:
    """x = lower + (upper - lower) sigmoid(u)."""
    return lower + (upper - lower) * jax.nn.sigmoid(u)


def from_box(x: ArrayLike, lower: ArrayLike, upper: ArrayLike, margin: float = 1e-6) -> Array:
    """Inverse of :func:`to_box`, with x pulled ``margin`` (relative) inside the box."""
    t = jnp.clip((jnp.asarray(x) - lower) / (upper - lower), margin, 1.0 - margin)
    return jnp.log(t) - jnp.log1p(-t)


def make_refiner(true_cost: Cost, smooth_cost: Cost, lower: ArrayLike, upper: ArrayLike,
                 optimizer: optax.GradientTransformation | None = None):
    """Pure (init, update) pair of a bounded refinement (optax style).

    Args:
      true_cost: (n_dims,) -> () the cost that is reported and kept (minimise).
      smooth_cost: (n_dims,) -> () the cost that is differentiated (minimise).
      lower, upper: (n_dims,) box.
      optimizer: optax transformation on u; default ``optax.adam(0.02)``.

    Returns:
      ``init(x0) -> RefineState`` and ``update(state) -> (state, (true, smooth))`` where
      (true, smooth) are the costs of the new iterate.
    """
    lower = jnp.asarray(lower)
    upper = jnp.asarray(upper)
    opt = optax.adam(DEFAULT_LEARNING_RATE) if optimizer is None else optimizer

    def loss(u):
        return smooth_cost(to_box(u, lower, upper))

    def init(x0):
        x0 = jnp.clip(jnp.asarray(x0, lower.dtype), lower, upper)
        u = from_box(x0, lower, upper)
        return RefineState(u=u, opt_state=opt.init(u), best_position=x0,
                           best_value=_finite(true_cost(x0)), step=jnp.zeros((), jnp.int32))

    def update(state):
        s, g = jax.value_and_grad(loss)(state.u)
        g = jnp.where(jnp.isfinite(g), g, 0.0)
        upd, opt_state = opt.update(g, state.opt_state, state.u)
        u = optax.apply_updates(state.u, upd)
        x = to_box(u, lower, upper)
        t = _finite(true_cost(x))
        better = t < state.best_value
        new = RefineState(u=u, opt_state=opt_state,
                          best_position=jnp.where(better, x, state.best_position),
                          best_value=jnp.where(better, t, state.best_value),
                          step=state.step + 1)
        return new, (t, s)

    return init, update


@functools.partial(jax.jit, static_argnames=("n_steps", "optimizer"))
def _refine_jit(true_cost, smooth_cost, x0, lower, upper, optimizer, n_steps):
    init, update = make_refiner(true_cost, smooth_cost, lower, upper, optimizer)
    state = init(x0)
    v0 = state.best_value
    state, (hist, shist) = jax.lax.scan(lambda st, _: update(st), state, None, length=n_steps)
    return RefineResult(position=state.best_position, value=state.best_value, initial_value=v0,
                        history=hist, smooth_history=shist)


def refine(true_cost: Cost, smooth_cost: Cost, x0: ArrayLike, lower: ArrayLike, upper: ArrayLike,
           optimizer: optax.GradientTransformation | None = None, *,
           n_steps: int = N_STEPS) -> RefineResult:
    """Refine one starting point by gradient steps on the smoothed cost, inside the box.

    Args:
      true_cost: (n_dims,) -> () reported cost (minimise); a traced pytree argument of the jit
        (:func:`jifem.optim.objective.as_objective`: a :class:`jax.tree_util.Partial` keeps one
        compilation for every value of its data, a new closure recompiles).
      smooth_cost: (n_dims,) -> () differentiated cost (minimise); the same.
      x0: (n_dims,) start (clipped to the box).
      lower, upper: (n_dims,) box.
      optimizer: optax transformation (static); default adam(0.02).
      n_steps: optimiser steps (static).

    Returns:
      :class:`RefineResult`; ``value <= initial_value`` always. Vmap over x0 for several starts.
    """
    return _refine_jit(as_objective(true_cost), as_objective(smooth_cost), x0, lower, upper,
                       optimizer, n_steps)
