"""Statistics over Monte-Carlo draws or analytic moments: one name each.

- :data:`QUANTILE`: the quantile reported besides the mean (Tables 5-7) and the robust criteria's
  default statistic; :data:`STATISTICS`: the statistics over the perturbations;
- :func:`over_draws`: a quantile, the mean or the maximum over the draw axis (jnp);
- :func:`rmsd`: root-mean-square difference over the points (paper eq. 31);
- :func:`rmsd_over_moments`: the same statistic of the RMSD from the error's mean and covariance
  (a scaled chi-square, Wilson-Hilferty quantile), the analytic twin of ``over_draws(rmsd(...))``;
- :func:`abs_quantile`, :func:`folded_mean`: the quantile and the mean of |X| of one entry from
  its moments (folded normal, Edgeworth-corrected): the one-entry case;
- :func:`soft_max`: log-sum-exp with a temperature (:data:`SOFT_MAX_TAU`), the smooth upper
  bound of a maximum;
- :func:`summarize_draws`: mean, quantile and worst draw of each entry (numpy, for reports).

Moments come from :mod:`jifem.uncertainty.moments`, draws from :mod:`jifem.uncertainty.sampling`;
this module imports neither. Every jnp function is pure (jit, vmap, grad; no raising inside jit).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.names import QUANTILE

__all__ = ["QUANTILE", "SOFT_MAX_TAU", "STATISTICS", "MIN_EXCESS_KURTOSIS", "MAX_SKEWNESS",
           "BISECTION_STEPS", "over_draws", "rmsd", "rmsd_over_moments",
           "abs_quantile", "folded_mean", "soft_max", "DrawSummary", "summarize_draws"]

#: Temperature of the soft maximum over entries (ratios, unit-free).
SOFT_MAX_TAU = 0.01
#: Statistics over the perturbations: a quantile, the mean, or the worst of the draws.
STATISTICS = ("quantile", "mean", "max")
#: Excess kurtosis is clipped to this below: the Edgeworth CDF stays monotone up to |z| ~ 3.
MIN_EXCESS_KURTOSIS = -0.6
#: Skewness is clipped to this magnitude in the Edgeworth CDF.
MAX_SKEWNESS = 0.5
BISECTION_STEPS = 60


def over_draws(values: ArrayLike, statistic: str = "quantile", quantile: ArrayLike = QUANTILE,
               axis: int = 1) -> Array:
    """A statistic of ``values`` over the draw axis (pure jnp).

    Args:
      values: (..., n_draws, ...) values of every draw, e.g. (n_loads, n_draws, n_dofs).
      statistic: "quantile", "mean" or "max" (a Python string, static).
      quantile: the probability of the "quantile" statistic, in (0, 1) (may be traced).
      axis: the draw axis.

    Returns:
      ``values`` reduced over ``axis``, same unit.
    """
    if statistic == "mean":
        return jnp.mean(values, axis=axis)
    if statistic == "max":
        return jnp.max(values, axis=axis)
    return jnp.quantile(values, quantile, axis=axis)


def rmsd(a: ArrayLike, b: ArrayLike | None = None, axis: int = -2) -> Array:
    """Root-mean-square difference over the points (paper eq. 31): sqrt(mean((a - b)^2)) along
    ``axis`` (the point axis); ``b`` None: the RMS of ``a`` (a already the error).

    Args:
      a: values (or errors), e.g. (n_points, n_dofs) mm. b: reference values, broadcast to a.
      axis: the point axis; e.g. (16, 3) -> (3,) with the default -2.

    Returns:
      ``a`` reduced over ``axis``, mm or rad.
    """
    d = jnp.asarray(a) if b is None else jnp.asarray(a) - jnp.asarray(b)
    return jnp.sqrt(jnp.mean(d * d, axis=axis))


def rmsd_over_moments(bias: ArrayLike, cov: ArrayLike, statistic: str = "quantile",
                      level: ArrayLike = QUANTILE) -> Array:
    """The statistic of RMSD = sqrt(mean_i e_i^2) for e ~ N(bias, cov), without draws.

    RMSD^2 is matched by a scaled chi-square g chi2_h of its mean m = (b.b + tr C) / n and
    variance (2 tr C^2 + 4 b.Cb) / n^2, whose quantile is the Wilson-Hilferty one,
    g h (1 - c + z sqrt(c))^3, c = 2 / (9 h), z = Phi^-1(level). The "mean" statistic takes
    sqrt(m) = sqrt(E RMSD^2), an upper bound of E RMSD. Pure jnp (jit, vmap, grad).

    Args:
      bias: (..., n) mean error of the n entries, mm or rad.
      cov: (..., n, n) their covariance.
      statistic: "mean", or "quantile"/"max" (both the quantile ``level``; static).
      level: probability of the quantile, in (0, 1) (e.g. N / (N + 1) for the worst of N).

    Returns:
      (...,) the statistic, mm or rad.
    """
    bd, C = jnp.asarray(bias), jnp.asarray(cov)
    n = bd.shape[-1]
    mean = (jnp.sum(bd * bd, -1) + jnp.trace(C, axis1=-2, axis2=-1)) / n
    tiny = jnp.finfo(mean.dtype).tiny
    if statistic == "mean":
        q = mean
    else:
        var = (2.0 * jnp.sum(C * C, axis=(-2, -1))
               + 4.0 * jnp.einsum("...i,...ij,...j->...", bd, C, bd)) / n ** 2
        g = var / jnp.maximum(2.0 * mean, tiny)
        h = 2.0 * mean * mean / jnp.maximum(var, tiny)
        z = jax.scipy.special.ndtri(level)
        c = 2.0 / (9.0 * h)
        q = g * h * jnp.maximum(1.0 - c + z * jnp.sqrt(c), 0.0) ** 3
    return jnp.sqrt(jnp.maximum(q, tiny))


def _abs_cdf(q, mean, std, skew, exkurt):
    """P(|X| <= q) for X of mean, std, skewness and excess kurtosis (Edgeworth expansion)."""
    def cdf(x):
        z = (x - mean) / std
        pdf = jnp.exp(-0.5 * z * z) / jnp.sqrt(2.0 * jnp.pi)
        z2 = z * z
        corr = (skew / 6.0 * (z2 - 1.0) + exkurt / 24.0 * z * (z2 - 3.0)
                + skew * skew / 72.0 * z * (z2 * z2 - 10.0 * z2 + 15.0))
        return jax.scipy.special.ndtr(z) - pdf * corr

    return cdf(q) - cdf(-q)


def abs_quantile(mean: ArrayLike, var: ArrayLike, quantile: ArrayLike = QUANTILE,
                 kappa3: ArrayLike = 0.0, kappa4: ArrayLike = 0.0) -> Array:
    """Quantile of |X|, X with the given mean, variance and third and fourth cumulants.

    The folded normal N(mean, var) with the Edgeworth corrections for skewness (kappa3 / std^3,
    clipped to +-0.5) and excess kurtosis (kappa4 / var^2, clipped to [-0.6, 0]): bisection on
    [0, |mean| + 8 std], then one Newton step, whose gradient is the implicit one (jit/vmap/grad,
    no raising). Elementwise.

    Args:
      mean, var: moments of X (mm, mm^2); broadcast.
      quantile: probability in (0, 1) (default :data:`~jifem.uncertainty.statistics.QUANTILE`).
      kappa3, kappa4: third and fourth cumulants of X (0, 0: a folded normal).

    Returns:
      q with P(|X| <= q) = quantile; shape of the broadcast inputs.
    """
    mean, var, p, k3, k4 = jnp.broadcast_arrays(*(jnp.asarray(v, jnp.result_type(float))
                                                  for v in (mean, var, quantile, kappa3, kappa4)))
    std = jnp.sqrt(jnp.maximum(var, jnp.finfo(var.dtype).tiny))
    skew = jnp.clip(k3 / std ** 3, -MAX_SKEWNESS, MAX_SKEWNESS)
    exk = jnp.clip(k4 / (std ** 4), MIN_EXCESS_KURTOSIS, 0.0)
    sg = jax.lax.stop_gradient
    m0, s0, g0, e0, p0 = sg(mean), sg(std), sg(skew), sg(exk), sg(p)

    def body(_, lohi):
        lo, hi = lohi
        mid = 0.5 * (lo + hi)
        below = _abs_cdf(mid, m0, s0, g0, e0) < p0
        return jnp.where(below, mid, lo), jnp.where(below, hi, mid)

    lo, hi = jax.lax.fori_loop(0, BISECTION_STEPS, body,
                               (jnp.zeros_like(m0), jnp.abs(m0) + 8.0 * s0))
    q0 = 0.5 * (lo + hi)
    dens = jax.grad(lambda q: jnp.sum(_abs_cdf(q, m0, s0, g0, e0)))(q0)
    dens = jnp.where(dens > 0, dens, 1.0)
    return q0 - (_abs_cdf(q0, mean, std, skew, exk) - p) / sg(dens)


def folded_mean(mean: ArrayLike, var: ArrayLike) -> Array:
    """E|X| for X ~ N(mean, var): std sqrt(2/pi) exp(-mu^2/2s^2) + mu (1 - 2 Phi(-mu/s))."""
    mean = jnp.asarray(mean)
    std = jnp.sqrt(jnp.maximum(var, jnp.finfo(mean.dtype).tiny))
    r = mean / std
    return (std * jnp.sqrt(2.0 / jnp.pi) * jnp.exp(-0.5 * r * r)
            + mean * (1.0 - 2.0 * jax.scipy.special.ndtr(-r)))


def soft_max(values: ArrayLike, tau: ArrayLike = SOFT_MAX_TAU) -> Array:
    """Soft maximum of every entry, tau log sum exp(values / tau): an upper bound of the
    maximum within tau log(n_entries), smooth for gradients (unit of ``values``; tau the same)."""
    return tau * jax.nn.logsumexp(jnp.asarray(values) / tau)


class DrawSummary(NamedTuple):
    """Per-entry statistics over the draws (numpy; each the shape of the values less the draw
    axis).

    Attributes:
      mean: mean over the draws. quantile: the :data:`QUANTILE` (or given) quantile.
      worst: the largest value (non-finite values count as largest). worst_index: its draw.
    """

    mean: np.ndarray
    quantile: np.ndarray
    worst: np.ndarray
    worst_index: np.ndarray


def summarize_draws(values: ArrayLike, axis: int = 0, quantile: float = QUANTILE) -> DrawSummary:
    """Mean, quantile and worst draw of ``values`` over the draw ``axis`` (numpy, for reports:
    Tables 5-7's worst case, mean and p95; the RMSD summaries of ``jifem robustness --model``).

    Args:
      values: (..., n_draws, ...) e.g. absolute errors (n_draws, 6) or RMSD (n_loads, n_draws,
        3), mm or rad.
      axis: the draw axis. quantile: in (0, 1).

    Returns:
      :class:`DrawSummary`.
    """
    v = np.asarray(values, float)
    idx = np.argmax(np.where(np.isfinite(v), v, np.inf), axis=axis)
    worst = np.take_along_axis(v, np.expand_dims(idx, axis), axis=axis).squeeze(axis)
    return DrawSummary(mean=v.mean(axis=axis), quantile=np.quantile(v, quantile, axis=axis),
                       worst=worst, worst_index=idx)
