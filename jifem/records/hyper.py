"""Hyperparameters of a record by maximising its marginal likelihood with gradients (optax).

The log-likelihood log p(record | q, g) is the filter's, of the per-sample fits z_t = P_t eps_t
that it observes (:mod:`jifem.records.statespace`; on an over-determined layout the residuals
eps_t - A z_t are not in it) (:func:`log_likelihood`, the parallel
scan, differentiable end to end); :func:`fit_hyper` runs Adam on minus it per reading, from
:class:`~jifem.records.statespace.Hyper`'s defaults. ``fit_noise=False`` keeps the model's noise
level (g = 1) and fits the process noise q alone; with True the noise level is fitted too (a
record whose noise is unknown).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import optax

from jifem import names
from jifem._typing import Array, ArrayLike
from jifem.records.kalman import run_record
from jifem.records.statespace import Hyper, Patterns, RecordModel, noise_variances, state_space

__all__ = ["log_likelihood", "fit_hyper", "fit_method"]


def log_likelihood(hyper: Hyper, model: RecordModel, strains: ArrayLike, prior: str = names.DEFAULT_PRIOR,
                   block: int | None = None, patterns: Patterns | None = None,
                   method: str | None = None) -> Array:
    """() log p(z | hyper): the filter's marginal likelihood of the per-sample fits z_t = P_t eps_t
    (pure jnp; grad in ``hyper``).

    Args:
      hyper: :class:`~jifem.records.statespace.Hyper`. model: the record model.
      strains: (T, n_sites) readings, mm/mm (NaN: missing). prior: "rw" or "irw".
      block: samples per block of the filter (None: one).
      patterns: the record's :func:`~jifem.records.statespace.record_patterns` (None: every
        reading present).
      method: the filter's scan, "sequential" or "parallel" (None: :func:`fit_method`).
    """
    R = noise_variances(model, strains, hyper.log_noise)
    ss = state_space(model, R, hyper, prior, patterns)
    return run_record(ss, strains, R, smooth=False, method=method or fit_method(),
                      block=block).loglik


def fit_method() -> str:
    """The scan of the likelihood's filter: "sequential" on the CPU, "parallel" on an
    accelerator. The fit's 150 gradient steps through the parallel scan on 2 CPU cores ran
    about 8x longer than through the sequential one (120 samples of the cantilever: the fit's
    run 26 s against 3.3 s; ``jifem sense --smooth`` 72 s against 21 s); the two agree to
    rounding (docs/records.md)."""
    return "sequential" if jax.default_backend() == "cpu" else "parallel"


@functools.partial(jax.jit, static_argnames=("prior", "fit_noise", "steps", "block"))
def fit_hyper(model: RecordModel, strains: ArrayLike, prior: str = names.DEFAULT_PRIOR, *,
              fit_noise: bool = False, steps: int = 150, learning_rate: float = 0.1,
              block: int | None = None, init: Hyper | None = None,
              patterns: Patterns | None = None) -> tuple[Hyper, Array]:
    """The hyperparameters that maximise the record's marginal likelihood (Adam, ``steps``).

    Args:
      model: :class:`~jifem.records.statespace.RecordModel`.
      strains: (T, n_sites) readings, mm/mm (a few thousand samples are plenty: a long record
        can pass a stretch of itself).
      prior: "rw" or "irw". fit_noise: fit the noise level g as well (else g = 1).
      steps: Adam steps. learning_rate: on the log-parameters. block: of the filter.
      init: the starting point (default :class:`Hyper`'s defaults).
      patterns: the record's patterns of missing readings (None: every reading present).

    Returns:
      (hyper, loglik): the fitted :class:`Hyper` and its () log-likelihood.
    """
    y = jnp.asarray(strains)
    n_obs = jnp.maximum(jnp.sum(jnp.isfinite(y)), 1)
    h0 = Hyper() if init is None else init
    theta0 = jnp.asarray([h0.log_q, h0.log_noise], y.dtype)

    def loss(theta):
        log_noise = theta[1] if fit_noise else jnp.asarray(h0.log_noise, y.dtype)
        h = Hyper(log_q=theta[0], log_noise=log_noise)
        return -log_likelihood(h, model, y, prior, block, patterns) / n_obs

    opt = optax.adam(learning_rate)

    def step(carry, _):
        theta, state = carry
        g = jax.grad(loss)(theta)
        upd, state = opt.update(g, state, theta)
        return (optax.apply_updates(theta, upd), state), None

    (theta, _), _ = jax.lax.scan(step, (theta0, opt.init(theta0)), None, length=steps)
    log_noise = theta[1] if fit_noise else jnp.asarray(h0.log_noise, y.dtype)
    h = Hyper(log_q=theta[0], log_noise=log_noise)
    return h, log_likelihood(h, model, y, prior, block, patterns)
