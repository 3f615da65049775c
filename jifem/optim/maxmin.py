"""Proximal epigraph steps for max-min objectives, as a pure step on a batch of points in a box.

For f(x) = min_p d_p(x) (the placement gap: the smallest of the pairwise eigenvalue distances)
the optimum sits where several d_p are equal, on a ridge that Nelder-Mead and a smoothed
gradient climb slowly. Each step here solves the linearised epigraph problem with a proximal
term (a bundle step on the current linearisations of every piece):

    max_{dx, t}  t - |dx|^2 / (2 rho)   subject to  d_p(x) + g_p . dx >= t  for every p,

whose dual is a small quadratic programme on the simplex,

    min_{lam >= 0, sum lam = 1}  lam . d + (rho / 2) |G^T lam|^2,     dx = rho G^T lam,

solved by a small interior-point method (a fixed number of Newton iterations: no branch). The step
is taken (clipped to the box) when it raises the true f; then rho grows by ``grow``, else it
shrinks by ``shrink`` (a trust region). The best point never gets worse. Coordinates are
scaled to the box width, so rho is in units of the box.

One step costs one forward-mode Jacobian of the pieces (``jax.jacfwd``: one primal evaluation
and n tangents) and one trial evaluation.

No ask/tell pair here (unlike :mod:`jifem.optim.pso`): a step differentiates the pieces at every
point, so a caller who evaluates them would have to return their Jacobians too, and the trial
point depends on them. The pieces are passed to the step instead, the way
:mod:`jifem.optim.objective` describes (first after the state, a traced pytree argument of the
jitted loops: a :class:`jax.tree_util.Partial` keeps one compilation for every value of its
data).
"""

from __future__ import annotations

import functools
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.optim.objective import as_objective
from jifem.optim.stored import stored
from jifem.small_linalg import cho_solve, cholesky

__all__ = ["QP_ITERATIONS", "PIVOT_FLOOR", "N_ACTIVE", "INITIAL_STEP", "MaxMinParams",
           "MaxMinState", "NEWTON", "dual_weights", "maxmin_init", "maxmin_step",
           "maxmin_position", "maxmin_init_jit", "maxmin_continue"]

#: (x (n,), aux) -> (k,) pieces d_p; f = min_p d_p is maximised.
Pieces = Callable[[Array, Any], Array]

#: Interior-point iterations of the dual QP per step (on the 8-grating gap's QPs at random
#: layouts 16 leave some values 10x off the optimum, 24 within 2e-4, 30 within 2e-10).
QP_ITERATIONS = 30
#: Smallest Cholesky pivot of a Newton system, relative to its largest diagonal entry.
PIVOT_FLOOR = 1e-14
#: Pieces in the QP of a step: the smallest ones (a step that moves the others past them is
#: rejected by the trust region).
N_ACTIVE = 12
#: First proximal step, as a fraction of the box width along the steepest piece. On the gap's
#: swarm bests (seeds 0-4, both forms) 3e-2 climbed faster than 1e-3 (which spent its first
#: tens of steps growing the trust region) and ended as high or higher after 500 steps.
INITIAL_STEP = 3e-2


class MaxMinParams(NamedTuple):
    """Settings (a pytree of scalars).

    Attributes:
      initial_step: first step length along the steepest piece, fraction of the box width.
      grow, shrink: trust-region factors on rho after a success / a failure.
      min_rho: rho is never shrunk below this times its first value (the step keeps probing).
      threshold: stop once any point's f >= threshold; +inf: never.
    """

    initial_step: ArrayLike = INITIAL_STEP
    grow: ArrayLike = 1.5
    shrink: ArrayLike = 0.5
    min_rho: ArrayLike = 1e-4
    threshold: ArrayLike = np.inf


class MaxMinState(NamedTuple):
    """State of B points.

    Attributes:
      u: (B, n) points scaled to the box, in [0, 1].
      value: (B,) f at u (-inf where not finite).
      rho: (B,) proximal parameter (box units).
      rho0: (B,) its first value.
      evaluations: (B,) int32 evaluations of the pieces (a Jacobian counts as one).
      step: () int32.
    """

    u: Array
    value: Array
    rho: Array
    rho0: Array
    evaluations: Array
    step: Array


def _min(d: Array) -> Array:
    v = jnp.min(d, axis=-1)
    return jnp.where(jnp.isfinite(v), v, -jnp.inf)


