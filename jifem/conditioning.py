"""Placement criteria on the sensor-to-parameter map A: functions of A alone (docs/placement.md).

Every criterion is a pure function of A (..., m, n) that works under jit, vmap and grad:

- :func:`eig_gap`: the paper's criterion (eq. 24), min over j != k of |lambda_j - lambda_k| of the
  square A, in the paper's convention (mm, rows in sensor order). Larger is "better". It changes
  with the order of the rows and with the unit of length, and it is blind to one eigenvalue near
  zero, so its optima can be badly conditioned: documented, tested, not hidden.
- On the column-scaled A D (unit-norm columns: dimensionless, order-free): :func:`cond`
  (smaller is better), :func:`sigma_min` (larger), :func:`logdet` = log det((AD)^T AD) (larger,
  D-optimal).
- On the Fisher information F = W^T W of a whitened map W (:func:`fisher_information`; the
  registry passes W = A S^-1 / sigma, parameters in units of the strain they cause, sigma the
  grating noise): :func:`fisher_d` = log det F (D-optimal, larger), :func:`fisher_a` =
  tr F^-1 (A-optimal, smaller), :func:`fisher_e` = lambda_min(F) (E-optimal, larger), and
  :func:`soft_fisher_e` = tr(F^-q)^(-1/q) (a smooth lower bound of it).
- Smoothed variants for gradient refinement: :func:`soft_gap` (soft-min of smoothed pairwise
  gaps), :func:`soft_log_cond`, :func:`soft_sigma_min` (power-trace bounds, differentiable
  wherever A has full rank, also at repeated singular values), and :func:`logdet` (already smooth).

A criterion returns NaN where its value cannot be trusted (e.g. an eigenvalue iteration that did
not converge); the search treats NaN as the worst value.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jifem import eig
from jifem._typing import Array, ArrayLike
from jifem.section_fits import column_scales

__all__ = ["EIG_METHODS", "default_eig_method", "eigenvalues", "eig_gap", "soft_gap", "scaled",
           "singular_values", "cond", "cond_raw", "sigma_min", "logdet", "soft_log_cond",
           "fisher_information", "fisher_d", "fisher_a", "fisher_e", "soft_fisher_e",
           "soft_sigma_min"]

#: Eigenvalue back ends for the gap (one list, :data:`jifem.eig.METHODS`): "lapack"
#: (jnp.linalg.eigvals, a host call per matrix) or "kernel" (jifem.eig, batched plain-jnp QR with a
#: convergence flag).
EIG_METHODS = eig.METHODS


def default_eig_method() -> str:
    """The eigenvalue back end chosen by measurement for the current JAX backend.

    On CPU, LAPACK's geev is faster than the plain-jnp kernel at the swarm's batch sizes and
    compiles in seconds instead of tens of seconds (benchmarks/README.md), so "lapack". On an
    accelerator geev runs on the host, and the kernel keeps the whole search on the device, so
    "kernel".
    """
    return "lapack" if jax.default_backend() == "cpu" else "kernel"


def eigenvalues(A: ArrayLike, method: str | None = None) -> tuple[Array, Array]:
    """Complex eigenvalues of square real A (..., m, m) and a per-matrix trust flag (...,).

    Args:
      A: (..., m, m) real matrices.
      method: "lapack", "kernel" or None for :func:`default_eig_method`.

    Raises:
      ValueError: if A is not square or the method is unknown.
    """
    method = default_eig_method() if method is None else method
    A = jnp.asarray(A)
    if A.shape[-1] != A.shape[-2]:
        raise ValueError(f"the eigenvalue gap needs a square A (as many gratings as parameters), "
                         f"got shape {A.shape}")
    return eig.eigvals(A, method=method)


def eig_gap(A: ArrayLike, method: str | None = None) -> Array:
    """The paper's criterion f(A) = min_{j != k} |lambda_j - lambda_k| (eq. 24); maximise.

    Args:
      A: (..., m, m) square sensor map in the paper's convention (mm, sensor order).
      method: eigenvalue back end, one of EIG_METHODS.

    Returns:
      (...,) the gap; NaN where the eigenvalues could not be trusted.

    References:
      Zhao et al. 2018, eq. 24; Huh and Stein (eigenvalue spread).
    """
    w, ok = eigenvalues(A, method)
    return jnp.where(ok, eig.min_gap(w), jnp.nan)


def soft_gap(A: ArrayLike, tau: float = 0.1, delta: float = 1e-6, method: str | None = None) -> Array:
    """Smoothed gap: -tau log sum exp(-sqrt(|lambda_j - lambda_k|^2 + delta^2) / tau).

    A lower bound of :func:`eig_gap` within tau log(m (m-1)/2) of it, with gradients where the
    eigenvalues are distinct (and a smooth |.|, so |lambda_j - lambda_k| = 0 is not a kink).
    """
    w, ok = eigenvalues(A, method)
    g = jnp.sqrt(eig.pair_sq_distances(w) + delta**2)
    val = -tau * jax.nn.logsumexp(-g / tau, axis=-1)
    return jnp.where(ok, val, jnp.nan)


def scaled(A: ArrayLike) -> Array:
    """A D: columns scaled to unit 2-norm (removes the unit of length and the parameter scale)."""
    A = jnp.asarray(A)
    return A * column_scales(A)[..., None, :]


def singular_values(A: ArrayLike) -> Array:
    """Singular values of the column-scaled A, descending; (..., n)."""
    return jnp.linalg.svd(scaled(A), compute_uv=False)


def cond(A: ArrayLike) -> Array:
    """2-norm condition number of the column-scaled A (order- and unit-free); minimise."""
    s = singular_values(A)
    return jnp.where(s[..., -1] > 0, s[..., 0] / jnp.where(s[..., -1] > 0, s[..., -1], 1.0), jnp.inf)


def cond_raw(A: ArrayLike) -> Array:
    """2-norm condition number of A as it stands (the paper's mm convention)."""
    s = jnp.linalg.svd(jnp.asarray(A), compute_uv=False)
    return jnp.where(s[..., -1] > 0, s[..., 0] / jnp.where(s[..., -1] > 0, s[..., -1], 1.0), jnp.inf)


def sigma_min(A: ArrayLike) -> Array:
    """Smallest singular value of the column-scaled A (in (0, 1]); maximise."""
    return singular_values(A)[..., -1]


def _gram(A: ArrayLike) -> Array:
    B = scaled(A)
    return jnp.einsum("...ip,...iq->...pq", B, B)


def logdet(A: ArrayLike) -> Array:
    """log det((AD)^T (AD)), the D-optimal criterion (<= 0, 0 for orthogonal columns); maximise.

    Smooth wherever A has full rank; -inf at a singular layout.
    """
    return _logdet_pd(_gram(A))


def _logdet_pd(M: Array) -> Array:
    """log det M of a symmetric M, -inf where M is not positive definite."""
    sign, ld = jnp.linalg.slogdet(M)
    return jnp.where(sign > 0, ld, -jnp.inf)


def _log_trace_power(M: Array, q: int) -> Array:
    """log tr(M^q) for symmetric positive definite M, by repeated squaring, scaled for range."""
    n = M.shape[-1]
    scale = jnp.trace(M, axis1=-2, axis2=-1)[..., None, None] / n
    P = M / scale
    out = jnp.broadcast_to(jnp.eye(n, dtype=M.dtype), M.shape)
    base, e = P, q
    while e:
        if e & 1:
            out = out @ base
        base = base @ base
        e >>= 1
    return jnp.log(jnp.trace(out, axis1=-2, axis2=-1)) + q * jnp.log(scale[..., 0, 0])


def _gram_and_inverse(A: ArrayLike) -> tuple[Array, Array, Array]:
    """(sign of det M, M or I where singular, symmetrised M^-1) for M = (AD)^T AD."""
    return _safe_inverse(_gram(A))


def _safe_inverse(M: Array) -> tuple[Array, Array, Array]:
    """(sign of det M, M or I where singular, symmetrised M^-1) of a symmetric M."""
    sign, _ = jnp.linalg.slogdet(M)
    safe = jnp.where((sign > 0)[..., None, None], M, jnp.eye(M.shape[-1], dtype=M.dtype))
    Minv = jnp.linalg.inv(safe)
    return sign, safe, 0.5 * (Minv + jnp.swapaxes(Minv, -1, -2))


def soft_log_cond(A: ArrayLike, q: int = 8) -> Array:
    """Smooth upper bound of log cond(AD): (log tr(M^q) + log tr(M^-q)) / (2 q), M = (AD)^T AD.

    Exact as q -> inf; at q = 8 it overestimates log cond by at most log(n) / 8. Differentiable
    wherever A has full rank, including at repeated singular values. NaN-free: +inf if singular.
    """
    sign, safe, Minv = _gram_and_inverse(A)
    val = (_log_trace_power(safe, q) + _log_trace_power(Minv, q)) / (2 * q)
    return jnp.where(sign > 0, val, jnp.inf)


def soft_sigma_min(A: ArrayLike, q: int = 8) -> Array:
    """Smooth lower bound of sigma_min(AD): tr(M^-q)^(-1/(2q)); 0 at a singular layout."""
    sign, safe, Minv = _gram_and_inverse(A)
    return jnp.where(sign > 0, jnp.exp(-_log_trace_power(Minv, q) / (2 * q)), 0.0)


def fisher_information(W: ArrayLike) -> Array:
    """F = W^T W (..., n, n): the Fisher information of the parameters q of readings
    W q + noise with unit-variance independent noise (W: the map divided by the noise std)."""
    W = jnp.asarray(W)
    F = jnp.swapaxes(W, -1, -2) @ W
    return 0.5 * (F + jnp.swapaxes(F, -1, -2))


def fisher_d(W: ArrayLike) -> Array:
    """log det F, F = W^T W (D-optimal: the log volume of the information ellipsoid; maximise).
    -inf where F is singular."""
    return _logdet_pd(fisher_information(W))


def _fisher_inverse(W: ArrayLike) -> tuple[Array, Array]:
    """(whether F = W^T W is positive definite, F^-1 or I where it is not)."""
    sign, _, Finv = _safe_inverse(fisher_information(W))
    return sign > 0, Finv


def fisher_a(W: ArrayLike) -> Array:
    """tr F^-1, F = W^T W (A-optimal: the sum of the parameters' variances, the Cramer-Rao
    bound of an unbiased fit; minimise). +inf where F is singular."""
    ok, Finv = _fisher_inverse(W)
    return jnp.where(ok, jnp.trace(Finv, axis1=-2, axis2=-1), jnp.inf)


def fisher_e(W: ArrayLike) -> Array:
    """lambda_min(F), F = W^T W (E-optimal: the information of the worst-determined parameter
    combination, whose std is lambda_min^-1/2; maximise). 0 where F is singular."""
    return jnp.maximum(jnp.linalg.eigvalsh(fisher_information(W))[..., 0], 0.0)


def soft_fisher_e(W: ArrayLike, q: int = 8) -> Array:
    """Smooth lower bound of :func:`fisher_e`: tr(F^-q)^(-1/q) (within a factor n^(1/q));
    0 where F is singular; differentiable at repeated eigenvalues."""
    ok, Finv = _fisher_inverse(W)
    return jnp.where(ok, jnp.exp(-_log_trace_power(Finv, q) / q), 0.0)
