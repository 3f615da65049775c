"""Diagonal balancing (Parlett-Reinsch / LAPACK xGEBAL scaling step) on a small SoA matrix."""

from __future__ import annotations

import jax.numpy as jnp

from jifem._typing import Array


def balance(a: list[list[Array]], sweeps: int = 3) -> list[list[Array]]:
    """Similarity-scale ``a`` by powers of two so that row and column norms become comparable.

    Gauss-Seidel over the rows, ``sweeps`` times (LAPACK iterates to convergence; the layouts of
    jifem converge in 2-3 sweeps). Row ``i`` is divided and column ``i`` multiplied by
    ``f = 2**k`` with ``f**2 ~ r / c`` (``r``, ``c``: off-diagonal 1-norms of row and column ``i``),
    applied only where it cuts ``c + r`` by 5 % (the LAPACK test). Powers of two keep the
    similarity exact, so the eigenvalues are unchanged to the last bit.

    Args:
      a: nested lists (m, m) of arrays of the batch shape; entries of one dtype.
      sweeps: number of passes over the rows; static.

    Returns:
      The balanced matrix in the same layout.
    """
    m = len(a)
    a = [list(row) for row in a]
    for _ in range(sweeps):
        for i in range(m):
            c = sum(jnp.abs(a[j][i]) for j in range(m) if j != i)
            r = sum(jnp.abs(a[i][j]) for j in range(m) if j != i)
            ok = (c > 0) & (r > 0)
            ratio = jnp.where(ok, r / jnp.where(ok, c, 1), 1)
            _, e = jnp.frexp(ratio)  # ratio = mant * 2**e, mant in [0.5, 1)
            k = e // 2  # f = 2**k, f**2 within a factor 4 of r / c
            f = jnp.ldexp(jnp.ones_like(c), k)
            finv = jnp.ldexp(jnp.ones_like(c), -k)
            ok = ok & (c * f + r * finv < 0.95 * (c + r))
            f = jnp.where(ok, f, 1)
            finv = jnp.where(ok, finv, 1)
            for j in range(m):
                if j != i:
                    a[i][j] = a[i][j] * finv
                    a[j][i] = a[j][i] * f
    return a
