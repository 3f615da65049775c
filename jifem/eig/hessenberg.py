"""Householder reduction of a batch of small matrices to upper Hessenberg form (unrolled, static m)."""

from __future__ import annotations

import jax.numpy as jnp

from jifem._typing import Array

__all__ = ["pin", "householder", "hessenberg"]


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


def hessenberg(h: Array, one: Array) -> Array:
    """Reduce ``h`` to upper Hessenberg form by Householder similarity (same eigenvalues).

    Dense ``(m, m, n)`` array, batch last: each step updates a whole trailing block at once, and
    the matrix is materialised once per step (division by the traced ``one``). Measured on one core
    at a chunk of 2048: 196 ns per 6 x 6 and 621 ns per 8 x 8 matrix, against 241-300 ns and
    1.1 us for the same reflectors applied entry by entry on nested lists (XLA:CPU recomputes
    shared values across the many small loops of that form).

    Args:
      h: (m, m, n) real.
      one: traced scalar 1.0 (see :func:`pin`).

    Returns:
      (m, m, n), zero below the subdiagonal.
    """
    m = h.shape[0]
    for k in range(m - 2):
        tau, v, tv, beta = householder(h[k + 1, k], [h[i, k] for i in range(k + 2, m)])
        p = pin(one, tau, *v, *tv, beta)
        nv = len(v)
        tau, v, tv, beta = p[0], p[1:1 + nv], p[1 + nv:1 + 2 * nv], p[-1]
        tv = jnp.stack([tau, *tv])  # (L, n) with L = m - k - 1 rows k+1..m-1
        blk = h[k + 1:, k + 1:]  # from the left: rows k+1.., columns k+1..
        w = blk[0]
        for t in range(1, blk.shape[0]):
            w = w + v[t - 1] * blk[t]
        h = h.at[k + 1:, k + 1:].set(blk - tv[:, None] * w[None])
        h = h.at[k + 1:, k].set(jnp.concatenate([beta[None], jnp.zeros_like(jnp.stack(v))]))
        cols = h[:, k + 1:]  # from the right: all rows, columns k+1..
        w = cols[:, 0]
        for t in range(1, cols.shape[1]):
            w = w + cols[:, t] * v[t - 1]
        h = h.at[:, k + 1:].set(cols - w[:, None] * tv[None])
        h = h / one
    return h
