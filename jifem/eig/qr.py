"""The eigenvalue pipeline on SoA matrices: isolate, balance, Hessenberg, staged Francis QR.

Francis QR needs 3-20 sweeps per matrix (mean about 6 for the 6 x 6 layouts of jifem). A batch
that sweeps until its slowest matrix is done wastes most of its time, so the sweeps are done in
rounds (see :func:`eig_soa`): a first pass over all matrices, then rounds on the gathered
matrices that are still unreduced. The gathers happen between the sweep loops, never inside one.
Matrices still unreduced when their sweep budget is spent are reported as not converged.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jifem._typing import Array
from jifem.eig._soa import from_hessenberg_entries, hessenberg_entries, unstack
from jifem.eig.balance import balanced_stack
from jifem.eig.francis import deflate, extract, sweep
from jifem.eig.hessenberg import hessenberg

__all__ = ["QRState", "prepare", "busy", "iterate", "eig_soa"]


class QRState(NamedTuple):
    """Francis iteration state for n matrices (batch last)."""

    h: tuple[Array, ...]  # upper-Hessenberg entries row by row, each (n,)
    nnz: Array  # (n,) int32 nonzero subdiagonals at the last sweep
    its: Array  # (n,) int32 sweeps since the last deflation


def _busy(z: list, m: int, shape) -> Array:
    out = jnp.zeros(shape, bool)
    for k in range(1, m - 1):
        out = out | (~z[k] & ~z[k + 1])
    return out


def prepare(a: Array, one: Array, balance_sweeps: int = 4) -> QRState:
    """Isolate, balance and reduce to Hessenberg form; a: (m, m, n)."""
    m, n = a.shape[0], a.shape[2]
    h = hessenberg(balanced_stack(a, balance_sweeps), one)
    return QRState(hessenberg_entries(unstack(h)), jnp.full((n,), m - 1, jnp.int32),
                   jnp.zeros((n,), jnp.int32))  # fmt: skip


def busy(state: QRState, m: int) -> Array:
    """(n,) bool: some diagonal block is still larger than 2 x 2."""
    _, z = deflate(from_hessenberg_entries(state.h, m))
    return _busy(z, m, state.nnz.shape)


def iterate(state: QRState, one: Array, m: int, max_sweeps: int) -> QRState:
    """Up to ``max_sweeps`` Francis sweeps; stops early once every matrix is reduced."""

    def cond(carry):
        i, _, going, _ = carry
        return (i < max_sweeps) & going

    def body(carry):
        i, st, _, one = carry
        hh = from_hessenberg_entries(st.h, m)
        exc = (st.its > 0) & (st.its % 10 == 0)  # stuck for 10 sweeps: LAPACK's ad hoc shift
        # pin the matrix every m // 2 positions (measured at chunk 2048, one core: 6 x 6 204 ns
        # per sweep and matrix against 217-235 ns every 2; 8 x 8 375-380 against 412-449 ns)
        hh, z = sweep(hh, exc, one, pin_state=max(2, m // 2) if m <= 8 else 1)
        nnz = sum(jnp.where(z[k], 0, 1).astype(jnp.int32) for k in range(1, m))
        its = jnp.where(nnz < st.nnz, 0, st.its + 1)
        going = jnp.any(_busy(z, m, nnz.shape))
        return i + 1, QRState(hessenberg_entries(hh), nnz, its), going, one

    carry = (jnp.int32(0), state, jnp.bool_(True), one)
    return jax.lax.while_loop(cond, body, carry)[1]


def _take(state: QRState, idx: Array) -> QRState:
    return jax.tree_util.tree_map(lambda x: jnp.take(x, idx, mode="clip"), state)


def _put(state: QRState, idx: Array, sub: QRState) -> QRState:
    return jax.tree_util.tree_map(lambda x, s: x.at[idx].set(s, mode="drop"), state, sub)


def eig_soa(
    a: Array,
    one: Array,
    max_sweeps: int,
    first: int,
    later: int,
    chunk: int = 2048,
    balance_sweeps: int = 4,
) -> tuple[Array, Array, Array]:
    """Eigenvalues of a batch of real matrices laid out batch-last.

    The batch is padded to whole chunks of ``chunk`` matrices. The first ``n / chunk`` rounds each
    prepare one chunk (:func:`prepare`) and sweep it ``first`` times; every later round gathers up
    to ``chunk`` matrices that are still unreduced (and under budget), sweeps them ``later`` times
    and scatters them back, until none is left. One preparation and one sweep loop are compiled,
    and both run on a cache-sized chunk (preparing the whole batch at once streams it through
    memory: 1.4 us instead of 0.76 us per 6 x 6 matrix at a batch of 16384, measured).

    Args:
      a: (m, m, n) real.
      one: traced scalar 1.0 of the dtype of ``a`` (pins reflectors; see ``hessenberg.pin``).
      max_sweeps: sweep budget of one matrix; static.
      first: sweeps of the first round of a matrix; static.
      later: sweeps of each later round; static.
      chunk: matrices per round; static.
      balance_sweeps: balancing passes before the Hessenberg reduction.

    Returns:
      ``(re, im, done)``: (m, n), (m, n), (n,) bool (false: not reduced or not finite).
    """
    m, n = a.shape[0], a.shape[2]
    chunk = max(1, min(chunk, n))
    n_chunks = -(-n // chunk)
    n_pad = n_chunks * chunk
    if n_pad > n:  # zero matrices: reduced at once
        a = jnp.concatenate([a, jnp.zeros((m, m, n_pad - n), a.dtype)], axis=2)
    n_entries = sum(m - max(i - 1, 0) for i in range(m))  # upper Hessenberg part, row by row
    zeros = jnp.zeros((n_pad,), jnp.int32)
    state = QRState(tuple(jnp.zeros((n_pad,), a.dtype) for _ in range(n_entries)), zeros, zeros)
    spent = jnp.zeros((n_pad,), jnp.int32)
    pending = jnp.ones((n_pad,), bool)  # unreduced at the end of its last round (or not yet run)
    max_rounds = n_chunks + n_chunks * (-(-max(max_sweeps - first, 0) // max(later, 1)))

    def cond(carry):
        r, _, _, todo, _ = carry
        return (r < n_chunks) | ((r < max_rounds) & jnp.any(todo))

    def body(carry):
        r, state, spent, todo, one = carry
        idx = jax.lax.cond(  # only O(n) bookkeeping per later round, O(chunk) per first round
            r < n_chunks,
            lambda: r * chunk + jnp.arange(chunk),
            lambda: jnp.nonzero(todo, size=chunk, fill_value=n_pad)[0],
        )
        k = jnp.where(r < n_chunks, first, later)
        sub = jax.lax.cond(
            r < n_chunks,
            lambda: prepare(jax.lax.dynamic_slice_in_dim(a, r * chunk, chunk, 2), one,
                            balance_sweeps),
            lambda: _take(state, idx),
        )  # fmt: skip
        sub = iterate(sub, one, m, k)
        state = _put(state, idx, sub)
        spent_sub = jnp.take(spent, idx, mode="clip") + k
        spent = spent.at[idx].set(spent_sub, mode="drop")
        todo = todo.at[idx].set(busy(sub, m) & (spent_sub < max_sweeps), mode="drop")
        return r + 1, state, spent, todo, one

    carry = (jnp.int32(0), state, spent, pending, one)
    _, state, _, _, _ = jax.lax.while_loop(cond, body, carry)
    re, im, done = extract(from_hessenberg_entries(state.h, m))
    re, im = jnp.stack(re)[:, :n], jnp.stack(im)[:, :n]
    done = jnp.broadcast_to(jnp.asarray(done), (n_pad,))[:n]  # a Python bool for m = 2
    finite = jnp.all(jnp.isfinite(re), axis=0) & jnp.all(jnp.isfinite(im), axis=0)
    return re, im, done & finite
