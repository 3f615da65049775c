"""Eigenvectors of small complex-shifted matrices by inverse iteration, in plain jnp (no LAPACK).

Used by the derivative rule of :func:`jifem.eig.eigvals`: only the direction of the vectors
matters there, and one or two inverse-iteration steps from a fixed start give it to working
accuracy for a simple eigenvalue.
"""

from __future__ import annotations

import jax.numpy as jnp

from jifem._typing import Array

__all__ = ["solve_pivoted", "eigvecs"]


def solve_pivoted(a: Array, b: Array) -> Array:
    """Solve ``a x = b`` by Gaussian elimination with partial pivoting, unrolled for static m.

    Zero or tiny pivots are replaced by ``eps * max|a|`` (LAPACK xLAEIN does the same), so a
    singular ``a`` gives a large, finite solution whose direction is a null vector.

    Args:
      a: (..., m, m) complex or real.
      b: (..., m).

    Returns:
      (..., m).
    """
    m = a.shape[-1]
    eps = jnp.finfo(a.real.dtype).eps
    floor = eps * jnp.max(jnp.abs(a), axis=(-2, -1), keepdims=True)[..., 0]  # (..., 1)
    floor = jnp.where(floor > 0, floor, jnp.finfo(a.real.dtype).tiny)
    a = jnp.concatenate([a, b[..., None]], axis=-1)  # (..., m, m + 1)
    rows = jnp.arange(m)
    for k in range(m):
        mag = jnp.where(rows >= k, jnp.abs(a[..., :, k]), -1.0)  # (..., m)
        p = jnp.argmax(mag, axis=-1)  # (...,)
        sel = (rows == p[..., None])[..., None]  # (..., m, 1)
        cur = (rows == k)[:, None]
        row_p = jnp.sum(jnp.where(sel, a, 0), axis=-2)  # (..., m + 1)
        row_k = a[..., k, :]
        a = jnp.where(sel, row_k[..., None, :], a)
        a = jnp.where(cur, row_p[..., None, :], a)
        piv = a[..., k, k]
        small = jnp.abs(piv) < floor[..., 0]
        piv = jnp.where(small, floor[..., 0].astype(piv.dtype), piv)
        a = a.at[..., k, k].set(piv)
        below = (rows > k)[:, None]
        f = a[..., :, k] / piv[..., None]  # (..., m)
        a = jnp.where(below, a - f[..., :, None] * a[..., k, None, :], a)
    x = [None] * m
    for k in range(m - 1, -1, -1):
        s = a[..., k, m]
        for j in range(k + 1, m):
            s = s - a[..., k, j] * x[j]
        x[k] = s / a[..., k, k]
    return jnp.stack(x, axis=-1)


def _normalise(x: Array) -> Array:
    n = jnp.sqrt(jnp.sum(jnp.abs(x) ** 2, axis=-1, keepdims=True))
    return x / jnp.where(n > 0, n, 1)


def eigvecs(a: Array, w: Array, steps: int = 2) -> tuple[Array, Array]:
    """Unit right and left eigenvectors for each eigenvalue, by inverse iteration.

    Args:
      a: (..., m, m) real.
      w: (..., m) complex eigenvalues of ``a``.
      steps: inverse-iteration steps; static.

    Returns:
      ``(x, y)``: (..., m, m) complex, ``x[..., :, i]`` right and ``y[..., :, i]`` left
      (``y^H a = w y^H``) eigenvector of ``w[..., i]``.
    """
    m = a.shape[-1]
    ctype = w.dtype
    ac = a.astype(ctype)
    eye = jnp.eye(m, dtype=ctype)
    shifted = ac[..., None, :, :] - w[..., :, None, None] * eye  # (..., m_eig, m, m)
    start = jnp.ones(shifted.shape[:-1], ctype) + 0.1j * jnp.arange(m)  # generic start
    x = _normalise(start)
    y = x
    shifted_h = jnp.conj(jnp.swapaxes(shifted, -1, -2))
    for _ in range(steps):
        x = _normalise(solve_pivoted(shifted, x))
        y = _normalise(solve_pivoted(shifted_h, y))
    return jnp.swapaxes(x, -1, -2), jnp.swapaxes(y, -1, -2)
