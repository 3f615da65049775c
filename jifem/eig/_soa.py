"""Structure-of-arrays helpers: a small matrix as nested Python lists of batch arrays.

Every kernel in this subpackage holds an (m, m) matrix as ``h[i][j]``, each entry an array of the
batch shape (the vector lanes), or ``None`` for an entry known to be zero at trace time. Loops over
the static size ``m`` are Python loops, so XLA sees straight-line elementwise code (no gathers).
"""

from __future__ import annotations

import jax.numpy as jnp

from jifem._typing import Array

__all__ = ["unstack", "hessenberg_entries", "from_hessenberg_entries", "safe_div"]


def unstack(a: Array) -> list[list[Array]]:
    """(m, m, *batch) array -> nested lists of (*batch,) arrays."""
    m = a.shape[0]
    return [[a[i, j] for j in range(m)] for i in range(m)]


def hessenberg_entries(h: list[list[Array | None]]) -> tuple[Array, ...]:
    """Flatten the upper-Hessenberg part of ``h`` row by row (the loop carry)."""
    m = len(h)
    return tuple(h[i][j] for i in range(m) for j in range(max(i - 1, 0), m))


def from_hessenberg_entries(flat, m: int) -> list[list[Array | None]]:
    """Inverse of :func:`hessenberg_entries`; entries below the subdiagonal are ``None``."""
    h: list[list[Array | None]] = [[None] * m for _ in range(m)]
    it = iter(flat)
    for i in range(m):
        for j in range(max(i - 1, 0), m):
            h[i][j] = next(it)
    return h


def safe_div(num: Array, den: Array) -> Array:
    """num / den, with 0 where den == 0 (and no NaN in either branch)."""
    ok = den != 0
    return jnp.where(ok, num / jnp.where(ok, den, 1), 0)
