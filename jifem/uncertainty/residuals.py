"""Faulty readings: a residual test per sample where a section has more gratings than parameters.

A section (fit block, :mod:`jifem.inverse.patterns`) with n_g gratings and n_p parameters fits
A p = eps; what the fit cannot explain is the residual r = (I - A P) eps, whose k = n_g - n_p
coordinates z = N^T eps (N: orthonormal basis of the left null space of A, N^T A = 0) do not
depend on the parameters at all. For an ``"end"`` member of more than 8 gratings A is taken in
the ``"distributed"`` form, which contains the end form (:attr:`jifem.inverse.patterns.PatternBasis.A_check`): a
uniform load along the member bends the end form's fit but is no fault (k = n_g - 8 there). Under the perturbation model the readings are eps_i + delta_i,
delta_i independent with variance v_i (misplacement and noise; the analytic error model's
:func:`jifem.uncertainty.moments.reading_moments`, first order, from the sample's own fitted
strains as in :mod:`jifem.uncertainty.measured`) plus a common drift T, so

    S = Cov(z) = N^T (diag(v) + T^2 1 1^T) N,     stat = z^T S^-1 z  ~  chi-square(k)

when the section's form holds and the gratings read what they should. A grating j reading
eps_j + b (an offset, a debond's fraction) adds b N^T e_j to z. The grating whose exclusion
explains the residual best is the one of the largest |w_j|, w_j = a_j^T S^-1 z / sqrt(a_j^T S^-1
a_j), a_j = N^T e_j (Baarda's w-test; stat - w_j^2 is the statistic without grating j, a
chi-square(k - 1)). A sample is flagged when a section's p-value P(chi2_k > stat) is below
alpha / (number of sections tested) (Bonferroni: at most alpha false alarms per sample).

Everything here is numpy over a batch of samples; the small k x k solves are per sample (the
check needs the sample's own variances), the operators per pattern are the cache's.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import jax.scipy.special as jsp
import numpy as np

from jifem._typing import ArrayLike
from jifem.inverse.patterns import PatternBasis, jacobian_map
from jifem.uncertainty import moments as error_model
from jifem.uncertainty.perturbation import Perturbation

__all__ = ["ALPHA", "TESTS", "ResidualCheck", "null_basis", "chi2_sf", "site_jacobians",
           "reading_variances",
           "residual_check", "record_w"]

#: Default false-alarm rate per sample of :func:`residual_check`.
ALPHA = 0.05
#: What flags a sample in :func:`residual_check`: the largest w-statistic or the omnibus chi2.
TESTS = ("w", "chi2")


class ResidualCheck(NamedTuple):
    """The residual test of a batch of samples (:func:`residual_check`).

    Attributes:
      stat: (n, n_blocks) the statistic z^T S^-1 z per section (NaN: no spare reading).
      dof: (n_blocks,) its degrees of freedom k = n_g - n_p (0: not tested).
      p: (n, n_blocks) P(chi2_k > stat) (NaN where not tested).
      fault: (n,) bool, some section's p below alpha / (sections tested).
      tested: (n,) bool, at least one section had spare readings.
      suspect: (n,) int, the grating of the largest |w| in the section of smallest p (-1 where
        nothing was tested).
      w: (n, n_sites) w-statistic of each grating (NaN outside tested sections).
      p_min: (n,) the smallest p (NaN where nothing was tested).
      info: (n, n_sites) a_j^T S^-1 a_j, the information of an offset on grating j, (mm/mm)^-2
        (NaN outside tested sections): w_j sqrt(info_j) / info_j is the offset's estimate and
        1 / sqrt(info_j) its standard error, so a record's samples combine (:func:`record_w`).
    """

    stat: np.ndarray
    dof: np.ndarray
    p: np.ndarray
    fault: np.ndarray
    tested: np.ndarray
    suspect: np.ndarray
    w: np.ndarray
    p_min: np.ndarray
    info: np.ndarray | None = None


def null_basis(A: ArrayLike) -> np.ndarray:
    """(n_g, n_g - rank) orthonormal basis of the left null space of A (n_g, n_p): N^T A = 0.
    The columns of A are scaled to unit norm first (the basis does not depend on their units)."""
    A = np.asarray(A, float)
    norms = np.linalg.norm(A, axis=0)
    B = A / np.where(norms > 0, norms, 1.0)
    u, s, _ = np.linalg.svd(B, full_matrices=True)
    rank = int(np.sum(s > s[0] * np.finfo(float).eps * max(B.shape))) if s.size else 0
    return u[:, rank:]


def chi2_sf(stat: ArrayLike, dof: ArrayLike) -> np.ndarray:
    """P(chi-square(dof) > stat), the survival function (regularised upper gamma)."""
    stat = np.asarray(stat, float)
    dof = np.broadcast_to(np.asarray(dof, float), stat.shape)
    ok = np.isfinite(stat) & (dof > 0)
    p = np.asarray(jsp.gammaincc(jnp.asarray(np.where(ok, dof, 1.0) / 2.0),
                                 jnp.asarray(np.where(ok, np.maximum(stat, 0.0), 0.0) / 2.0)))
    return np.where(ok, p, np.nan)


def site_jacobians(pb: PatternBasis, P: ArrayLike, eps: ArrayLike):
    """(n, n_sites, 3) J: d/d(x, theta, beta) of each grating's strain in each sample, from the
    sample's own fitted strain field (the fit ``P``, :func:`jifem.inverse.patterns.jacobian_map`;
    1/mm, 1/rad, 1/rad times mm/mm): what a misplacement of the grating does to its reading, to
    first order. ``eps`` (n, n_sites) strains, mm/mm. jnp."""
    eps = jnp.asarray(eps)
    K = jnp.asarray(jacobian_map(pb, P), eps.dtype)
    return jnp.einsum("ikj,...j->...ik", K, eps)


def reading_variances(pb: PatternBasis, P: ArrayLike, eps: ArrayLike, widths: ArrayLike,
                      perturbation: Perturbation) -> np.ndarray:
    """(n, n_sites) variance of each reading under the perturbation model, first order, from
    the sample's own fit ``P`` (the pattern's, :attr:`~jifem.inverse.patterns.PatternOperator.P`):
    v_i = J_i S_d J_i^T (1 + sigma_n^2) + eps_i^2 (sigma_n^2 + sigma_g^2), J = K eps
    (:func:`site_jacobians`), as :func:`jifem.uncertainty.measured.measured_std`:
    ``eps`` (n, n_sites) strains, mm/mm; ``widths`` (n_sites, 3) half-widths, mm, rad, rad; the
    variances in (mm/mm)^2."""
    eps = jnp.asarray(eps)
    J = site_jacobians(pb, P, eps)
    sens = error_model.SiteSensitivity(eps=eps, jac=J, hess=jnp.zeros(J.shape + (3,), eps.dtype))
    v, _, _ = error_model.reading_moments(sens, widths, perturbation, 1)
    return np.asarray(v)


def residual_check(pb: PatternBasis, eps: ArrayLike, v: ArrayLike, alpha: float = ALPHA,
                   missing: ArrayLike | None = None, temperature_sigma: float = 0.0,
                   test: str = "w") -> ResidualCheck:
    """The residual test of samples that share one pattern of missing gratings.

    Args:
      pb: the layout's :class:`~jifem.inverse.patterns.PatternBasis`.
      eps: (n, n_sites) strains, mm/mm (missing cells: any finite value, they are left out).
      v: (n, n_sites) reading variances, (mm/mm)^2 (:func:`reading_variances`).
      alpha: false-alarm rate per sample, in (0, 1).
      missing: (n_sites,) bool, the pattern's gratings not read (default none).
      temperature_sigma: the common apparent strain T, mm/mm.
      test: what flags a sample: ``"w"`` (default) the largest |w_j| over every tested grating,
        each N(0, 1) without a fault, p = min(1, n_tested 2 P(N(0, 1) > max |w|)) (Bonferroni;
        the most powerful against one faulty grating), or ``"chi2"`` the omnibus statistic of
        each section, p = P(chi2_k > stat), flagged below alpha / (sections tested) (against
        any pattern of errors). Both are computed; ``p_min`` and ``fault`` follow ``test``.

    Returns:
      :class:`ResidualCheck`.

    Raises:
      ValueError: alpha outside (0, 1), an unknown test.
    """
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"the false-alarm rate alpha must lie in (0, 1), got {alpha}")
    if test not in TESTS:
        raise ValueError(f"unknown residual test {test!r}; choose from {TESTS}")
    eps, v = np.asarray(eps, float), np.asarray(v, float)
    n, n_sites = eps.shape
    missing = np.zeros(n_sites, bool) if missing is None else np.asarray(missing, bool)
    nb = len(pb.blocks)
    stat, p = np.full((n, nb), np.nan), np.full((n, nb), np.nan)
    dof = np.zeros(nb, int)
    w = np.full((n, n_sites), np.nan)
    info = np.full((n, n_sites), np.nan)
    for b, blk in enumerate(pb.blocks):
        g = blk.sites[~missing[blk.sites]]
        A = pb.A_check[b] if pb.A_check else blk.A
        if g.size <= A.shape[1]:
            continue
        N = null_basis(A[~missing[blk.sites]])  # (n_g, k)
        k = N.shape[1]
        if k == 0:
            continue
        dof[b] = k
        z = eps[:, g] @ N  # (n, k)
        S = np.einsum("gi,ng,gj->nij", N, v[:, g], N)
        if temperature_sigma:
            t = N.sum(axis=0)
            S = S + temperature_sigma ** 2 * t[:, None] * t[None, :]
        S = S + np.eye(k) * (np.finfo(float).tiny + 1e-12 * np.trace(S, axis1=1, axis2=2)
                             [:, None, None] / k)
        y = np.linalg.solve(S, z[..., None])[..., 0]  # S^-1 z
        stat[:, b] = np.einsum("nk,nk->n", z, y)
        SiN = np.linalg.solve(S, np.broadcast_to(N.T, (n, k, g.size)))  # S^-1 N^T (n, k, n_g)
        num = y @ N.T  # (n, n_g): a_j^T S^-1 z
        den = np.einsum("gk,nkg->ng", N, SiN)
        w[:, g] = num / np.sqrt(np.maximum(den, np.finfo(float).tiny))
        info[:, g] = den
    p = chi2_sf(stat, dof)
    n_tested = int(np.sum(dof > 0))
    tested = np.full(n, n_tested > 0)
    p_min = np.full(n, np.nan)
    suspect = np.full(n, -1)
    fault = np.zeros(n, bool)
    if n_tested and test == "w":
        aw = np.where(np.isnan(w), -1.0, np.abs(w))
        suspect = np.argmax(aw, axis=1)
        top = aw[np.arange(n), suspect]
        n_w = int(np.sum(np.isfinite(w[0]))) if n else 0
        p_one = np.asarray(jsp.erfc(jnp.asarray(top / np.sqrt(2.0))))  # 2 P(N(0,1) > |w|)
        p_min = np.minimum(1.0, n_w * p_one)
        fault = p_min < alpha
    elif n_tested:
        pm = np.where(np.isnan(p), np.inf, p)
        worst = np.argmin(pm, axis=1)
        p_min = pm[np.arange(n), worst]
        fault = p_min < alpha / n_tested
        for b, blk in enumerate(pb.blocks):
            rows = np.flatnonzero(worst == b)
            if rows.size and dof[b]:
                g = blk.sites[~missing[blk.sites]]
                suspect[rows] = g[np.argmax(np.abs(w[np.ix_(rows, g)]), axis=1)]
    return ResidualCheck(stat=stat, dof=dof, p=p, fault=fault, tested=tested, suspect=suspect,
                         w=w, p_min=p_min, info=info)


def record_w(check: ResidualCheck, scale: ArrayLike | None = None) -> np.ndarray:
    """(n_sites,) the w-statistic over a record of a fault of each grating that follows
    ``scale`` (T, n_sites) (default 1: an offset, the same in every sample; the readings
    themselves: a gain error, a fraction of the strain), from the :func:`residual_check` of the
    record's samples, each with its own covariance: W_j = sum_t s_tj w_tj sqrt(info_tj) /
    sqrt(sum_t s_tj^2 info_tj), the fault's generalised least-squares size over the samples
    over its standard error (samples independent). Of faults of one grating, the one of the
    largest |W| explains the record's residuals best (Baarda's choice over the record, by
    Cauchy-Schwarz in the test's metric the true one in expectation: where two gratings'
    residual directions nearly coincide, the record tells them apart where one sample cannot).
    A misplaced installation bends every sample alike, so W of a sound grating is not N(0, 1)
    over a long record: it names, it does not detect (the calibration's z-scores do,
    :func:`jifem.uncertainty.calibration.calibrate`). NaN outside tested sections."""
    info = np.where(np.isfinite(check.info), check.info, 0.0)
    s = np.ones_like(info) if scale is None else np.nan_to_num(np.asarray(scale, float))
    num = np.sum(s * np.where(np.isfinite(check.w), check.w, 0.0) * np.sqrt(info), axis=0)
    den = np.sum(s * s * info, axis=0)
    return np.where(den > 0, num / np.sqrt(np.where(den > 0, den, 1.0)), np.nan)