def _project_simplex(v: Array) -> Array:
    """Euclidean projection of each row of v (..., k) onto the probability simplex."""
    k = v.shape[-1]
    s = -jnp.sort(-v, axis=-1)
    css = jnp.cumsum(s, axis=-1) - 1.0
    idx = jnp.arange(1, k + 1, dtype=v.dtype)
    cond = s - css / idx > 0
    r = jnp.sum(cond, axis=-1, keepdims=True)
    theta = jnp.take_along_axis(css, r - 1, axis=-1) / r.astype(v.dtype)
    return jnp.maximum(v - theta, 0.0)


def _cholesky_solve(M: Array, R: Array) -> Array:
    """Solve M X = R for a small symmetric positive definite M (k, k), R (k, r).

    :mod:`jifem.small_linalg`'s plain-jnp Cholesky, unrolled over the static k: under ``vmap``
    every operation is one vector operation across the batch, where a LAPACK solve is one call
    per matrix (1.2-1.35x slower for k = 12 on a quiet CPU, 3-4x on shared cores:
    benchmarks/bench_epigraph_step.py). A pivot lost to rounding (M nearly singular: the gap's
    conjugate pairs give equal rows of G) is floored instead of turning the step into NaN.
    """
    floor = PIVOT_FLOOR * jnp.max(jnp.abs(jnp.diag(M))) + jnp.finfo(M.dtype).tiny
    return cho_solve(cholesky(M, floor, unroll=True), R, unroll=True)


def _dense_newton(H: Array, s: Array, lam: Array, rhs: Array, r_p: Array) -> tuple[Array, Array]:
    """(dlam, dnu) from one LU solve of the whole (k + 1) Newton system (the former way; kept
    as the baseline of benchmarks/bench_epigraph_step.py)."""
    k = lam.shape[0]
    one = jnp.ones((k,), lam.dtype)
    K = jnp.zeros((k + 1, k + 1), lam.dtype)
    K = K.at[:k, :k].set(H + jnp.diag(s / lam)).at[:k, k].set(-one).at[k, :k].set(one)
    sol = jnp.linalg.solve(K, jnp.concatenate([rhs, -r_p[None]]))
    return sol[:k], sol[k]


def _cholesky_newton(H: Array, s: Array, lam: Array, rhs: Array, r_p: Array
                     ) -> tuple[Array, Array]:
    """(dlam, dnu) of [[M, -1], [1^T, 0]] [dlam; dnu] = [rhs; -r_p], M = H + S / Lam, through
    M's Cholesky factor (two right-hand sides) and the scalar Schur complement."""
    one = jnp.ones_like(lam)
    ab = _cholesky_solve(H + jnp.diag(s / lam), jnp.stack([rhs, one], axis=-1))
    a, b = ab[:, 0], ab[:, 1]
    dnu = (-r_p - jnp.sum(a)) / jnp.sum(b)
    return a + dnu * b, dnu


#: Newton-system solvers of :func:`dual_weights`.
NEWTON = {"cholesky": _cholesky_newton, "dense": _dense_newton}


