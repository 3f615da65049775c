"""Nelder-Mead as a pure step on a pytree state, for a batch of independent simplices in a box.

A derivative-free local polish: the placement gap is a minimum over eigenvalue pairs, so its
gradient jumps wherever the closest pair changes, and a smoothed gradient (``refine``) stops short
of the kinks where the optimum sits. Nelder-Mead needs no gradient and climbs along such ridges.

One step of each of the B simplices (each has n + 1 vertices sorted by value, best first) is the
textbook move with the adaptive coefficients of Gao and Han (2012) for n dimensions:

    reflect   x_r = c + alpha (c - x_n)                           (c: centroid of the best n)
    expand    x_e = c + gamma (x_r - c)         if f_r < f_0
    outside   x_o = c + rho (x_r - c)           if f_{n-1} <= f_r < f_n
    inside    x_i = c - rho (c - x_n)           if f_r >= f_n
    shrink    x_j = x_0 + sigma (x_j - x_0)     if the contraction failed

with alpha = 1, gamma = 1 + 2/n, rho = 0.75 - 1/(2n), sigma = 1 - 1/n. Candidates are clipped to
the box. A step costs two objective evaluations per simplex (the reflection, then the one
candidate the reflection calls for); shrinks cost n more and run (batched, under ``lax.cond``)
only in steps where some simplex needs one. A simplex whose size (largest |x_j - x_0| as a
fraction of the box width) falls below ``restart_size`` is rebuilt around its best vertex with the
initial size (a restart: n more evaluations, also under ``lax.cond``), which lets a polish leave a
collapsed simplex and keep climbing. The best vertex is kept in every move (only worse vertices
are replaced, a restart keeps x_0), so the best value never gets worse.

:func:`nm_run` iterates under ``lax.while_loop`` and stops every simplex as soon as one reaches
``threshold`` (or after ``n_steps``). Non-finite values count as +inf (the worst).

No ask/tell pair here (unlike :mod:`jifem.optim.pso`): within one step the second candidate
depends on the reflection's value, and a shrink or a restart (n more points, only for the
simplices that need one, under ``lax.cond``) on both, so a step would be three asks of
different sizes with a phase carried in the state. The objective is passed to the step instead,
the way :mod:`jifem.optim.objective` describes (first after the state, a traced pytree argument
of the jitted loops: a :class:`jax.tree_util.Partial` keeps one compilation for every value of
its data).
"""

from __future__ import annotations

import functools
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.optim.objective import as_objective

__all__ = ["N_STEPS", "INITIAL_SIZE", "RESTART_SIZE", "NMParams", "NMState", "nm_init", "nm_step",
           "nm_init_jit", "nm_best", "nm_continue", "nm_run"]

#: (x (n,), aux) -> () to minimise; ``aux`` is a per-simplex pytree (e.g. a tilt slot index).
Objective = Callable[[Array, Any], Array]

N_STEPS = 2000
INITIAL_SIZE = 0.05
RESTART_SIZE = 1e-4


class NMParams(NamedTuple):
    """Settings of a batched Nelder-Mead (a pytree of scalars).

    Attributes:
      initial_size: edge of the initial simplex (and of a restart) as a fraction of the box width.
      restart_size: rebuild a simplex around its best vertex once its size (largest
        |x_j - x_0| / width over vertices and dimensions) is below this; 0: never.
      threshold: stop every simplex once the best value of any is <= threshold; -inf: never.
    """

    initial_size: ArrayLike = INITIAL_SIZE
    restart_size: ArrayLike = RESTART_SIZE
    threshold: ArrayLike = -np.inf


class NMState(NamedTuple):
    """State of B simplices in n dimensions.

    Attributes:
      simplex: (B, n + 1, n) vertices, sorted by value (best first).
      values: (B, n + 1) objective at the vertices (+inf where not finite).
      evaluations: (B,) int32, objective evaluations spent by each simplex.
      restarts: (B,) int32, restarts performed.
      step: () int32, steps performed.
    """

    simplex: Array
    values: Array
    evaluations: Array
    restarts: Array
    step: Array


