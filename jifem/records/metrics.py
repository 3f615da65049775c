"""Metrics of an estimate with a band against the truth: NRMSE, band coverage, CRPS.

Every function takes arrays of any common shape (samples along any axes) and reduces over all of
them, or over ``axis``; pure jnp.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax.scipy.special import ndtri
from jax.scipy.stats import norm

from jifem._typing import Array, ArrayLike

__all__ = ["rmse", "nrmse", "coverage", "crps_gaussian"]


def rmse(estimate: ArrayLike, truth: ArrayLike, axis=None) -> Array:
    """Root-mean-square error, in the unit of the values (mm, rad)."""
    e = jnp.asarray(estimate) - jnp.asarray(truth)
    return jnp.sqrt(jnp.mean(e * e, axis=axis))


def nrmse(estimate: ArrayLike, truth: ArrayLike, axis=None) -> Array:
    """RMSE over the RMS of the truth (dimensionless; inf for a zero truth)."""
    t = jnp.asarray(truth)
    return rmse(estimate, t, axis) / jnp.sqrt(jnp.mean(t * t, axis=axis))


def coverage(mean: ArrayLike, std: ArrayLike, truth: ArrayLike, level: float = 0.95,
             axis=None) -> Array:
    """Fraction of the truth inside the central Gaussian band mean +- z std of ``level`` (mean, std
    and truth in one unit, e.g. mm; the result a fraction in [0, 1])."""
    z = ndtri(0.5 + 0.5 * level)
    inside = jnp.abs(jnp.asarray(truth) - jnp.asarray(mean)) <= z * jnp.asarray(std)
    return jnp.mean(inside, axis=axis)


def crps_gaussian(mean: ArrayLike, std: ArrayLike, truth: ArrayLike, axis=None) -> Array:
    """Mean continuous ranked probability score of N(mean, std^2) at the truth (closed form,
    Gneiting & Raftery 2007): std [z (2 Phi(z) - 1) + 2 phi(z) - 1/sqrt(pi)], z = (truth -
    mean) / std; the unit of the values (lower is better; the absolute error when std = 0)."""
    s = jnp.asarray(std)
    d = jnp.asarray(truth) - jnp.asarray(mean)
    pos = s > 0
    ss = jnp.where(pos, s, 1.0)
    z = d / ss
    c = ss * (z * (2.0 * norm.cdf(z) - 1.0) + 2.0 * norm.pdf(z) - 1.0 / jnp.sqrt(jnp.pi))
    return jnp.mean(jnp.where(pos, c, jnp.abs(d)), axis=axis)