@functools.partial(jax.jit, static_argnames=("n_iter", "newton"))
def dual_weights(d: Array, G: Array, rho: Array, n_iter: int = QP_ITERATIONS,
                 newton: str = "cholesky") -> Array:
    """Weights lam (k,) of min_{lam in simplex} lam . d + rho/2 |G^T lam|^2.

    A primal-dual interior-point method with a fixed number of Newton iterations (the QP is
    small, k pieces, and badly conditioned: first-order methods need thousands of iterations).
    Each Newton system [[H + S / Lam, -1], [1^T, 0]] is solved through its positive definite
    block H + S / Lam (:func:`_cholesky_solve`, two right-hand sides) and the scalar Schur
    complement of the simplex constraint.

    Args:
      d: (k,) piece values. G: (k, n) their gradients. rho: () proximal parameter.
      n_iter: Newton iterations (static).
      newton: "cholesky" (default) or "dense" (an LU of the whole system), static.
    """
    solve = NEWTON[newton]
    k = d.shape[0]
    H = rho * (G @ G.T)
    scale = jnp.maximum(jnp.max(jnp.abs(H)), jnp.max(d) - jnp.min(d))
    scale = jnp.where(scale > 0, scale, 1.0)
    H, c = H / scale, (d - jnp.min(d)) / scale
    one = jnp.ones((k,), d.dtype)
    lam = one / k
    nu = jnp.min(c + H @ lam) - 1.0
    s = c + H @ lam - nu

    def body(_, carry):
        lam, nu, s = carry
        mu = jnp.dot(lam, s) / k
        r_d = H @ lam + c - nu - s
        r_p = jnp.sum(lam) - 1.0
        r_c = lam * s - 0.1 * mu
        dlam, dnu = solve(H, s, lam, -r_d - r_c / lam, r_p)
        ds = (-r_c - s * dlam) / lam

        def most(v, dv):
            return jnp.min(jnp.where(dv < 0, -v / jnp.where(dv < 0, dv, -1.0), jnp.inf))

        a = jnp.minimum(1.0, 0.99 * jnp.minimum(most(lam, dlam), most(s, ds)))
        return lam + a * dlam, nu + a * dnu, s + a * ds

    lam, _, _ = jax.lax.fori_loop(0, n_iter, body, (lam, nu, jnp.maximum(s, 1e-3)))
    lam = jnp.where(jnp.all(jnp.isfinite(lam)), jnp.maximum(lam, 0.0), one / k)
    return lam / jnp.sum(lam)


def _scaled(pieces: Pieces, lower: Array, upper: Array) -> Pieces:
    return lambda u, aux: pieces(lower + (upper - lower) * u, aux)


def maxmin_init(pieces: Pieces, x0: ArrayLike, aux, lower: ArrayLike, upper: ArrayLike,
                params: MaxMinParams = MaxMinParams()) -> MaxMinState:
    """State at the starts (clipped to the box); one Jacobian each for rho.

    Args:
      pieces: (x (n,), aux) -> (k,) pieces d_p; f = min_p d_p is maximised.
      x0: (B, n) starts.
      aux: per-start pytree with a leading (B,) axis, passed to ``pieces`` with each point.
      lower, upper: (n,) box.
      params: :class:`MaxMinParams`.

    Returns:
      :class:`MaxMinState`, step 0.
    """
    lower, upper = jnp.asarray(lower), jnp.asarray(upper)
    u = jnp.clip((jnp.asarray(x0, lower.dtype) - lower) / (upper - lower), 0.0, 1.0)
    f = _scaled(pieces, lower, upper)
    G, d = jax.vmap(jax.jacfwd(lambda u, a: (f(u, a), f(u, a)), has_aux=True))(u, aux)
    gmax = jnp.max(jnp.linalg.norm(jnp.where(jnp.isfinite(G), G, 0.0), axis=-1), axis=-1)
    rho = jnp.asarray(params.initial_step, u.dtype) / jnp.maximum(gmax, 1e-300)
    B = u.shape[0]
    return MaxMinState(u=u, value=_min(d), rho=rho, rho0=rho,
                       evaluations=jnp.ones((B,), jnp.int32), step=jnp.zeros((), jnp.int32))


def _into_box(u: Array, periodic: Array) -> Array:
    return jnp.where(periodic, jnp.mod(u, 1.0), jnp.clip(u, 0.0, 1.0))


