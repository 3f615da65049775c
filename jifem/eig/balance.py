"""Balancing of a small SoA matrix: isolation of decoupled eigenvalues, then diagonal scaling.

Both steps follow LAPACK xGEBAL ('B'), rewritten without permutations or divisions so that they
vectorise across the batch.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array
from jifem.eig._soa import unstack

__all__ = ["isolate", "balance", "balanced_stack"]


def isolate(a: list[list[Array]], passes: int = 2) -> list[list[Array]]:
    """Decouple eigenvalues that sit alone in their row or column (the xGEBAL permutation step).

    If column ``j`` is zero off the diagonal, ``a[j][j]`` is an eigenvalue and the rest are those
    of ``a`` with row and column ``j`` deleted, so zeroing row ``j`` off the diagonal keeps the
    spectrum exactly; the same holds with rows and columns exchanged. The decoupled eigenvalue
    then has condition number 1 under the orthogonal reductions that follow (LAPACK gets the same
    by permuting it out of the active block). ``passes`` repeats catch chains of such rows.

    Args:
      a: nested lists (m, m) of arrays of the batch shape.
      passes: static number of detection rounds.

    Returns:
      The matrix with the isolated rows or columns zeroed off the diagonal.
    """
    m = len(a)
    a = [list(row) for row in a]
    for _ in range(passes):  # masks of one pass from one snapshot (the zeroings commute)
        col0 = [sum(jnp.abs(a[i][j]) for i in range(m) if i != j) == 0 for j in range(m)]
        row0 = [sum(jnp.abs(a[j][i]) for i in range(m) if i != j) == 0 for j in range(m)]
        a = [[a[i][j] if i == j else jnp.where(col0[i] | row0[j], 0, a[i][j])
              for j in range(m)] for i in range(m)]  # fmt: skip
    return a


def _exponent(x: Array) -> Array:
    """Biased binary exponent of a positive float, as int (no transcendental)."""
    info = jnp.finfo(x.dtype)
    itype = jnp.int64 if x.dtype == jnp.float64 else jnp.int32
    bits = jax.lax.bitcast_convert_type(x, itype)
    return (bits >> info.nmant) & ((1 << info.nexp) - 1)


def _pow2(k: Array, dtype) -> Array:
    """2.0**k for integer k in the normal range, by building the exponent bits."""
    info = jnp.finfo(dtype)
    itype = jnp.int64 if dtype == jnp.float64 else jnp.int32
    bias = (1 << (info.nexp - 1)) - 1
    return jax.lax.bitcast_convert_type((k.astype(itype) + bias) << info.nmant, dtype)


def _balance_pass(a: list[list[Array]]) -> list[list[Array]]:
    """One simultaneous (Jacobi) pass: all factors from one snapshot, applied at once."""
    m = len(a)
    dtype = a[0][0].dtype
    tiny = jnp.finfo(dtype).tiny
    lim = jnp.finfo(dtype).maxexp // 4
    fs, finvs = [], []
    for i in range(m):
        c = sum(jnp.abs(a[j][i]) for j in range(m) if j != i)
        r = sum(jnp.abs(a[i][j]) for j in range(m) if j != i)
        ok = (c >= tiny) & (r >= tiny) & jnp.isfinite(c + r)
        k = (_exponent(r) - _exponent(c)) >> 1  # f = 2**k, f**2 ~ r / c within a factor 4
        k = jnp.where(ok, jnp.clip(k, -lim, lim), 0)
        f, finv = _pow2(k, dtype), _pow2(-k, dtype)
        ok = c * f + r * finv < 0.95 * (c + r)
        fs.append(jnp.where(ok, f, 1))
        finvs.append(jnp.where(ok, finv, 1))
    return [[a[i][j] if i == j else a[i][j] * (finvs[i] * fs[j]) for j in range(m)]
            for i in range(m)]  # fmt: skip


def balance(a: list[list[Array]], sweeps: int = 4) -> list[list[Array]]:
    """Similarity-scale ``a`` by powers of two so that row and column norms become comparable.

    ``sweeps`` simultaneous passes over all rows (LAPACK sweeps Gauss-Seidel to convergence; a
    simultaneous pass compiles to far less code, and 4 passes balance the jifem layouts as well
    as LAPACK for the accuracy of the eigenvalues). Row ``i`` is divided and column ``i`` multiplied by
    ``f = 2**k`` with ``f**2 ~ r / c`` (``r``, ``c``: off-diagonal 1-norms of row and column ``i``),
    applied only where it cuts ``c + r`` by 5 % (the LAPACK test). Powers of two keep the
    similarity exact, so the eigenvalues are unchanged to the last bit.

    Args:
      a: nested lists (m, m) of arrays of the batch shape; entries of one dtype.
      sweeps: number of passes over the rows; static.

    Returns:
      The balanced matrix in the same layout.
    """
    m = len(a)
    if sweeps <= 0:
        return a
    flat = tuple(a[i][j] for i in range(m) for j in range(m))

    def body(_, flat):
        b = [list(flat[i * m:(i + 1) * m]) for i in range(m)]
        b = _balance_pass(b)
        return tuple(b[i][j] for i in range(m) for j in range(m))

    flat = jax.lax.fori_loop(0, sweeps, body, flat)
    return [list(flat[i * m:(i + 1) * m]) for i in range(m)]


def balanced_stack(a: Array, sweeps: int = 4) -> Array:
    """:func:`isolate` then :func:`balance` on a dense batch-last array: (m, m, n) -> (m, m, n)."""
    b = balance(isolate(unstack(a)), sweeps)
    return jnp.stack([jnp.stack(row) for row in b])
