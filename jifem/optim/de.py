"""Differential evolution as a pure step on a pytree state (DE/best/1/bin, scipy's default).

Minimisation in a box. One generation of a population of P members is

    mutant_i = best + F (x_r1 - x_r2)        (r1 != r2 != i, drawn per member)
    trial_i  = mutant_i where U(0,1) < CR or at one forced dimension, x_i elsewhere
    x_i <- trial_i  if f(trial_i) <= f(x_i)

with F drawn once per generation in ``dither`` (scipy's "dithering"), trials clipped to the box
and non-finite values counted as +inf. The whole population is evaluated in one vmapped call
per generation. Generation ``i`` uses the key ``fold_in(key, i)``, so chunks of a run equal the
run; once the best value is <= ``threshold`` the state is frozen (``step`` stops counting).

References: Storn and Price (1997); ``scipy.optimize.differential_evolution``.
"""

from __future__ import annotations

import functools
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike

Objective = Callable[[Array], Array]  # (n_dims,) -> () to minimise


class DEParams(NamedTuple):
    """Hyperparameters (a pytree).

    Attributes:
      dither_low, dither_high: the mutation factor F ~ U(low, high), drawn per generation.
      crossover: CR, probability that a dimension comes from the mutant.
      threshold: freeze once the best value is <= threshold; -inf: never.
    """

    dither_low: ArrayLike = 0.5
    dither_high: ArrayLike = 1.0
    crossover: ArrayLike = 0.7
    threshold: ArrayLike = -np.inf


class DEState(NamedTuple):
    """State of one population.

    Attributes:
      population: (P, n_dims) members.
      values: (P,) objective values (+inf where not finite).
      best_position: (n_dims,) best member.
      best_value: () its value.
      step: () int32, generations performed.
    """

    population: Array
    values: Array
    best_position: Array
    best_value: Array
    step: Array


def _evaluate(objective: Objective, x: Array) -> Array:
    v = jax.vmap(objective)(x)
    return jnp.where(jnp.isfinite(v), v, jnp.inf)


def de_init(key: Array, objective: Objective, n_members: int, lower: ArrayLike,
            upper: ArrayLike) -> DEState:
    """Population uniform in the box (P evaluations).

    Args:
      key: PRNG key.
      objective: (n_dims,) -> () to minimise.
      n_members: population size P (>= 4).
      lower, upper: (n_dims,) box.
    """
    lower, upper = jnp.asarray(lower), jnp.asarray(upper)
    n = lower.shape[0]
    u = jax.random.uniform(key, (n_members * n,), lower.dtype).reshape(n_members, n)
    pop = lower + (upper - lower) * u
    val = _evaluate(objective, pop)
    g = jnp.argmin(val)
    return DEState(population=pop, values=val, best_position=pop[g], best_value=val[g],
                   step=jnp.zeros((), jnp.int32))


def de_step(key: Array, state: DEState, objective: Objective, params: DEParams,
            lower: ArrayLike, upper: ArrayLike) -> DEState:
    """One generation (module docstring); the best value never rises; frozen at the threshold."""
    lower, upper = jnp.asarray(lower), jnp.asarray(upper)
    P, n = state.population.shape
    k_f, k_r, k_c, k_j = jax.random.split(key, 4)
    F = jax.random.uniform(k_f, (), state.population.dtype, params.dither_low, params.dither_high)
    # r1 != r2 != i: offsets 1..P-1 from i, the second shifted past the first
    o = jax.random.randint(k_r, (2 * P,), 1, P - 1).reshape(2, P)
    i = jnp.arange(P)
    r1 = (i + o[0]) % P
    o2 = jnp.where(o[1] >= o[0], o[1] + 1, o[1])
    r2 = (i + o2) % P
    mutant = state.best_position[None] + F * (state.population[r1] - state.population[r2])
    cross = jax.random.uniform(k_c, (P * n,), state.population.dtype).reshape(P, n) < params.crossover
    forced = jax.random.randint(k_j, (P,), 0, n)
    cross = cross | (jnp.arange(n)[None] == forced[:, None])
    trial = jnp.clip(jnp.where(cross, mutant, state.population), lower, upper)
    tv = _evaluate(objective, trial)
    better = tv <= state.values
    pop = jnp.where(better[:, None], trial, state.population)
    val = jnp.where(better, tv, state.values)
    g = jnp.argmin(val)
    improved = val[g] < state.best_value
    new = DEState(population=pop, values=val,
                  best_position=jnp.where(improved, pop[g], state.best_position),
                  best_value=jnp.where(improved, val[g], state.best_value), step=state.step + 1)
    done = state.best_value <= params.threshold
    return jax.tree_util.tree_map(lambda old, nw: jnp.where(done, old, nw), state, new)


@functools.partial(jax.jit, static_argnames=("objective", "n_generations"))
def de_scan(key: Array, state: DEState, objective: Objective, params: DEParams,
            lower: ArrayLike, upper: ArrayLike, n_generations: int,
            start: int = 0) -> tuple[DEState, Array]:
    """Generations ``start .. start + n_generations - 1`` under one jit (``lax.scan``).

    Returns:
      (final state, (n_generations,) best value after each generation).
    """
    def body(st, i):
        st = de_step(jax.random.fold_in(key, i), st, objective, params, lower, upper)
        return st, st.best_value

    return jax.lax.scan(body, state, start + jnp.arange(n_generations))