def maxmin_step(state: MaxMinState, pieces: Pieces, aux, params: MaxMinParams,
                lower: ArrayLike, upper: ArrayLike, periodic: ArrayLike | None = None
                ) -> MaxMinState:
    """One proximal epigraph step of every point (module docstring); f never decreases.

    Args:
      state: :class:`MaxMinState`.
      pieces, aux, params, lower, upper: as in :func:`maxmin_init`.
      periodic: (n,) bool, coordinates whose box is one period (an angle in [-pi, pi]): they
        wrap instead of being clipped. Default: none.

    Returns:
      The next :class:`MaxMinState`.
    """
    lower, upper = jnp.asarray(lower), jnp.asarray(upper)
    n = state.u.shape[-1]
    periodic = jnp.zeros((n,), bool) if periodic is None else jnp.asarray(periodic, bool)
    f = _scaled(pieces, lower, upper)

    def one(u, rho, a):
        G, d = jax.jacfwd(lambda u: (f(u, a), f(u, a)), has_aux=True)(u)
        ok = jnp.all(jnp.isfinite(G)) & jnp.all(jnp.isfinite(d))
        G = jnp.where(ok, G, 0.0)
        d = jnp.where(ok, d, 0.0)
        if d.shape[0] > N_ACTIVE:  # the QP on the smallest pieces only (the others are slack)
            _, idx = jax.lax.top_k(-d, N_ACTIVE)
            d, G = d[idx], G[idx]
        # bounds: a coordinate on a (non-periodic) bound that the step pushes out is held
        # fixed and the QP solved again without it
        lam = dual_weights(d, G, rho)
        dx = rho * (G.T @ lam)
        held = ~periodic & (((u <= 0.0) & (dx < 0)) | ((u >= 1.0) & (dx > 0)))
        G = jnp.where(held[None, :], 0.0, G)
        lam = dual_weights(d, G, rho)
        u_new = _into_box(u + rho * (G.T @ lam), periodic)
        return u_new, _min(f(u_new, a))

    u_new, v_new = jax.vmap(one)(state.u, state.rho, aux)
    better = v_new > state.value
    rho = jnp.where(better, state.rho * params.grow,
                    jnp.maximum(state.rho * params.shrink, state.rho0 * params.min_rho))
    return MaxMinState(u=jnp.where(better[:, None], u_new, state.u),
                       value=jnp.where(better, v_new, state.value), rho=rho, rho0=state.rho0,
                       evaluations=state.evaluations + 2, step=state.step + 1)


def maxmin_position(state: MaxMinState, lower: ArrayLike, upper: ArrayLike) -> Array:
    """(B, n) points in the original coordinates."""
    lower, upper = jnp.asarray(lower), jnp.asarray(upper)
    return lower + (upper - lower) * state.u


def _init_impl(pieces, x0, aux, lower, upper, params):
    return maxmin_init(pieces, x0, aux, lower, upper, params)


_init_jit = stored(jax.jit(_init_impl), _init_impl)  # stored across processes (optim.stored)


def maxmin_init_jit(pieces: Pieces, x0: ArrayLike, aux, lower: ArrayLike, upper: ArrayLike,
                    params: MaxMinParams = MaxMinParams()) -> MaxMinState:
    """:func:`maxmin_init` under one module-level jit (the pieces a traced pytree argument:
    :func:`jifem.optim.objective.as_objective`)."""
    return _init_jit(as_objective(pieces), x0, aux, lower, upper, params)


def _continue_impl(state, pieces, aux, params, lower, upper, periodic, n_steps):
    stop_at = state.step + n_steps

    def cond(st):
        return (st.step < stop_at) & (jnp.max(st.value) < params.threshold)

    return jax.lax.while_loop(
        cond, lambda st: maxmin_step(st, pieces, aux, params, lower, upper, periodic), state)


_continue_jit = stored(jax.jit(_continue_impl, static_argnames=("n_steps",)), _continue_impl,
                       ("n_steps",))


def maxmin_continue(state: MaxMinState, pieces: Pieces, aux, params: MaxMinParams,
                    lower: ArrayLike, upper: ArrayLike, periodic: ArrayLike | None = None, *,
                    n_steps: int = 100) -> MaxMinState:
    """Up to ``n_steps`` more steps under ``lax.while_loop`` (one jit per batch shape and
    ``n_steps``); stops every point as soon as any reaches ``params.threshold``.

    Args:
      state: :class:`MaxMinState`.
      pieces: (x (n,), aux) -> (k,) (a traced pytree argument:
        :func:`jifem.optim.objective.as_objective`).
      aux, params, lower, upper, periodic: as in :func:`maxmin_step`.
      n_steps: most steps (static).

    Returns:
      The next :class:`MaxMinState`.

    Examples:
      >>> import jax.numpy as jnp
      >>> pieces = lambda x, a: jnp.stack([1 - (x[0] - a) ** 2 - x[1] ** 2, 1 - x[1]])
      >>> lo, hi = -jnp.ones(2), jnp.ones(2)
      >>> st = maxmin_init_jit(pieces, jnp.full((1, 2), 0.5), jnp.zeros(1), lo, hi)
      >>> st = maxmin_continue(st, pieces, jnp.zeros(1), MaxMinParams(), lo, hi, n_steps=200)
      >>> bool(abs(float(st.value[0]) - 1.0) < 1e-6)
      True
    """
    return _continue_jit(state, as_objective(pieces), aux, params, lower, upper, periodic,
                         n_steps)
