"""Kalman filter and Rauch-Tung-Striebel smoother of a record, sequential and parallel in time.

Two ways to the same posterior of a :class:`~jifem.records.statespace.StateSpace`:
``"sequential"`` (``jax.lax.scan``, one step after the other) and ``"parallel"``
(``jax.lax.associative_scan`` over the filtering and smoothing elements of Särkkä and
García-Fernández (2021), "Temporal parallelization of Bayesian smoothers", IEEE TAC 66(1),
eqs. 12-17 and 22-23; log depth in the record length). Every sample is observed through its
per-sample fit z_t = P_t eps_t with noise covariance P_t diag(R_t) P_t^T (:func:`_observation`, the
one observation of the sequential and parallel filter, the smoother and the likelihood), P_t the
fit of that sample's pattern of missing readings (NaN; :class:`~jifem.records.statespace.Patterns`);
the parameters a pattern leaves undetermined are zero rows of the observation with unit
variance: the update takes nothing from them. Both scans run in the state space's whitened
coordinates (:func:`~jifem.records.statespace.state_space`: the state in units of the
parameters' per-sample noise, L = chol(S)), where the parallel scan's information terms are
well conditioned; the likelihood takes the whitening's log-Jacobian back, and
:class:`RecordPosterior` is in parameter units and mm again.
Every factorisation and solve is :mod:`jifem.small_linalg`'s plain jnp, never LAPACK: the
filter's steps are vmapped over a block, and jaxlib's batched LAPACK can deadlock on a 2-thread
CPU pool (the first version hung there, docs/records.md).

A record runs in blocks of ``block`` samples (:func:`run_record`): the forward pass carries the
filtered state from block to block and keeps only each block's prior; the backward pass redoes
each block's filter from that prior and smooths it from the next block's smoothed first state.
So no (T, n_x, n_x) covariance is ever held: memory is O(block n_x^2), and a million samples run
in the memory of one block. The outputs per sample are the state's mean and the variance of each
output u = M_x x (its posterior std is the random part of :mod:`jifem.records.split`).

Why not dynamax (probml/dynamax, ``linear_gaussian_ssm.parallel_inference``): its parallel
filter and smoother take time-varying H and diagonal R, but return the full (T, n_x, n_x)
filtered and smoothed covariances of the whole record (1e6 x 16 x 16 x 8 B = 2 GB each, and the
scan's intermediates several times that), with no blocking, and mark nothing missing (a NaN
reading propagates); it also pulls in tensorflow-probability (tfp-nightly) for two Gaussian
log-densities. The filter here is ~200 lines of jnp, blocked, masked and differentiable.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jifem._typing import Array, ArrayLike
from jifem.records.statespace import StateSpace, parameter_units
from jifem.small_linalg import cho_logdet, cho_solve, cholesky, solve

__all__ = ["METHODS", "check_method", "Filtered", "RecordPosterior", "filter_block",
           "smooth_block", "run_record"]

#: How the filter and smoother run over time.
METHODS = ("parallel", "sequential")


def check_method(method: str) -> str:
    """Return ``method``; ValueError unless it is one of :data:`METHODS`."""
    if method not in METHODS:
        raise ValueError(f"unknown record method {method!r}; choose from {METHODS}")
    return method


def _sym(a):
    return 0.5 * (a + jnp.swapaxes(a, -1, -2))


class Filtered(NamedTuple):
    """Filtered posterior of one block.

    Attributes:
      mean: (B, n_x). cov: (B, n_x, n_x). loglik: () log p(y of the block | earlier samples).
    """

    mean: Array
    cov: Array
    loglik: Array


def _observation(ss: StateSpace, y, R):
    """(H_t, z_t, R_t, ok, c) of one sample: its pattern's whitened fit z = L^-1 P_t eps of the
    readings present, their covariance L^-1 P_t diag(R) P_t^T L^-T, ``ok`` (n_par,) the
    parameters the pattern determines (the others: zero rows of H, unit variance), and c the
    log-Jacobian of the whitening, the sum of log L_ii over ``ok`` (log p(z) = log p(z~) - c).
    A pattern not in ``ss.patterns`` observes nothing."""
    pats = ss.patterns
    miss = ~(jnp.isfinite(y) & jnp.isfinite(R))
    match = jnp.all(pats.missing == miss[None, :], axis=1)  # (n_pat,)
    k = jnp.argmax(match)
    Pk = pats.P[k]
    ok = pats.observed[k] & match[k]
    z = Pk @ jnp.where(miss, 0.0, y)
    Rz = _sym((Pk * jnp.where(miss, 0.0, R)) @ Pk.T)
    Rz = jnp.where(ok[:, None] & ok[None, :], Rz, 0.0) + jnp.diag(jnp.where(ok, 0.0, 1.0))
    c = jnp.sum(jnp.where(ok, jnp.log(jnp.diagonal(ss.L)), 0.0))
    return jnp.where(ok[:, None], ss.H, 0.0), jnp.where(ok, z, 0.0), Rz, ok, c


def _update(m, P, H, y, R, ok, c=0.0):
    """One Kalman update of the prior N(m, P) by y ~ N(H x, R) (R full): posterior (m, P) and
    log p(y) (less c, the observation's log-Jacobian, :func:`_observation`)."""
    S = _sym(H @ P @ H.T + R)
    c_S = cholesky(S)
    v = y - H @ m
    K = cho_solve(c_S, H @ P).T  # (n_x, n_y)
    m_new = m + K @ v
    I_KH = jnp.eye(m.shape[0], dtype=m.dtype) - K @ H
    P_new = _sym(I_KH @ P @ I_KH.T + K @ R @ K.T)  # Joseph form
    logdet = cho_logdet(c_S)
    n_obs = jnp.sum(ok)
    ll = -0.5 * (v @ cho_solve(c_S, v) + logdet + n_obs * jnp.log(2.0 * jnp.pi)) - c
    return m_new, P_new, ll


def _predict(ss: StateSpace, m, P):
    return ss.F @ m, _sym(ss.F @ P @ ss.F.T + ss.Q)


def _filter_sequential(ss: StateSpace, m0, P0, y, R) -> Filtered:
    def step(carry, yr):
        m, P = carry
        m, P, ll = _update(m, P, *_observation(ss, *yr))
        return _predict(ss, m, P), (m, P, ll)

    _, (m, P, ll) = jax.lax.scan(step, (m0, P0), (y, R))
    return Filtered(mean=m, cov=P, loglik=jnp.sum(ll))


def _filter_elements(ss: StateSpace, m0, P0, y, R):
    """Särkkä & García-Fernández's elements (A, b, C, eta, J) of every sample of a block."""
    n_x = m0.shape[0]
    eye = jnp.eye(n_x, dtype=m0.dtype)

    def generic(yt, Rt):
        H, yt, Rt, _, _ = _observation(ss, yt, Rt)
        S = _sym(H @ ss.Q @ H.T + Rt)
        c = cholesky(S)
        K = cho_solve(c, H @ ss.Q).T
        HF = H @ ss.F
        A = (eye - K @ H) @ ss.F
        b = K @ yt
        C = _sym((eye - K @ H) @ ss.Q)
        eta = HF.T @ cho_solve(c, yt)
        J = _sym(HF.T @ cho_solve(c, HF))
        return A, b, C, eta, J

    els = jax.vmap(generic)(y, R)
    m1, P1, _ = _update(m0, P0, *_observation(ss, y[0], R[0]))
    first = (jnp.zeros_like(P0), m1, P1, jnp.zeros_like(m0), jnp.zeros_like(P0))
    return tuple(e.at[0].set(f) for e, f in zip(els, first))


#: :func:`jifem.small_linalg.solve` over the scan's batch of pairs (no batched LAPACK).
_solve = jnp.vectorize(solve, signature="(k,k),(k,m)->(k,m)")


def _filter_combine(ei, ej):
    """(element i, then element j) -> their combination (vmapped over the scan's pairs)."""
    Ai, bi, Ci, etai, Ji = ei
    Aj, bj, Cj, etaj, Jj = ej
    eye = jnp.eye(Ai.shape[-1], dtype=Ai.dtype)
    # Aj (I + Ci Jj)^-1 = ((I + Jj Ci)^-T Aj^T)^T
    W = _solve(jnp.swapaxes(eye + Ci @ Jj, -1, -2), jnp.swapaxes(Aj, -1, -2))
    W = jnp.swapaxes(W, -1, -2)
    A = W @ Ai
    b = (W @ (bi + (Ci @ etaj[..., None])[..., 0])[..., None])[..., 0] + bj
    C = _sym(W @ Ci @ jnp.swapaxes(Aj, -1, -2) + Cj)
    V = jnp.swapaxes(_solve(jnp.swapaxes(eye + Jj @ Ci, -1, -2), Ai), -1, -2)
    eta = (V @ (etaj - (Jj @ bi[..., None])[..., 0])[..., None])[..., 0] + etai
    J = _sym(V @ Jj @ Ai + Ji)
    return A, b, C, eta, J


def _loglik(ss: StateSpace, m0, P0, mean, cov, y, R):
    """log p(y) of a block from its filtered states (every sample's prediction, vmapped)."""
    pm, pP = jax.vmap(lambda m, P: _predict(ss, m, P))(mean[:-1], cov[:-1])
    pm = jnp.concatenate([m0[None], pm])
    pP = jnp.concatenate([P0[None], pP])

    def one(m, P, yt, Rt):
        return _update(m, P, *_observation(ss, yt, Rt))[2]

    return jnp.sum(jax.vmap(one)(pm, pP, y, R))


def _filter_parallel(ss: StateSpace, m0, P0, y, R) -> Filtered:
    els = _filter_elements(ss, m0, P0, y, R)
    _, b, C, _, _ = jax.lax.associative_scan(_filter_combine, els)
    return Filtered(mean=b, cov=C, loglik=_loglik(ss, m0, P0, b, C, y, R))


def filter_block(ss: StateSpace, m0: ArrayLike, P0: ArrayLike, strains: ArrayLike,
                 R: ArrayLike, method: str = "parallel") -> Filtered:
    """Filter one block of samples from the prior N(m0, P0) of its first sample.

    Args:
      ss: :class:`~jifem.records.statespace.StateSpace`.
      m0: (n_x,) and P0: (n_x, n_x) the prior of the block's first state, in the state
        space's whitened coordinates (as ``ss.m0``, ``ss.P0``; :class:`Filtered` too).
      strains: (B, n_sites) readings, mm/mm (NaN: missing).
      R: (B, n_sites) their noise variances (:func:`~jifem.records.statespace.noise_variances`).
      method: "parallel" or "sequential" (the same posterior).

    Returns:
      :class:`Filtered`.
    """
    check_method(method)
    f = _filter_parallel if method == "parallel" else _filter_sequential
    return f(ss, jnp.asarray(m0), jnp.asarray(P0), jnp.asarray(strains), jnp.asarray(R))


def _gain(ss: StateSpace, m, P):
    """The RTS elements (E, g, L) of one filtered state: x_t | x_{t+1} ~ N(E x_{t+1} + g, L)."""
    pm, pP = _predict(ss, m, P)
    E = cho_solve(cholesky(pP), ss.F @ P).T
    return E, m - E @ pm, _sym(P - E @ ss.F @ P)


def smooth_block(ss: StateSpace, filt: Filtered, m_next: ArrayLike, P_next: ArrayLike,
                 has_next: ArrayLike, method: str = "parallel") -> tuple[Array, Array]:
    """RTS smoothing of one filtered block, given the smoothed state just after it.

    Args:
      ss: the state space. filt: the block's :class:`Filtered`.
      m_next: (n_x,) and P_next: (n_x, n_x) the smoothed state of the sample after the block.
      has_next: () bool: False for the record's last block (then ``m_next``, ``P_next`` are
        not used).
      method: "parallel" or "sequential".

    Returns:
      (mean (B, n_x), cov (B, n_x, n_x)) smoothed.
    """
    check_method(method)
    E, g, L = jax.vmap(lambda m, P: _gain(ss, m, P))(filt.mean, filt.cov)
    # The last sample: conditioned on the next block's smoothed state, or its filtered one.
    El = jnp.where(has_next, E[-1], 0.0)
    gl = jnp.where(has_next, g[-1] + El @ m_next, filt.mean[-1])
    Ll = jnp.where(has_next, _sym(L[-1] + El @ P_next @ El.T), filt.cov[-1])
    E, g, L = E.at[-1].set(jnp.zeros_like(El)), g.at[-1].set(gl), L.at[-1].set(Ll)
    if method == "sequential":
        def step(carry, el):
            ms, Ps = carry
            Et, gt, Lt = el
            ms, Ps = Et @ ms + gt, _sym(Et @ Ps @ Et.T + Lt)
            return (ms, Ps), (ms, Ps)

        _, (ms, Ps) = jax.lax.scan(step, (gl, Ll), (E[:-1], g[:-1], L[:-1]), reverse=True)
        return jnp.concatenate([ms, gl[None]]), jnp.concatenate([Ps, Ll[None]])

    def combine(later, earlier):
        E1, g1, L1 = later
        E2, g2, L2 = earlier
        return (E2 @ E1, (E2 @ g1[..., None])[..., 0] + g2,
                _sym(E2 @ L1 @ jnp.swapaxes(E2, -1, -2) + L2))

    _, ms, Ps = jax.lax.associative_scan(combine, (E, g, L), reverse=True)
    return ms, Ps


class RecordPosterior(NamedTuple):
    """Posterior of a record, per sample (no covariance matrices).

    Attributes:
      mean: (T, n_x) state means in parameter units (the scan's whitened state times L,
        :func:`~jifem.records.statespace.parameter_units`). out_mean: (T, n_out) output means u = M_x x, mm and rad.
      out_var: (T, n_out) their posterior variances, mm^2 and rad^2. loglik: () log p(record).
    """

    mean: Array
    out_mean: Array
    out_var: Array
    loglik: Array


def _outputs(ss: StateSpace, m, P):
    return m @ ss.Mx.T, jnp.einsum("oi,tij,oj->to", ss.Mx, P, ss.Mx)


@functools.partial(jax.jit, static_argnames=("smooth", "method", "block"))
def run_record(ss: StateSpace, strains: ArrayLike, R: ArrayLike, *, smooth: bool = True,
               method: str = "parallel", block: int | None = None) -> RecordPosterior:
    """Filter (``smooth=False``: x_t | y_1..t, on-line) or smooth (x_t | the whole record).

    Args:
      ss: :class:`~jifem.records.statespace.StateSpace`.
      strains: (T, n_sites) readings, mm/mm, NaN where missing.
      R: (T, n_sites) noise variances of the readings.
      smooth: the smoother (True) or the filter (False).
      method: "parallel" or "sequential" (:data:`METHODS`; the same answer).
      block: samples per block (static; None: the whole record in one). The record is padded to
        whole blocks with missing samples, which change nothing before them.

    Returns:
      :class:`RecordPosterior` (pure jnp; jit with ``smooth``, ``method``, ``block`` static).
    """
    check_method(method)
    y, R = jnp.asarray(strains), jnp.asarray(R)
    T = y.shape[0]
    B = T if block is None else int(min(block, T))
    n_b = -(-T // B)
    pad = n_b * B - T
    yb = jnp.concatenate([y, jnp.full((pad,) + y.shape[1:], jnp.nan, y.dtype)]).reshape(
        (n_b, B) + y.shape[1:])
    Rb = jnp.concatenate([R, jnp.full((pad,) + R.shape[1:], jnp.nan, R.dtype)]).reshape(
        (n_b, B) + R.shape[1:])

    def forward(carry, yr):
        m0, P0 = carry
        f = filter_block(ss, m0, P0, yr[0], yr[1], method)
        nxt = _predict(ss, f.mean[-1], f.cov[-1])
        out = (m0, P0, f.loglik) + ((() if smooth else (f.mean,) + _outputs(ss, f.mean, f.cov)))
        return nxt, out

    _, fw = jax.lax.scan(forward, (ss.m0, ss.P0), (yb, Rb))
    loglik = jnp.sum(fw[2])
    if not smooth:
        mean, om, ov = fw[3:]
    else:
        def backward(carry, xs):
            m_next, P_next, has_next = carry
            m0, P0, yr, Rr = xs
            f = filter_block(ss, m0, P0, yr, Rr, method)
            ms, Ps = smooth_block(ss, f, m_next, P_next, has_next, method)
            return (ms[0], Ps[0], jnp.asarray(True)), (ms,) + _outputs(ss, ms, Ps)

        init = (jnp.zeros_like(ss.m0), jnp.zeros_like(ss.P0), jnp.asarray(False))
        _, (mean, om, ov) = jax.lax.scan(backward, init, (fw[0], fw[1], yb, Rb), reverse=True)

    def flat(a):
        return a.reshape((n_b * B,) + a.shape[2:])[:T]

    return RecordPosterior(mean=parameter_units(ss, flat(mean)), out_mean=flat(om),
                           out_var=flat(ov), loglik=loglik)
