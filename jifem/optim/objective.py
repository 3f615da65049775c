"""How the optimisers of :mod:`jifem.optim` take an objective, and their argument order.

Every optimiser takes the function it minimises (or, for :mod:`jifem.optim.maxmin`, whose
pieces' minimum it maximises) in one way: positionally, as the first argument after the PRNG key
and the state (or first, for a function that has neither). Its jitted loops take the objective
as a traced pytree argument, never as a static one, through :func:`as_objective`:

- a :class:`jax.tree_util.Partial` of a module-level function and its data (a layout space, a
  problem, a robust model) is a pytree whose leaves are that data: one compilation serves every
  value of the data of the same shapes, so a second search in a process compiles nothing;
- any other callable is wrapped in a ``Partial`` without arguments, and hashed like a static
  argument: the same function object reuses the compilation, a new closure recompiles.

The argument order, one for every optimiser (a name in brackets: where the optimiser takes it):

- ``*_init(key, [objective], [x0, aux], lower, upper, [n_particles], params)``: a new state
  (the problem first, the hyperparameters last with their defaults, as evosax's
  ``init(key, params)``);
- ``pso_ask(key, state, params, lower, upper)`` and ``pso_tell(state, x, values, params)``;
- ``*_step(key, state, objective, [aux], params, lower, upper)`` and the loops ``pso_scan``,
  ``nm_continue``, ``maxmin_continue`` with the same leading arguments and their sizes as
  keywords (``n_iterations=``, ``n_steps=``): the state first, then what is evaluated, then the
  settings and the box (evosax's ``ask(key, state, params)``);
- ``*_run(key, objective, [x0, aux], lower, upper, params, *, sizes)``: init and loop in one jit.

The deterministic optimisers (Nelder-Mead, the epigraph steps, the optax refinement) take no
key. ``aux`` is a per-point pytree with a leading (B,) axis, passed with each point; data shared
by all points belongs in the objective's ``Partial``.
"""

from __future__ import annotations

from typing import Callable

from jax.tree_util import Partial

__all__ = ["as_objective"]


def as_objective(objective: Callable) -> Partial:
    """The objective as a pytree argument of a jit.

    Args:
      objective: a callable; a :class:`jax.tree_util.Partial` (its arguments are traced) is
        returned as it is, any other callable wrapped in one (hashed like a static argument).

    Returns:
      A :class:`jax.tree_util.Partial` calling ``objective``.

    Examples:
      >>> import jax, jax.numpy as jnp
      >>> def shifted(centre, z):
      ...     return jnp.sum((z - centre) ** 2)
      >>> f = as_objective(Partial(shifted, jnp.ones(2)))
      >>> float(f(jnp.zeros(2)))
      2.0
    """
    return objective if isinstance(objective, Partial) else Partial(objective)
