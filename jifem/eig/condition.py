"""How many digits of an eigenvalue gap any float64 eigensolver can be trusted to.

A backward-stable solver (LAPACK xGEEV, or :func:`jifem.eig.eigvals`) returns the exact
eigenvalues of ``B + E`` with ``||E|| <= p(m) eps ||B||``, ``B`` the balanced matrix and ``p(m)`` a
modestly growing function of the size. To first order an eigenvalue then moves by
``p(m) eps ||B|| / s_i``, with ``s_i = |y_i^H x_i|`` for unit right and left eigenvectors (LAPACK
xGEEVX reports ``EPS * ABNRM / RCONDE(i)``, i.e. takes ``p = 1``; jifem takes ``p(m) = m``, because
the kernel and LAPACK were once seen 2.9 times further apart than the ``p = 1`` bound). Two such
solvers, or one solver on ``A`` and on ``A^T``, may differ in a gap by up to twice the bound, which
is why a fixed relative tolerance such as 1e-9 cannot be met on every layout: the jifem 8 x 8
layouts have eigenvalues from 1e-2 to 1e6, and their smallest gaps are of order 0.1.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.eig.balance import balanced_stack
from jifem.eig.eigvec import eigvecs

__all__ = ["balanced", "gap_error_bound"]


def balanced(a: ArrayLike, sweeps: int = 4) -> Array:
    """The matrix the kernel iterates on: isolation, then power-of-two balancing (exact similarity).

    Args:
      a: (..., m, m) real.
      sweeps: balancing passes (as in :func:`jifem.eig.eigvals`).

    Returns:
      (..., m, m), the same eigenvalues as ``a``.
    """
    a = jnp.asarray(a)
    m = a.shape[-1]
    at = jnp.moveaxis(a.reshape(-1, m, m), 0, -1)  # (m, m, n)
    return jnp.moveaxis(balanced_stack(at, sweeps), -1, 0).reshape(a.shape)


def gap_error_bound(a: ArrayLike, w: ArrayLike) -> Array:
    """First-order bound on the error of ``min_gap(w)`` for a backward-stable eigensolver.

    ``m eps ||B||_F (1 / s_j + 1 / s_k)`` for the closest pair ``(w_j, w_k)``, where ``B`` is the
    balanced ``a`` (:func:`balanced`) and ``s_i = |y_i^H x_i|`` comes from unit eigenvectors of
    ``B`` by inverse iteration. The result is in the units of ``a``. Divide by the gap for a
    relative bound; two correct solvers may differ by up to twice it, so where ``2 bound / gap``
    exceeds a tolerance their gaps need not agree to it (measured on 2 x 1e5 jifem layouts: the
    jifem kernel and LAPACK never differed by more than half this bound).

    Args:
      a: (..., m, m) real matrices, m >= 2.
      w: (..., m) their eigenvalues (from :func:`jifem.eig.eigvals` or LAPACK), converged.

    Returns:
      (...,) nonnegative; ``inf`` where an eigenvalue of the pair is (numerically) defective.

    Examples:
      >>> import jax.numpy as jnp
      >>> a = jnp.array([[1.0, 1.0], [-0.75, 3.0]])   # eigenvalues 1.5 and 2.5
      >>> w = jnp.array([1.5 + 0j, 2.5 + 0j])
      >>> round(float(gap_error_bound(a, w) / jnp.finfo(a.dtype).eps), 3)   # m = 2: sqrt(11.5625 * 65)
      27.415
    """
    a, w = jnp.asarray(a), jnp.asarray(w)
    m = a.shape[-1]
    if m < 2 or a.shape[-2] != m or w.shape[-1] != m:
        raise ValueError(f"gap_error_bound needs (..., m, m) matrices with m >= 2 and (..., m) "
                         f"eigenvalues, got {a.shape} and {w.shape}")  # fmt: skip
    if not jnp.issubdtype(w.dtype, jnp.complexfloating):
        w = w.astype(jnp.result_type(a.dtype, jnp.complex64))
    b = jax.lax.stop_gradient(balanced(a))
    j, k = np.triu_indices(m, 1)
    p = jnp.argmin(jnp.abs(w[..., j] - w[..., k]), axis=-1)
    pair = jnp.stack([jnp.asarray(j)[p], jnp.asarray(k)[p]], axis=-1)  # (..., 2)
    wp = jnp.take_along_axis(w, pair, axis=-1)
    x, y = eigvecs(b, wp)  # (..., m, 2), unit columns
    s = jnp.abs(jnp.sum(jnp.conj(y) * x, axis=-2))  # (..., 2)
    eps = jnp.finfo(b.dtype).eps
    nrm = jnp.sqrt(jnp.sum(b * b, axis=(-2, -1)))
    inv_s = jnp.where(s > 0, 1 / jnp.where(s > 0, s, 1), jnp.inf)
    return m * eps * nrm * jnp.sum(inv_s, axis=-1)  # p(m) = m
