"""The tilt slot as a search variable: one criterion evaluation per particle instead of m.

:func:`jifem.placement.layout.make_objective` evaluates every choice of the tilted rows at every
point (exact, m times the cost for one 45-degree grating among m). Here the choice is one more
coordinate of the search vector, y = (x_1..x_m, theta_1..theta_m, s) with s in [0, n_choices):
the point is evaluated at choice floor(s) only, so a swarm spends its evaluations on positions
and lets the slot move like any other coordinate (a particle changes slot when s crosses an
integer). The polish that follows fixes each start's slot at its best over all choices.
"""

from __future__ import annotations

from typing import Callable

import jax.numpy as jnp

from jifem._typing import Array, ArrayLike
from jifem.placement import layout as lay


def slot_bounds(space: lay.LayoutSpace) -> tuple[Array, Array]:
    """Box of y = (z, s): the layout box (mm, rad) and s in [0, n_choices); each (2 m + 1,)."""
    lower, upper = lay.bounds(space)
    n = lay.tilt_choices(space).shape[0]
    return (jnp.append(lower, jnp.zeros((), lower.dtype)),
            jnp.append(upper, jnp.asarray(float(n), upper.dtype)))


def slot_of(y: ArrayLike, space: lay.LayoutSpace) -> Array:
    """Tilt choice index floor(s) of y (..., 2 m + 1), clipped to [0, n_choices - 1]; int32."""
    n = lay.tilt_choices(space).shape[0]
    s = jnp.asarray(y)[..., -1]
    return jnp.clip(jnp.floor(s).astype(jnp.int32), 0, n - 1)


def make_slot_objective(value_fn: lay.ValueFn, space: lay.LayoutSpace,
                        sense: str) -> Callable[[Array], Array]:
    """PSO objective (minimise) over y = (z, s): the criterion at choice floor(s) only.

    Args:
      value_fn: Sites -> () criterion value.
      space: the :class:`~jifem.placement.layout.LayoutSpace`.
      sense: "max" (negated here) or "min".

    Returns:
      f(y) with y (2 m + 1,) -> () cost; +inf where infeasible or non-finite.
    """
    lay._as_cost(jnp.zeros(()), sense)  # validate sense
    m2 = space.n_dims

    def objective(y):
        z = y[:m2]
        cost = lay._as_cost(value_fn(lay.decode(z, space, slot_of(y, space))), sense)
        return jnp.where(lay.feasible(z, space), cost, jnp.inf)

    return objective