def _served(n_simplices: int) -> int:
    """Shrinks (and restarts) computed per step: one per 16 simplices, at least one."""
    return max(1, -(-n_simplices // 16))


def _coefficients(n: int) -> tuple[float, float, float, float]:
    return 1.0, 1.0 + 2.0 / n, 0.75 - 0.5 / n, 1.0 - 1.0 / n


def _eval(objective: Objective, x: Array, aux) -> Array:
    v = jax.vmap(objective)(x, aux)
    return jnp.where(jnp.isfinite(v), v, jnp.inf)


def _eval_vertices(objective: Objective, simplex: Array, aux) -> Array:
    """(B, k, n) points -> (B, k) values, one batched call."""
    B, k, n = simplex.shape
    aux_k = jax.tree_util.tree_map(lambda a: jnp.repeat(a, k, axis=0), aux)
    return _eval(objective, simplex.reshape(B * k, n), aux_k).reshape(B, k)


def _sort(simplex: Array, values: Array) -> tuple[Array, Array]:
    order = jnp.argsort(values, axis=1, stable=True)
    return (jnp.take_along_axis(simplex, order[:, :, None], axis=1),
            jnp.take_along_axis(values, order, axis=1))


def _around(x0: Array, size: Array, lower: Array, upper: Array) -> Array:
    """(B, n) points -> (B, n + 1, n) simplices x0, x0 +- size * width * e_j (inside the box)."""
    n = x0.shape[-1]
    width = upper - lower
    step = size * width
    up = x0 + step
    # step towards the box's interior where x0 + step would leave it
    d = jnp.where(up > upper, -step, step)
    others = x0[:, None, :] + jnp.eye(n, dtype=x0.dtype)[None] * d[:, None, :]
    return jnp.clip(jnp.concatenate([x0[:, None, :], others], axis=1), lower, upper)


def nm_init(objective: Objective, x0: ArrayLike, aux, lower: ArrayLike, upper: ArrayLike,
            params: NMParams = NMParams()) -> NMState:
    """Simplices around the starts: x0 and x0 + initial_size * width * e_j (n + 1 evaluations each).

    Args:
      objective: (x (n,), aux) -> () to minimise; jax-traceable.
      x0: (B, n) starts (clipped to the box).
      aux: pytree with a leading (B,) axis, passed to the objective with each simplex's points.
      lower, upper: (n,) box.
      params: :class:`NMParams`.

    Returns:
      :class:`NMState`, sorted, step 0.
    """
    lower, upper = jnp.asarray(lower), jnp.asarray(upper)
    x0 = jnp.clip(jnp.asarray(x0, lower.dtype), lower, upper)
    simplex = _around(x0, jnp.asarray(params.initial_size, lower.dtype), lower, upper)
    values = _eval_vertices(objective, simplex, aux)
    simplex, values = _sort(simplex, values)
    B, k, _ = simplex.shape
    return NMState(simplex=simplex, values=values, evaluations=jnp.full((B,), k, jnp.int32),
                   restarts=jnp.zeros((B,), jnp.int32), step=jnp.zeros((), jnp.int32))


def nm_step(state: NMState, objective: Objective, aux, params: NMParams, lower: ArrayLike,
            upper: ArrayLike) -> NMState:
    """One Nelder-Mead step of every simplex (module docstring); the best value never rises.

    Args:
      state: :class:`NMState` (sorted).
      objective, aux, params, lower, upper: as in :func:`nm_init`.

    Returns:
      The next :class:`NMState` (sorted).
    """
    lower, upper = jnp.asarray(lower), jnp.asarray(upper)
    S, f = state.simplex, state.values
    B, k, n = S.shape
    alpha, gamma, rho, sigma = _coefficients(n)
    best, worst = S[:, 0], S[:, -1]
    f0, fs, fw = f[:, 0], f[:, -2], f[:, -1]
    c = jnp.mean(S[:, :-1], axis=1)
    xr = jnp.clip(c + alpha * (c - worst), lower, upper)
    fr = _eval(objective, xr, aux)
    expand = fr < f0
    outside = (fr >= fs) & (fr < fw)
    inside = fr >= fw
    coef = jnp.where(expand, gamma, jnp.where(outside, rho, -rho))[:, None]
    x2 = jnp.clip(c + coef * (xr - c), lower, upper)
    f2 = _eval(objective, x2, aux)
    # accept: expansion if it beats the reflection; reflection if it beats the second worst;
    # a contraction if it beats the reflection (outside) or the worst (inside); else shrink.
    take2 = (expand & (f2 < fr)) | (outside & (f2 <= fr)) | (inside & (f2 < fw))
    taker = ~take2 & (fr < fs)
    shrink = ~take2 & ~taker
    new_x = jnp.where(take2[:, None], x2, xr)
    new_f = jnp.where(take2, f2, fr)
    keep = ~shrink
    S = S.at[:, -1].set(jnp.where(keep[:, None], new_x, worst))
    f = f.at[:, -1].set(jnp.where(keep, new_f, fw))
    S, f = _sort(S, f)
    evaluations = state.evaluations + 2

    # A shrink or a restart rebuilds n vertices around x_0. Both are rare per simplex but, over
    # a batch, some simplex needs one in many steps: at most ``_served(B)`` are served per step
    # (gathered, round robin, one evaluation site, only in steps where one is needed); the
    # others keep their simplex and redo the step next time.
    q = _served(B)
    width = upper - lower
    size = jnp.max(jnp.abs(S[:, 1:] - S[:, :1]) / width, axis=(1, 2))
    restart = ~shrink & (size < params.restart_size)
    rebuild = shrink | restart
    init = jnp.asarray(params.initial_size, S.dtype)

    def run(carry):
        S, f, ev, rs = carry
        turn = (jnp.arange(B) - state.step * q) % B
        idx = jnp.argsort(jnp.where(rebuild, turn, B + turn))[:q]
        do, sh = rebuild[idx], shrink[idx]
        Sq = S[idx]
        Sn = jnp.where(sh[:, None, None], Sq[:, :1] + sigma * (Sq - Sq[:, :1]),
                       _around(Sq[:, 0], init, lower, upper))
        fn = _eval_vertices(objective, Sn[:, 1:], jax.tree_util.tree_map(lambda a: a[idx], aux))
        Sn = jnp.where(do[:, None, None], Sn.at[:, 0].set(Sq[:, 0]), Sq)
        fq = jnp.where(do[:, None], jnp.concatenate([f[idx, :1], fn], axis=1), f[idx])
        Sn, fq = _sort(Sn, fq)
        return (S.at[idx].set(Sn), f.at[idx].set(fq), ev.at[idx].add(n),
                rs.at[idx].add((do & ~sh).astype(jnp.int32)))

    S, f, evaluations, restarted = jax.lax.cond(
        jnp.any(rebuild), run, lambda c: c, (S, f, evaluations, jnp.zeros((B,), jnp.int32)))
    return NMState(simplex=S, values=f, evaluations=evaluations,
                   restarts=state.restarts + restarted, step=state.step + 1)


@jax.jit
def _init_jit(objective, x0, aux, lower, upper, params):
    return nm_init(objective, x0, aux, lower, upper, params)


def nm_init_jit(objective: Objective, x0: ArrayLike, aux, lower: ArrayLike, upper: ArrayLike,
                params: NMParams = NMParams()) -> NMState:
    """:func:`nm_init` under one module-level jit (the objective a traced pytree argument:
    :func:`jifem.optim.objective.as_objective`)."""
    return _init_jit(as_objective(objective), x0, aux, lower, upper, params)


def nm_best(state: NMState) -> tuple[Array, Array]:
    """Best vertex of every simplex and its value: ((B, n), (B,))."""
    return state.simplex[:, 0], state.values[:, 0]


def _loop(state, objective, aux, params, lower, upper, stop_at):
    def cond(st):
        return (st.step < stop_at) & (jnp.min(st.values[:, 0]) > params.threshold)

    return jax.lax.while_loop(cond, lambda st: nm_step(st, objective, aux, params, lower, upper),
                              state)


@functools.partial(jax.jit, static_argnames=("n_steps",))
def _continue_jit(state, objective, aux, params, lower, upper, n_steps):
    return _loop(state, objective, aux, params, lower, upper, state.step + n_steps)


def nm_continue(state: NMState, objective: Objective, aux, params: NMParams, lower: ArrayLike,
                upper: ArrayLike, *, n_steps: int = N_STEPS) -> NMState:
    """Up to ``n_steps`` more steps under ``lax.while_loop`` (one jit per batch shape and
    ``n_steps``); stops as soon as any simplex's best is <= ``params.threshold`` (then no
    simplex moves again).

    Args:
      state: :class:`NMState` (sorted).
      objective: (x (n,), aux) -> () to minimise (a traced pytree argument:
        :func:`jifem.optim.objective.as_objective`).
      aux: per-simplex pytree with a leading (B,) axis.
      params: :class:`NMParams`.
      lower, upper: (n,) box.
      n_steps: most steps (static).

    Returns:
      The next :class:`NMState`.
    """
    return _continue_jit(state, as_objective(objective), aux, params, lower, upper, n_steps)


@functools.partial(jax.jit, static_argnames=("n_steps",))
def _run_jit(objective, x0, aux, lower, upper, params, n_steps):
    state = nm_init(objective, x0, aux, lower, upper, params)
    return _loop(state, objective, aux, params, lower, upper, n_steps)


def nm_run(objective: Objective, x0: ArrayLike, aux, lower: ArrayLike, upper: ArrayLike,
           params: NMParams = NMParams(), *, n_steps: int = N_STEPS) -> NMState:
    """Polish B starts at once: :func:`nm_init`, then up to ``n_steps`` steps (one jit).

    Args:
      objective: (x (n,), aux) -> () to minimise (a traced pytree argument: pass the same
        function object, or a :class:`jax.tree_util.Partial` of one function, to reuse the
        compilation).
      x0: (B, n) starts. aux: per-start pytree with a leading (B,) axis.
      lower, upper: (n,) box.
      params: :class:`NMParams` (threshold: stop all once any reaches it).
      n_steps: most steps (static).

    Returns:
      The final :class:`NMState`; ``nm_best(state)[1][b]`` <= the value of ``x0[b]`` (clipped).

    Examples:
      >>> import jax.numpy as jnp
      >>> f = lambda x, a: jnp.sum((x - a) ** 2)
      >>> st = nm_run(f, jnp.zeros((2, 3)), jnp.array([0.3, -0.2]), -jnp.ones(3), jnp.ones(3),
      ...             n_steps=300)
      >>> bool(jnp.all(nm_best(st)[1] < 1e-6))
      True

    References:
      Nelder and Mead (1965); Gao and Han (2012), adaptive coefficients.
    """
    return _run_jit(as_objective(objective), x0, aux, lower, upper, params, n_steps)
