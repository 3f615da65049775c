"""The uncertainty of a record's shape in two parts, and the one call that smooths a record.

- random: the posterior std of the filter or smoother (:mod:`jifem.records.kalman`): the strain
  noise that changes every sample, which smoothing reduces (per-sample iFEM: the "noise" std of
  :func:`jifem.uncertainty.measured.measured_std`).
- systematic: the installation's error, fixed once the gratings are glued: misplacement (and
  gauge-factor error and common drift where the perturbation model has them). It is the same at
  every sample for a given installation, so averaging does not remove it; the smoother passes
  such slow errors through unchanged, and its std is the per-sample error model's with the noise
  switched off, evaluated at the smoothed strains A x (first order:
  :func:`jifem.uncertainty.measured.measured_std`).

The first-order systematic std misses the second-order mean of the misplacement's error and the
member form's own error against the frame; :func:`systematic_scale` measures the factor on it
that the forward model's installations need (design stage), passed as ``scale``.

A band combines them: std = sqrt(random^2 + systematic^2) (``uncertainty="full"``), or is the
random part alone (``"noise"``). Over installations (misplacement drawn once per record) the
combined 95 % band should cover the truth in 95 % of the samples; within one record it covers
all or nothing of a slow bias, which is why the parts are reported apart.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jifem import names
from jifem._typing import Array, ArrayLike
from jifem.records.hyper import fit_hyper
from jifem.records.kalman import check_method, run_record
from jifem.records.statespace import (Hyper, Patterns, RecordModel, check_prior, noise_variances,
                                      state_space)
from jifem.uncertainty.measured import check_uncertainty, measured_std
from jifem.uncertainty.perturbation import Perturbation

__all__ = ["FIT_SAMPLES", "RecordShape", "systematic_std", "systematic_scale", "per_sample_shape",
           "record_shape"]

#: Samples of a record (its start) that the hyperparameter fit reads by default.
FIT_SAMPLES = 4000


class RecordShape(NamedTuple):
    """Shape of every sample with its uncertainty split.

    Attributes:
      mean: (T, n_out) outputs (nodes, then points), mm and rad.
      random_std: (T, n_out) the noise part. systematic_std: (T, n_out) the installation's part
        (0 for ``uncertainty="noise"``). std: (T, n_out) the band's std, both combined.
      hyper: the :class:`~jifem.records.statespace.Hyper` used. loglik: () its log-likelihood
        (NaN for per-sample iFEM).
    """

    mean: Array
    random_std: Array
    systematic_std: Array
    std: Array
    hyper: Hyper
    loglik: Array


def systematic_std(G: ArrayLike, K: ArrayLike, strains: ArrayLike, widths: ArrayLike,
                   perturbation: Perturbation) -> Array:
    """(T, n_out) std of the installation's error: misplacement (and gauge, drift), no noise.

    Args:
      G: (n_out, n_sites) operator. K: (n_sites, 3, n_sites)
        (:func:`jifem.uncertainty.measured.strain_jacobian_map`).
      strains: (T, n_sites) noise-free strain estimates (the smoothed A x), mm/mm.
      widths: (n_sites, 3) misplacement half-widths. perturbation: the model.
    """
    quiet = perturbation._replace(noise_3sigma=jnp.zeros_like(
        jnp.asarray(perturbation.noise_3sigma, jnp.result_type(float))))
    return measured_std(G, K, strains, widths, quiet, "full")


def systematic_scale(G: ArrayLike, K: ArrayLike, strains: ArrayLike, errors: ArrayLike,
                     widths: ArrayLike, perturbation: Perturbation) -> Array:
    """(n_out,) kappa: the factor on :func:`systematic_std` that the forward model's own
    installations call for (the band's model part, measured at the design stage).

    The first-order std leaves out what the forward model knows: the second-order mean of the
    misplacement's error (a grating turned by d theta reads cos(d theta) of its strain) and the
    error of the member form against the frame's strain field (e.g. a rib's kink in the bending
    moment). Draw installations of the forward model (misplacement, no noise; the model file's
    load case), reconstruct each with the nominal operator, and compare its error to the
    first-order std at its strains: kappa_k = sqrt(max(1, sum_n e_nk^2 / sum_n s_nk^2)), 1
    where the std is 0 (held dofs). The band's systematic part is then kappa times the
    first-order one: the first-order variance plus a discrepancy (kappa^2 - 1) s^2, which is a
    variance and so never negative (where the first-order std's RMS already exceeds the
    error's, as on the paper's cantilever, the first-order band stands: 0.97 and 0.95 there
    would have narrowed w's band to 92.5 % coverage, docs/records.md).

    Args:
      G: (n_out, n_sites) operator rows of the outputs. K: the strain Jacobian map.
      strains: (N, n_sites) noise-free strains of N drawn installations, mm/mm.
      errors: (N, n_out) their reconstruction errors G eps - truth, mm and rad.
      widths: (n_sites, 3) misplacement half-widths. perturbation: the model.
    """
    s = systematic_std(G, K, strains, widths, perturbation)
    num = jnp.sum(jnp.asarray(errors) ** 2, axis=0)
    den = jnp.sum(s * s, axis=0)
    return jnp.where(den > 0, jnp.sqrt(jnp.maximum(num / jnp.where(den > 0, den, 1.0), 1.0)),
                     1.0)


def _combine(mean, rnd, sysd, uncertainty, hyper, loglik, scale=1.0):
    sysd = sysd * jnp.asarray(scale, sysd.dtype)
    if uncertainty == "noise":
        sysd = jnp.zeros_like(rnd)
    return RecordShape(mean=mean, random_std=rnd, systematic_std=sysd,
                       std=jnp.sqrt(rnd * rnd + sysd * sysd), hyper=hyper, loglik=loglik)


def per_sample_shape(G: ArrayLike, K: ArrayLike, strains: ArrayLike, widths: ArrayLike,
                     perturbation: Perturbation, uncertainty: str = "full",
                     scale: ArrayLike = 1.0) -> RecordShape:
    """Per-sample iFEM (u = G eps) with the same split: the baseline a record is compared to.
    strains (T, n_sites) readings, mm/mm; widths (n_sites, 3) the misplacement's half-widths
    (mm, rad, rad); G, K, perturbation and scale as :func:`record_shape`'s."""
    check_uncertainty(uncertainty)
    eps = jnp.asarray(strains)
    rnd = measured_std(G, K, eps, widths, perturbation, "noise")
    sysd = systematic_std(G, K, eps, widths, perturbation)
    return _combine(eps @ jnp.asarray(G).T, rnd, sysd, uncertainty, Hyper(),
                    jnp.asarray(jnp.nan, eps.dtype), scale)


def record_shape(model: RecordModel, G: ArrayLike, K: ArrayLike, strains: ArrayLike,
                 widths: ArrayLike, perturbation: Perturbation, *, smooth: bool = True,
                 prior: str = names.DEFAULT_PRIOR, method: str = "parallel", block: int | None = 4096,
                 hyper: Hyper | None = None, fit_noise: bool = False,
                 fit_samples: int = FIT_SAMPLES, uncertainty: str = "full",
                 patterns: Patterns | None = None, scale: ArrayLike = 1.0) -> RecordShape:
    """Smooth (or filter) a record and split its uncertainty (the Python API of
    ``jifem sense --smooth``/``--filter``).

    Args:
      model: :class:`~jifem.records.statespace.RecordModel` (its noise level is the
        perturbation's). G: (n_out, n_sites) the operator (``model.M = G A``).
      K: (n_sites, 3, n_sites) the strain Jacobian map. widths: (n_sites, 3) half-widths.
      strains: (T, n_sites) readings, mm/mm (NaN: missing).
      perturbation: the perturbation model (misplacement, noise, gauge, drift).
      smooth: smoother (True) or on-line filter (False). prior: "rw" or "irw".
      method: "parallel" or "sequential". block: samples per block (None: one block).
      hyper: fixed hyperparameters; None fits them on the first ``fit_samples`` samples
        (:func:`jifem.records.hyper.fit_hyper`, the noise level too if ``fit_noise``).
      uncertainty: "full" (both parts) or "noise" (the random part alone).
      patterns: the fits of the record's patterns of missing readings
        (:func:`~jifem.records.statespace.record_patterns`); None: every reading present.
      scale: () or (n_out,) factor on the systematic part (:func:`systematic_scale`; 1: the
        first-order error model alone).

    Returns:
      :class:`RecordShape`.

    Raises:
      ValueError: an unknown prior, method or uncertainty; missing readings (NaN) without
        ``patterns``.
    """
    check_prior(prior)
    check_method(method)
    check_uncertainty(uncertainty)
    y = jnp.asarray(strains)
    if patterns is None and not bool(jnp.all(jnp.isfinite(y))):
        raise ValueError("record_shape: the record has missing readings (NaN); pass "
                         "patterns=jifem.records.record_patterns(basis, strains)")
    if hyper is None:
        n_fit = int(min(fit_samples, y.shape[0]))
        hyper, _ = fit_hyper(model, y[:n_fit], prior, fit_noise=fit_noise,
                             block=None if block is None else int(min(block, n_fit)),
                             patterns=patterns)
    R = noise_variances(model, y, hyper.log_noise)
    ss = state_space(model, R, hyper, prior, patterns)
    post = run_record(ss, y, R, smooth=smooth, method=method, block=block)
    eps_hat = post.mean[:, :model.A.shape[1]] @ model.A.T
    rnd = jnp.sqrt(jnp.maximum(post.out_var, 0.0))
    sysd = systematic_std(G, K, eps_hat, widths, perturbation)
    return _combine(post.out_mean, rnd, sysd, uncertainty, hyper, post.loglik, scale)
