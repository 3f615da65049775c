"""Smallest pairwise distance between eigenvalues (the paper's placement criterion, eq. 24)."""

from __future__ import annotations

import jax.numpy as jnp

from jifem._typing import Array, ArrayLike

__all__ = ["pair_sq_distances", "min_gap"]


def _safe_sqrt(x: Array) -> Array:
    """sqrt with a zero (not NaN) derivative at 0."""
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1)), 0)


def pair_sq_distances(w: ArrayLike) -> Array:
    """Squared distances ``|w_j - w_k|^2`` of the ``m (m - 1) / 2`` pairs j < k, (..., m (m - 1) / 2).

    Pure jnp (no gather), so it vectorises and is differentiable everywhere.

    Raises:
      ValueError: if ``m < 2``.
    """
    w = jnp.asarray(w)
    m = w.shape[-1]
    if m < 2:
        raise ValueError(f"the eigenvalue gap needs at least 2 values, got shape {w.shape}")
    re, im = jnp.real(w), jnp.imag(w)
    return jnp.stack([(re[..., j] - re[..., k]) ** 2 + (im[..., j] - im[..., k]) ** 2
                      for j in range(m) for k in range(j + 1, m)], axis=-1)


def min_gap(w: ArrayLike) -> Array:
    """Smallest distance ``min_{j<k} |w_j - w_k|`` between the entries of ``w``.

    Pure jnp over the ``m (m - 1) / 2`` pairs (no sort, no gather), so it vectorises and is
    differentiable; at a tie the derivative is finite (zero for a repeated value).

    Args:
      w: complex or real eigenvalues; shape (..., m), m >= 2.

    Returns:
      Real array of shape (...,).

    Raises:
      ValueError: if ``m < 2``.

    Examples:
      >>> import jax.numpy as jnp
      >>> float(min_gap(jnp.array([0.0, 3.0, 1.0 + 1.0j])))
      1.4142135623730951
    """
    return _safe_sqrt(jnp.min(pair_sq_distances(w), axis=-1))
