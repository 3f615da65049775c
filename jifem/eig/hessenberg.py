"""Householder reduction of a small SoA matrix to upper Hessenberg form (unrolled, static m)."""

from __future__ import annotations

import jax.numpy as jnp

from jifem._typing import Array


def pin(one: Array, *xs: Array) -> tuple[Array, ...]:
    """Materialise ``xs`` once: XLA:CPU recomputes cheap values in every consumer otherwise.

    ``one`` is a traced 1.0 (so the division cannot be folded); XLA never duplicates a division
    into several consumers, so the stacked values are computed once and read from memory.
    """
    p = jnp.stack(xs) / one
    return tuple(p[i] for i in range(len(xs)))


def householder(alpha: Array, xs: list[Array]) -> tuple[Array, list[Array], list[Array], Array]:
    """Reflector ``I - tau v v^T`` (``v[0] = 1``) mapping ``(alpha, *xs)`` to ``(beta, 0, ...)``.

    LAPACK xLARFG convention, one square root and one division; ``tau = 0`` (identity) where
    ``xs`` is all zero.

    Returns:
      ``(tau, v_tail, tv_tail, beta)``: ``tv_tail[i] = tau * v_tail[i]``.
    """
    xn2 = sum(x * x for x in xs)
    nz = xn2 > 0
    norm = jnp.sqrt(alpha * alpha + xn2)
    beta = jnp.where(alpha >= 0, -norm, norm)
    d = alpha - beta
    q = 1 / jnp.where(nz, beta * d, 1)
    rb = d * q  # 1 / beta
    rd = beta * q  # 1 / (alpha - beta)
    tau = jnp.where(nz, 1 - alpha * rb, 0)
    tv = [jnp.where(nz, -x * rb, 0) for x in xs]
    v = [x * rd for x in xs]
    return tau, v, tv, jnp.where(nz, beta, alpha)


def hessenberg(
    a: list[list[Array]], one: Array | None = None, pin_state: int = 0
) -> list[list[Array | None]]:
    """Reduce ``a`` to upper Hessenberg form by Householder similarity (same eigenvalues).

    Args:
      a: nested lists (m, m) of arrays of the batch shape.
      one: traced scalar 1.0 used to pin each reflector (see :func:`pin`); ``None``: no pinning.
      pin_state: with ``one``, also pin the whole matrix every ``pin_state`` steps (0: never).

    Returns:
      Nested lists (m, m); entries below the subdiagonal are ``None`` (zero).
    """
    m = len(a)
    h: list[list[Array | None]] = [list(row) for row in a]
    for k in range(m - 2):
        if one is not None and pin_state and k > 0 and k % pin_state == 0:
            flat = pin(one, *(x for row in h for x in row if x is not None))
            it = iter(flat)
            h = [[None if x is None else next(it) for x in row] for row in h]
        rows = list(range(k + 1, m))
        tau, v, tv, beta = householder(h[k + 1][k], [h[i][k] for i in rows[1:]])
        if one is not None:
            p = pin(one, tau, *v, *tv, beta)
            n = len(v)
            tau, v, tv, beta = p[0], list(p[1:1 + n]), list(p[1 + n:1 + 2 * n]), p[-1]
        v = [None] + v
        tv = [tau] + tv
        h[k + 1][k] = beta
        for i in rows[1:]:
            h[i][k] = None
        for j in range(k + 1, m):  # from the left: rows k+1.., columns k+1..
            w = h[k + 1][j] + sum(v[t] * h[rows[t]][j] for t in range(1, len(rows)))
            for t in range(len(rows)):
                h[rows[t]][j] = h[rows[t]][j] - tv[t] * w
        for r in range(m):  # from the right: all rows, columns k+1..
            w = h[r][k + 1] + sum(h[r][rows[t]] * v[t] for t in range(1, len(rows)))
            for t in range(len(rows)):
                h[r][rows[t]] = h[r][rows[t]] - w * tv[t]
    return h
