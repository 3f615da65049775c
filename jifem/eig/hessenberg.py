"""Householder reduction of a small SoA matrix to upper Hessenberg form (unrolled, static m)."""

from __future__ import annotations

import jax.numpy as jnp

from jifem._typing import Array
from jifem.eig._soa import safe_div


def householder(alpha: Array, xs: list[Array]) -> tuple[Array, list[Array], Array]:
    """Reflector ``I - tau v v^T`` (``v[0] = 1``) mapping ``(alpha, *xs)`` to ``(beta, 0, ...)``.

    LAPACK xLARFG convention; ``tau = 0`` (identity) where ``xs`` is all zero.

    Returns:
      ``(tau, v_tail, beta)``: arrays of the batch shape, ``v_tail`` a list like ``xs``.
    """
    xnorm2 = sum(x * x for x in xs)
    nz = xnorm2 > 0
    norm = jnp.sqrt(alpha * alpha + xnorm2)
    beta = -jnp.where(alpha >= 0, norm, -norm)
    tau = jnp.where(nz, safe_div(beta - alpha, beta), 0)
    scale = safe_div(jnp.ones_like(alpha), alpha - beta)
    v = [x * scale for x in xs]
    beta = jnp.where(nz, beta, alpha)
    return tau, v, beta


def hessenberg(a: list[list[Array]]) -> list[list[Array | None]]:
    """Reduce ``a`` to upper Hessenberg form by Householder similarity (same eigenvalues).

    Args:
      a: nested lists (m, m) of arrays of the batch shape.

    Returns:
      Nested lists (m, m); entries below the subdiagonal are ``None`` (zero).
    """
    m = len(a)
    h: list[list[Array | None]] = [list(row) for row in a]
    for k in range(m - 2):
        rows = list(range(k + 1, m))
        tau, vt, beta = householder(h[k + 1][k], [h[i][k] for i in rows[1:]])
        v = [None] + vt  # v[0] = 1
        h[k + 1][k] = beta
        for i in rows[1:]:
            h[i][k] = None
        # left: rows k+1.. , columns k+1..
        for j in range(k + 1, m):
            w = h[k + 1][j] + sum(v[t] * h[rows[t]][j] for t in range(1, len(rows)))
            tw = tau * w
            h[k + 1][j] = h[k + 1][j] - tw
            for t in range(1, len(rows)):
                h[rows[t]][j] = h[rows[t]][j] - v[t] * tw
        # right: all rows, columns k+1..
        for r in range(m):
            w = h[r][k + 1] + sum(h[r][rows[t]] * v[t] for t in range(1, len(rows)))
            tw = tau * w
            h[r][k + 1] = h[r][k + 1] - tw
            for t in range(1, len(rows)):
                h[r][rows[t]] = h[r][rows[t]] - tw * v[t]
    return h
