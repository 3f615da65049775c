"""Records: the filter and smoother of a strain record (jifem.records)."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jifem import paper
from jifem.inverse import build_operator, make_plan
from jifem.paper.structures import cantilever_inverse_frame
from jifem.records import (Hyper, parameter_map, reading_variances, record_model, run_record,
                           state_space)


@functools.lru_cache(maxsize=None)
def _cantilever(form="distributed", layout="C4"):
    frame = cantilever_inverse_frame()
    sites = paper.layout_sites(layout)
    op = build_operator(frame, sites, form)
    plan = make_plan(frame, sites, form)
    A = parameter_map(plan, frame, sites)
    return op, record_model(op.G, A, 0.05)


def _record(key, T, model, missing=0.0):
    """Strains of a slowly varying load through A, with multiplicative noise; some NaN."""
    k1, k2, k3 = jax.random.split(key, 3)
    p_dir = jax.random.normal(k1, (model.A.shape[1],))
    t = jnp.arange(T)
    p = jnp.sin(2 * jnp.pi * t / 40.0)[:, None] * p_dir[None, :] * 1e-4
    eps = p @ model.A.T
    y = eps * (1.0 + model.sigma_n * jax.random.normal(k2, eps.shape))
    drop = jax.random.uniform(k3, eps.shape) < missing
    return jnp.where(drop, jnp.nan, y)


def test_parameter_map_factors_the_operator():
    """G = M P: the per-sample reconstruction is M applied to the fitted parameters."""
    op, model = _cantilever()
    eps = jax.random.normal(jax.random.key(0), (model.A.shape[0],)) * 1e-4
    np.testing.assert_allclose(model.M @ (model.P @ eps), op.G @ eps, rtol=1e-9,
                               atol=1e-12 * float(jnp.max(jnp.abs(op.G @ eps))))


def _dense_posterior(ss, y, R):
    """The exact posterior of a short record by one Gaussian conditioning over all samples."""
    T, n = y.shape
    nx = ss.m0.shape[0]
    Fp = [np.eye(nx)]
    for _ in range(T):
        Fp.append(np.asarray(ss.F) @ Fp[-1])
    cov = np.zeros((T * nx, T * nx))
    P = [np.asarray(ss.P0)]
    for t in range(1, T):
        P.append(np.asarray(ss.F) @ P[-1] @ np.asarray(ss.F).T + np.asarray(ss.Q))
    for s in range(T):
        for t in range(s, T):
            c = Fp[t - s] @ P[s]
            cov[t * nx:(t + 1) * nx, s * nx:(s + 1) * nx] = c
            cov[s * nx:(s + 1) * nx, t * nx:(t + 1) * nx] = c.T
    mean = np.concatenate([np.linalg.matrix_power(np.asarray(ss.F), t) @ np.asarray(ss.m0)
                           for t in range(T)])
    ok = np.isfinite(np.asarray(y)).reshape(-1)
    Hb = np.kron(np.eye(T), np.asarray(ss.H))[ok]
    Rb = np.asarray(R).reshape(-1)[ok]
    yb = np.asarray(y).reshape(-1)[ok]
    S = Hb @ cov @ Hb.T + np.diag(Rb)
    K = cov @ Hb.T @ np.linalg.inv(S)
    v = yb - Hb @ mean
    post_m = mean + K @ v
    post_c = cov - K @ S @ K.T
    sign, logdet = np.linalg.slogdet(S)
    ll = -0.5 * (v @ np.linalg.solve(S, v) + logdet + len(yb) * np.log(2 * np.pi))
    Mx = np.asarray(ss.Mx)
    var = np.stack([np.diag(Mx @ post_c[t * nx:(t + 1) * nx, t * nx:(t + 1) * nx] @ Mx.T)
                    for t in range(T)])
    return post_m.reshape(T, nx), var, ll


@pytest.mark.parametrize("prior", ["rw", "irw"])
def test_smoother_is_the_exact_gaussian_posterior(prior):
    """Smoothed means, output variances and the log-likelihood equal the dense conditioning of
    the whole record (missing readings included)."""
    _, model = _cantilever()
    y = _record(jax.random.key(1), 7, model, missing=0.2)
    R = reading_variances(model, y, 0.0)
    ss = state_space(model, R, Hyper(log_q=np.log(0.3)), prior)
    ss = ss._replace(P0=ss.P0 * 1e-4)  # an informative prior: the dense solve stays accurate
    m, var, ll = _dense_posterior(ss, y, R)
    for method in ("sequential", "parallel"):
        post = run_record(ss, y, R, method=method)
        scale = np.max(np.abs(m), axis=0)
        np.testing.assert_allclose(post.mean / scale, m / scale, atol=1e-7)
        np.testing.assert_allclose(post.out_var, var, rtol=1e-6)
        np.testing.assert_allclose(post.loglik, ll, rtol=1e-9)


@pytest.mark.parametrize("smooth, prior", [(True, "irw"), (False, "rw")])
def test_parallel_and_sequential_and_blocked_agree(smooth, prior):
    """One posterior however it runs: parallel vs sequential scan, one block vs blocks of 16
    (a record of 100 samples, 10 % of the readings missing), to 1e-9."""
    _, model = _cantilever()
    y = _record(jax.random.key(2), 100, model, missing=0.1)
    R = reading_variances(model, y, 0.0)
    ss = state_space(model, R, Hyper(log_q=np.log(0.05)), prior)
    ref = run_record(ss, y, R, smooth=smooth, method="sequential")
    for method, block in (("parallel", None), ("sequential", 16), ("parallel", 16)):
        post = run_record(ss, y, R, smooth=smooth, method=method, block=block)
        scale = float(np.max(np.abs(ref.out_mean)))
        np.testing.assert_allclose(post.out_mean / scale, ref.out_mean / scale, atol=1e-9,
                                   err_msg=f"{method} {block}")
        np.testing.assert_allclose(post.out_var, ref.out_var, rtol=1e-9, atol=1e-9 * float(
            np.max(ref.out_var)), err_msg=f"{method} {block}")
        np.testing.assert_allclose(post.loglik, ref.loglik, rtol=1e-9)
