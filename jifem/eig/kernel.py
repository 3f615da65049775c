"""Batched eigenvalues of small real non-symmetric matrices, in plain jnp (no LAPACK call).

The pipeline (each step vectorised across the batch, which sits on the last axis; the loops over
the static size m are unrolled in Python): isolation of decoupled eigenvalues and power-of-two
balancing (LAPACK xGEBAL), Householder Hessenberg reduction, then Francis implicit double-shift QR
in real arithmetic on all unreduced blocks at once (deflation by masks, LAPACK's deflation test,
its shifts and its exceptional shifts), with 2 x 2 blocks turned into complex pairs at the end.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array, ArrayLike
from jifem.eig.eigvec import eigvecs
from jifem.eig.qr import eig_soa
from jifem.names import EIG_METHODS as METHODS

__all__ = ["METHODS", "eigvals", "eigvals_lapack"]



def _budget(m: int, max_sweeps: int | None) -> tuple[int, int, int]:
    """(max_sweeps, first round, later rounds) for size m (measured on the jifem layouts)."""
    first = m + 2  # ~90 % of the 6 x 6 and 8 x 8 layouts are done by then
    total = max(first, 8 * m if max_sweeps is None else int(max_sweeps))
    return total, min(first, total), max(2, m // 2 + 1)


@functools.partial(jax.jit, static_argnums=(1, 2))
def _qr(a: Array, max_sweeps: int | None, chunk: int) -> tuple[Array, Array]:
    m = a.shape[-1]
    batch = a.shape[:-2]
    n = int(np.prod(batch, dtype=int))
    cdtype = jnp.result_type(a.dtype, jnp.complex64)
    if n == 0:
        return jnp.zeros((*batch, m), cdtype), jnp.zeros(batch, bool)
    if m == 1:
        return a[..., 0].astype(cdtype), jnp.isfinite(a[..., 0, 0])
    at = jnp.moveaxis(a.reshape(n, m, m), 0, -1)  # (m, m, n)
    one = jax.lax.optimization_barrier(jnp.ones((), a.dtype))  # traced 1.0 (see hessenberg.pin)
    total, first, later = _budget(m, max_sweeps)
    re, im, done = eig_soa(at, one, total, first, later, chunk)
    w = jax.lax.complex(re, im).T.reshape(*batch, m)
    return w, done.reshape(batch)


@functools.partial(jax.custom_jvp, nondiff_argnums=(1, 2))
def _eigvals_qr(a: Array, max_sweeps: int | None, chunk: int) -> tuple[Array, Array]:
    return _qr(a, max_sweeps, chunk)


@_eigvals_qr.defjvp
def _eigvals_qr_jvp(max_sweeps, chunk, primals, tangents):
    (a,), (da,) = primals, tangents
    w, ok = _eigvals_qr(a, max_sweeps, chunk)
    x, y = eigvecs(jax.lax.stop_gradient(a), w)  # (..., m, m): columns are vectors
    num = jnp.einsum("...ji,...jk,...ki->...i", jnp.conj(y), da.astype(w.dtype), x)
    den = jnp.einsum("...ji,...ji->...i", jnp.conj(y), x)
    # |y^H x| is 1 / condition number; at a (nearly) defective eigenvalue give 0, not inf/NaN
    tiny = 1e3 * jnp.finfo(a.dtype).eps
    safe = jnp.abs(den) > tiny
    dw = jnp.where(safe, num / jnp.where(safe, den, 1), 0)
    return (w, ok), (dw, np.zeros(ok.shape, dtype=jax.dtypes.float0))


def eigvals(
    a: ArrayLike, *, max_sweeps: int | None = None, method: str = "kernel", chunk: int = 2048
) -> tuple[Array, Array]:
    """Eigenvalues of a batch of small real non-symmetric matrices, with a convergence flag.

    ``method="kernel"`` runs the jnp kernel described in the module docstring: no LAPACK custom call
    and no host callback, so it jits on CPU and GPU and vectorises across the batch. The
    derivative (forward and reverse mode) is ``dw_i = y_i^H dA x_i / (y_i^H x_i)`` with right and
    left eigenvectors from inverse iteration; it holds where the eigenvalues are distinct, and it
    is 0 (finite, not NaN) for an eigenvalue whose condition number exceeds ``1 / (1e3 eps)``.

    Args:
      a: real matrices; shape (..., m, m), any batch shape, m static (tested for 2 <= m <= 12).
        float64 is the target dtype; float32 runs with float32 accuracy.
      max_sweeps: Francis sweep budget of one matrix (default ``8 m``; about 6 are needed on
        average for m = 6 and fewer than 20 for any of 1e5 jifem layouts).
      method: ``"kernel"`` (this kernel) or ``"lapack"`` (:func:`eigvals_lapack`).
      chunk: matrices swept together (a cache-sized working set on CPU); static.

    Returns:
      ``(w, converged)``: ``w`` complex, shape (..., m), in no particular order (complex pairs
      are adjacent); ``converged`` bool, shape (...,). ``converged`` is false where the QR
      iteration did not split the matrix into 1 x 1 and 2 x 2 blocks within the budget, or an
      eigenvalue is not finite: there ``w`` holds diagonal entries of a partly reduced matrix,
      not eigenvalues, and must not be used (recompute those with :func:`eigvals_lapack`, or
      treat the objective as ``+inf``).

    Raises:
      ValueError: if ``a`` is not a stack of square matrices, is complex, or ``method`` is unknown.

    Examples:
      >>> import jax.numpy as jnp
      >>> w, ok = eigvals(jnp.array([[2.0, 1.0], [-1.0, 2.0]]))
      >>> bool(ok), sorted(w.tolist(), key=lambda z: z.imag)
      (True, [(2-1j), (2+1j)])

    References:
      Golub & Van Loan, Matrix Computations (4th ed.), alg. 7.5.1-7.5.2; LAPACK xGEBAL, xLAHQR.
    """
    a = jnp.asarray(a)
    if a.ndim < 2 or a.shape[-1] != a.shape[-2]:
        raise ValueError(f"eigvals needs (..., m, m) matrices, got shape {a.shape}")
    if jnp.issubdtype(a.dtype, jnp.complexfloating):
        raise ValueError("eigvals takes real matrices")
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose from {METHODS}")
    if not jnp.issubdtype(a.dtype, jnp.floating):
        a = a.astype(jnp.result_type(float))
    if method == "lapack":
        return eigvals_lapack(a)
    batch, m = a.shape[:-2], a.shape[-1]
    n = int(np.prod(batch, dtype=int))
    w, ok = _eigvals_qr(a.reshape(n, m, m), max_sweeps, int(chunk))  # one compile per (n, m)
    return w.reshape(*batch, m), ok.reshape(batch)


def eigvals_lapack(a: ArrayLike) -> tuple[Array, Array]:
    """:func:`jnp.linalg.eigvals` (LAPACK xGEEV on CPU) with the ``(w, converged)`` signature.

    Differentiable with this package's own rule, dw_i = y_i^H dA x_i with y_i^H the rows of
    X^{-1} (the kernel's formula; steadier than JAX's rule on shared CPU cores), 0 for an
    eigenvalue too ill-conditioned to trust.

    Args:
      a: real matrices; shape (..., m, m).

    Returns:
      ``(w, converged)``: complex (..., m) and bool (...,), true where ``w`` is finite (LAPACK
      itself reports failure as NaN).
    """
    w = _geev(jnp.asarray(a))
    return w, jnp.all(jnp.isfinite(w), axis=-1)


@jax.custom_jvp
def _geev(a: Array) -> Array:
    return jnp.linalg.eigvals(a)


@_geev.defjvp
def _geev_jvp(primals, tangents):
    """dw_i = y_i^H dA x_i with the left vectors y_i^H the rows of X^{-1} (so y_i^H x_i = 1).

    JAX's own rule for ``eigvals`` is correct and as fast on a quiet CPU, but batched over many
    tangents (``jax.jacfwd`` of a placement criterion) on shared cores it slowed to 1-20 ms a
    matrix where this one stayed below 0.1 ms (benchmarks/README.md): here the decomposition
    is done once and the tangents are only matmuls.
    As in the kernel's rule, the derivative of an eigenvalue whose condition number
    |y_i| |x_i| / |y_i^H x_i| exceeds 1 / (1e3 eps) is 0, not inf or NaN.
    """
    (a,), (da,) = primals, tangents
    w, x = jnp.linalg.eig(a)  # columns of x: unit right vectors
    yh = jnp.linalg.inv(x)
    num = jnp.einsum("...ij,...jk,...ki->...i", yh, da.astype(w.dtype), x)
    cond = jnp.linalg.norm(yh, axis=-1)
    safe = jnp.isfinite(cond) & (cond < 1.0 / (1e3 * jnp.finfo(a.dtype).eps))
    return w, jnp.where(safe, num, 0)
