"""Cholesky factors and solves of small matrices in plain jnp (no LAPACK call).

For the small systems of a Kalman step or a Newton step (k up to a few tens): one
``lax.fori_loop`` over the k columns (or rows), each step a vector operation, so under ``vmap``
every step is one operation across the whole batch, and nothing reaches jaxlib's batched LAPACK
(which can deadlock on a 2-thread CPU pool, docs/records.md). Differentiable by JAX's own rules
(the loops have static trip counts), forward and reverse. ``unroll=True`` unrolls the loops in
the trace (faster for k around 10 under ``vmap``, larger programs).

Every function takes one matrix (k, k) and right-hand sides (k,) or (k, r); batch with
``jax.vmap`` or ``jnp.vectorize``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jifem._typing import Array

__all__ = ["cholesky", "solve_lower", "cho_solve", "cho_logdet", "solve"]


def cholesky(M: Array, floor: float | Array = 0.0, unroll: int | bool = 1) -> Array:
    """Lower Cholesky factor L of a symmetric positive definite M (k, k): M = L L^T.

    A pivot below ``floor`` (rounding on a nearly singular M) is raised to it (and to the
    dtype's smallest normal number at least) instead of giving NaN; only the lower triangle of M
    is read.
    """
    M = jnp.asarray(M)
    k = M.shape[-1]
    idx = jnp.arange(k)
    floor = jnp.maximum(floor, jnp.finfo(M.dtype).tiny)

    def column(j, L):
        row = L[j]  # L[j, :j]; the columns from j on are still zero
        d = jnp.sqrt(jnp.maximum(M[j, j] - row @ row, floor))
        col = (M[:, j] - L @ row) / d
        return L.at[:, j].set(jnp.where(idx > j, col, jnp.where(idx == j, d, 0.0)))

    return jax.lax.fori_loop(0, k, column, jnp.zeros_like(M), unroll=unroll)


def _lower(L, B, unroll):
    """Y with L Y = B (forward substitution)."""
    def row(i, Y):
        return Y.at[i].set((B[i] - L[i] @ Y) / L[i, i])  # Y[i:] is still zero

    return jax.lax.fori_loop(0, L.shape[-1], row, jnp.zeros_like(B), unroll=unroll)


def _upper_t(L, Y, unroll):
    """X with L^T X = Y (back substitution)."""
    k = L.shape[-1]

    def row(n, X):
        i = k - 1 - n
        return X.at[i].set((Y[i] - L[:, i] @ X) / L[i, i])  # X[:i + 1] is still zero

    return jax.lax.fori_loop(0, k, row, jnp.zeros_like(Y), unroll=unroll)


def solve_lower(L: Array, B: Array, unroll: int | bool = 1) -> Array:
    """X with L X = B for a lower triangular L (k, k) (forward substitution), B (k,) or (k, r);
    only the lower triangle of L is read (an exact zero of L or B stays one in X where the
    structure allows: a block-diagonal L keeps the blocks of B apart)."""
    L, B = jnp.asarray(L), jnp.asarray(B)
    return _lower(L, B, unroll)


def cho_solve(L: Array, B: Array, unroll: int | bool = 1) -> Array:
    """X with (L L^T) X = B, from the factor L of :func:`cholesky`; B (k,) or (k, r)."""
    L, B = jnp.asarray(L), jnp.asarray(B)
    return _upper_t(L, _lower(L, B, unroll), unroll)


def cho_logdet(L: Array) -> Array:
    """log det(L L^T) from the factor L of :func:`cholesky`."""
    return 2.0 * jnp.sum(jnp.log(jnp.diagonal(L)))


def solve(a: Array, b: Array, unroll: int | bool = 1) -> Array:
    """x with a x = b for a general square a (k, k), b (k,) or (k, r): Gauss-Jordan elimination
    with partial pivoting (a pivot of exactly zero, a singular a, gives inf, never raises)."""
    a, b = jnp.asarray(a), jnp.asarray(b)
    k = a.shape[-1]
    vec = b.ndim == 1
    ab = jnp.concatenate([a, b[:, None] if vec else b], axis=1)
    idx = jnp.arange(k)

    def eliminate(j, ab):
        p = jnp.argmax(jnp.where(idx >= j, jnp.abs(ab[:, j]), -1.0))
        rj, rp = ab[j], ab[p]
        ab = ab.at[p].set(rj).at[j].set(rp)
        pivot_row = rp / rp[j]
        f = jnp.where(idx == j, 0.0, ab[:, j])
        return (ab - f[:, None] * pivot_row[None, :]).at[j].set(pivot_row)

    x = jax.lax.fori_loop(0, k, eliminate, ab, unroll=unroll)[:, k:]
    return x[:, 0] if vec else x
