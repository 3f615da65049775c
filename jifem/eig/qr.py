"""The whole eigenvalue pipeline on one chunk of SoA matrices: balance, Hessenberg, Francis QR."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jifem._typing import Array
from jifem.eig._soa import from_hessenberg_entries, hessenberg_entries, unstack
from jifem.eig.balance import balance
from jifem.eig.francis import deflate, extract, sweep
from jifem.eig.hessenberg import hessenberg


def eig_soa(a: Array, max_sweeps: int, balance_sweeps: int = 3) -> tuple[Array, Array, Array]:
    """Eigenvalues of a batch of real matrices laid out batch-last.

    Args:
      a: (m, m, n) real.
      max_sweeps: most Francis sweeps; the loop stops early once every matrix is reduced.
      balance_sweeps: balancing passes before the Hessenberg reduction.

    Returns:
      ``(re, im, done)``: (m, n), (m, n), (n,) bool.
    """
    m = a.shape[0]
    h = hessenberg(balance(unstack(a), balance_sweeps))
    nnz0 = jnp.full(a.shape[2:], m - 1, jnp.int32)
    its0 = jnp.zeros(a.shape[2:], jnp.int32)

    def count(z):
        return sum(jnp.where(z[k], 0, 1).astype(jnp.int32) for k in range(1, m))

    def busy(z):
        out = jnp.zeros(a.shape[2:], bool)
        for k in range(1, m - 1):
            out = out | (~z[k] & ~z[k + 1])
        return out

    def cond(carry):
        i, _, _, _, going = carry
        return (i < max_sweeps) & going

    def body(carry):
        i, flat, nnz, its, _ = carry
        hh = from_hessenberg_entries(flat, m)
        exc = (its > 0) & (its % 10 == 0)
        hh, z = sweep(hh, exc)
        n = count(z)
        its = jnp.where(n < nnz, 0, its + 1)
        return i + 1, hessenberg_entries(hh), n, its, jnp.any(busy(z))

    carry = (jnp.int32(0), hessenberg_entries(h), nnz0, its0, jnp.bool_(True))
    i, flat, _, _, _ = jax.lax.while_loop(cond, body, carry)
    re, im, done = extract(from_hessenberg_entries(flat, m))
    finite = jnp.isfinite(sum(re)) & jnp.isfinite(sum(im))
    return jnp.stack(re), jnp.stack(im), done & finite
