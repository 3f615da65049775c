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


def _record(key, T, model, missing=0.0, period=40.0, offset=0.0):
    """Strains of a slowly varying load through A, with multiplicative noise; some NaN."""
    k1, k2, k3 = jax.random.split(key, 3)
    p_dir = jax.random.normal(k1, (model.A.shape[1],))
    t = jnp.arange(T)
    p = (offset + jnp.sin(2 * jnp.pi * t / period))[:, None] * p_dir[None, :] * 1e-4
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


def test_likelihood_gradient_matches_finite_differences():
    """d log p / d(log q, log g) of the parallel filter equals central differences."""
    from jifem.records import log_likelihood
    _, model = _cantilever()
    y = _record(jax.random.key(3), 30, model, missing=0.05)

    def f(theta):
        return log_likelihood(Hyper(log_q=theta[0], log_noise=theta[1]), model, y, "irw")

    theta = jnp.asarray([np.log(0.1), 0.1])
    g = jax.jit(jax.grad(f))(theta)
    fj = jax.jit(f)
    h = 1e-3  # the parallel scan's round-off in log p (~1e-9 relative) rules out smaller steps
    for i in range(2):
        e = jnp.zeros(2).at[i].set(h)
        fd = (fj(theta + e) - fj(theta - e)) / (2 * h)
        np.testing.assert_allclose(g[i], fd, rtol=1e-5)


def test_fit_recovers_the_noise_level():
    """Readings with twice the model's noise under a nearly constant load: the marginal
    likelihood finds g near 2."""
    from jifem.records import fit_hyper
    _, model = _cantilever()
    y = _record(jax.random.key(4), 400, model._replace(sigma_n=2 * model.sigma_n),
                period=4e4, offset=1.0)  # nearly constant: a random walk of small q is the right prior
    h, ll = fit_hyper(model, y, "rw", fit_noise=True, steps=100)
    assert 1.8 < float(np.exp(h.log_noise)) < 2.2
    assert np.isfinite(float(ll))


def test_smoother_lowers_the_random_part_and_splits_the_band():
    """On a slowly varying record (0.1 of the noise per sample) the smoother's random std is several times per-sample
    iFEM's, its error agrees with it, and the combined std is the two parts in quadrature."""
    from jifem.inverse import make_plan
    from jifem.records import per_sample_shape, record_shape, rmse
    from jifem.uncertainty import half_widths, paper_perturbation, strain_jacobian_map
    op, model = _cantilever()
    frame, sites = cantilever_inverse_frame(), paper.layout_sites("C4")
    plan = make_plan(frame, sites, "distributed")
    K = strain_jacobian_map(plan, frame, sites.x, sites.theta, sites.beta)
    pert = paper_perturbation()
    widths = half_widths(pert, jnp.full(8, paper.LENGTH), 8)
    key = jax.random.key(5)
    T = 400
    load = jnp.sin(2 * jnp.pi * jnp.arange(T) / 4e4) + 1.5  # slow against the 1.7 % noise
    p_dir = jax.random.normal(key, (8,)) * 1e-4
    eps = load[:, None] * (model.A @ p_dir)[None, :]
    y = eps * (1 + model.sigma_n * jax.random.normal(jax.random.key(6), eps.shape))
    truth = eps @ op.G.T
    ifem = per_sample_shape(op.G, K, y, widths, pert)
    sm = record_shape(model, op.G, K, y, widths, pert, prior="rw", block=128)
    w = 6 + 2  # tip w
    assert float(np.median(ifem.random_std[:, w] / sm.random_std[:, w])) > 3.0
    assert float(rmse(sm.mean[:, w], truth[:, w])) < 0.5 * float(rmse(ifem.mean[:, w],
                                                                    truth[:, w]))
    np.testing.assert_allclose(sm.std ** 2, sm.random_std ** 2 + sm.systematic_std ** 2,
                               rtol=1e-12)
    # the same installation part (the smoother's from its smoothed strains, iFEM's from each
    # noisy sample)
    np.testing.assert_allclose(np.median(sm.systematic_std[:, w]),
                               np.median(ifem.systematic_std[:, w]), rtol=0.02)


def test_metrics_of_a_gaussian_band():
    """Coverage of N(0, 1) draws by the 95 % band is 0.95; CRPS equals its integral."""
    from jifem.records import coverage, crps_gaussian, nrmse
    z = jax.random.normal(jax.random.key(7), (200_000,))
    assert abs(float(coverage(0.0, 1.0, z)) - 0.95) < 0.003
    # CRPS(N(0, s), x) = int (F(t) - 1{t >= x})^2 dt, by quadrature
    from jax.scipy.stats import norm
    t = jnp.linspace(-30, 30, 600_001)
    for x, s in ((0.3, 1.0), (-2.0, 0.5)):
        integrand = (norm.cdf(t, scale=s) - (t >= x)) ** 2
        np.testing.assert_allclose(crps_gaussian(0.0, s, x), jnp.trapezoid(integrand, t),
                                   rtol=1e-4)
    np.testing.assert_allclose(crps_gaussian(1.0, 0.0, 3.0), 2.0)
    np.testing.assert_allclose(nrmse(jnp.asarray([1.1, 2.2]), jnp.asarray([1.0, 2.0])), 0.1,
                               rtol=1e-12)


def test_cli_sense_smooth_writes_the_posterior_and_its_std(tmp_path):
    """``jifem sense --smooth --uncertainty noise`` on a noisy record of the example: the same
    columns as per-sample ``sense``, means nearer the truth, std columns several times lower."""
    import csv
    import pathlib

    from jifem.cli import main
    example = pathlib.Path(__file__).parent.parent / "examples" / "cantilever"
    with open(example / "strains.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    names = [h for h in rows[0] if h in set(rows[0][1:])] if rows[0][0].lower().startswith(
        ("time", "sample", "load")) else rows[0]
    first = np.asarray([float(c) for c, h in zip(rows[1], rows[0]) if h in names])
    T = 300
    load = 1.0 + 0.02 * np.sin(2 * np.pi * np.arange(T) / T)
    rng = np.random.default_rng(0)
    clean = load[:, None] * first[None, :]
    noisy = clean * (1 + 0.05 / 3 * rng.standard_normal(clean.shape))
    for name, data in (("clean", clean), ("noisy", noisy)):
        with open(tmp_path / f"{name}.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(names)
            w.writerows(data.tolist())
    model = str(example / "model.toml")
    out = {}
    for tag, src, extra in (("truth", "clean", []), ("ifem", "noisy", ["--uncertainty", "noise"]),
                            ("smooth", "noisy", ["--smooth", "--uncertainty", "noise"])):
        assert main(["sense", model, str(tmp_path / f"{src}.csv"), "-o",
                     str(tmp_path / f"{tag}.out.csv"), "--no-progress"] + extra) == 0
        with open(tmp_path / f"{tag}.out.csv", newline="") as fh:
            r = list(csv.reader(fh))
        out[tag] = (r[0], np.asarray(r[1:], float))
    assert out["smooth"][0] == out["ifem"][0]
    h = out["ifem"][0]
    v, v_std = h.index("tip.v"), h.index("tip.v_std")
    truth = out["truth"][1][:, v]
    err_i = np.sqrt(np.mean((out["ifem"][1][:, v] - truth) ** 2))
    err_s = np.sqrt(np.mean((out["smooth"][1][:, v] - truth) ** 2))
    assert err_s < 0.7 * err_i
    assert np.median(out["ifem"][1][:, v_std] / out["smooth"][1][:, v_std]) > 2.0
