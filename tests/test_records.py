"""Records: the filter and smoother of a strain record (jifem.records)."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jifem import paper
from jifem.inverse import build_operator, make_plan
from jifem.paper.structures import cantilever_inverse_frame
from jifem.inverse.patterns import pattern_basis
from jifem.records import (Hyper, noise_variances, record_model, record_patterns, run_record,
                           state_space)


@functools.lru_cache(maxsize=None)
def _cantilever(form="distributed", layout="C4"):
    """(operator, record model, pattern basis): C4's 8 gratings, 8 parameters (distributed) or
    6 (end: over-determined)."""
    frame = cantilever_inverse_frame()
    sites = paper.layout_sites(layout)
    op = build_operator(frame, sites, form)
    plan = make_plan(frame, sites, form)
    basis = pattern_basis(plan, frame, sites, op.G)
    return op, record_model(basis, 0.05), basis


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


def test_record_model_factors_the_operator():
    """G = M P: the per-sample reconstruction is M applied to the fitted parameters."""
    op, model, _ = _cantilever()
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
    # each sample observed through its pattern's fit: z_t = P_t y_t, cov P_t diag(R_t) P_t^T
    pats = ss.patterns
    Hs, zs, Rs = [], [], []
    for t in range(T):
        miss = ~np.isfinite(np.asarray(y[t]))
        k = int(np.flatnonzero(np.all(np.asarray(pats.missing) == miss, axis=1))[0])
        Pk, o = np.asarray(pats.P[k]), np.asarray(pats.observed[k])
        Hs.append(np.zeros((o.sum(), T * nx)))
        Hs[-1][:, t * nx:(t + 1) * nx] = np.asarray(ss.H)[o]
        zs.append((Pk @ np.where(miss, 0.0, np.asarray(y[t])))[o])
        Rs.append(((Pk * np.where(miss, 0.0, np.asarray(R[t]))) @ Pk.T)[np.ix_(o, o)])
    Hb, yb = np.concatenate(Hs), np.concatenate(zs)
    Rb = np.zeros((len(yb), len(yb)))
    i = 0
    for r in Rs:
        Rb[i:i + len(r), i:i + len(r)] = r
        i += len(r)
    S = Hb @ cov @ Hb.T + Rb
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


def _parameter_units(ss, patterns):
    """The state space ``ss`` (whitened by L, ``state_space``) back in parameter units, with
    the record's own fits: the model the dense conditioning checks."""
    L = np.asarray(ss.L)
    D = np.kron(np.eye(ss.F.shape[0] // L.shape[0]), L)
    Di = np.linalg.inv(D)
    return ss._replace(Q=D @ np.asarray(ss.Q) @ D.T, P0=D @ np.asarray(ss.P0) @ D.T,
                       m0=D @ np.asarray(ss.m0), Mx=np.asarray(ss.Mx) @ Di, patterns=patterns)


def test_smoother_is_the_exact_gaussian_posterior():
    """Smoothed means, output variances and the log-likelihood equal the dense conditioning of
    the whole record (integrated random walk, 20 % of the readings missing: C4's 8 gratings
    for the end form's 6 parameters, so each sample has its own fit, or none where 3 are
    missing), sequential in one block and parallel in blocks of 4 (the record padded to whole
    blocks)."""
    _, model, basis = _cantilever("end")
    y = _record(jax.random.key(1), 6, model, missing=0.2)
    R = noise_variances(model, y, 0.0)
    ss = state_space(model, R, Hyper(log_q=np.log(0.3)), "irw", record_patterns(basis, y))
    ss = ss._replace(P0=ss.P0 * 1e-4)  # an informative prior: the dense solve stays accurate
    m, var, ll = _dense_posterior(_parameter_units(ss, record_patterns(basis, y)), y, R)
    for method, block in (("sequential", None), ("parallel", 4)):  # small blocks: fast compiles
        post = run_record(ss, y, R, method=method, block=block)
        scale = np.max(np.abs(m), axis=0)
        np.testing.assert_allclose(post.mean / scale, m / scale, atol=1e-7, err_msg=method)
        np.testing.assert_allclose(post.out_var, var, rtol=1e-6, err_msg=method)
        np.testing.assert_allclose(post.loglik, ll, rtol=1e-9, err_msg=method)


@pytest.mark.parametrize("smooth", [True, False])
def test_parallel_and_sequential_agree(smooth):
    """One posterior however it runs: the parallel scan against the sequential one (a random
    walk over 400 samples in blocks of 32, 10 % of the readings missing), every output's mean
    to 1e-9 of its posterior std, its variance to 1e-9: the smoother and the on-line filter.
    Before the scans ran whitened (``state_space``) the parallel means were 5.9e-9 of the std
    off on this record (2.6e-9 of the largest value), and 1e-7 over blocks of 4,096."""
    _, model, basis = _cantilever()
    y = _record(jax.random.key(2), 400, model, missing=0.1)
    R = noise_variances(model, y, 0.0)
    ss = state_space(model, R, Hyper(log_q=np.log(0.05)), "rw", record_patterns(basis, y))
    ref = run_record(ss, y, R, smooth=smooth, method="sequential", block=32)
    post = run_record(ss, y, R, smooth=smooth, method="parallel", block=32)
    std = np.sqrt(np.asarray(ref.out_var))
    live = np.max(std, axis=0) > 0  # the support's dofs are 0 in both
    assert np.all(np.abs(np.asarray(post.out_mean - ref.out_mean))[:, ~live] == 0.0)
    np.testing.assert_array_less(np.abs(np.asarray(post.out_mean - ref.out_mean))[:, live],
                                 1e-9 * std[:, live])
    np.testing.assert_allclose(post.out_var[:, live], ref.out_var[:, live], rtol=1e-9)
    np.testing.assert_allclose(post.loglik, ref.loglik, rtol=1e-9)


def test_smoother_of_an_overdetermined_layout_is_ifem_fit():
    """On an over-determined layout (C4's 8 gratings, end form: 6 parameters) whose readings
    are not in the range of A (misplaced gratings; one near a neutral axis), a static noise-free
    record smoothed with tiny process noise is per-sample iFEM, G eps, and not the readings'
    fit weighted by 1/R (R proportional to eps^2: the near-zero reading dominated it)."""
    op, model, basis = _cantilever("end")
    k1, k2 = jax.random.split(jax.random.key(5))
    p = jax.random.normal(k1, (model.A.shape[1],)) * 1e-4
    eps = model.A @ p
    eps = eps * (1.0 + 0.1 * jax.random.normal(k2, eps.shape))  # off the range of A
    eps = eps.at[3].set(1e-3 * float(jnp.max(jnp.abs(eps))))
    y = jnp.tile(eps, (8, 1))
    R = noise_variances(model, y, 0.0)
    ss = state_space(model, R, Hyper(log_q=np.log(1e-6)), "rw")
    post = run_record(ss, y, R, method="sequential")
    # the diffuse prior N(0, 1e4 S) shrinks T samples of covariance S by 1e4 T / (1e4 T + 1)
    ifem = op.G @ eps * (1e4 * 8 / (1e4 * 8 + 1.0))
    scale = float(jnp.max(jnp.abs(ifem)))
    np.testing.assert_allclose(post.out_mean / scale, jnp.tile(ifem, (8, 1)) / scale, atol=1e-9)


@pytest.mark.parametrize("method", ["parallel", "sequential"])
def test_likelihood_gradient_matches_finite_differences(method):
    """d log p / d(log q, log g) of either filter equals central differences (the fit takes the
    sequential one on the CPU, records.hyper.fit_method)."""
    from jifem.records import log_likelihood
    _, model, basis = _cantilever()
    y = _record(jax.random.key(3), 16, model, missing=0.05)
    patterns = record_patterns(basis, y)

    def f(theta):
        return log_likelihood(Hyper(log_q=theta[0], log_noise=theta[1]), model, y, "irw", 2,
                              patterns, method=method)

    theta = jnp.asarray([np.log(0.1), 0.1])
    g = jax.jit(jax.grad(f))(theta)
    fj = jax.jit(f)
    h = 1e-3  # the parallel scan's round-off in log p (~1e-9 relative) rules out smaller steps
    for i in range(2):
        e = jnp.zeros(2).at[i].set(h)
        fd = (fj(theta + e) - fj(theta - e)) / (2 * h)
        np.testing.assert_allclose(g[i], fd, rtol=1e-5)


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
    """``jifem sense --smooth`` on a noisy record of the example: the same columns as per-sample
    ``sense``, means nearer the truth, a random std several times lower; readings not read (empty cells, ``--missing reconstruct``) are
    skipped in their sample and named in the status column."""
    import csv
    import pathlib

    from jifem.cli import main
    example = pathlib.Path(__file__).parent.parent / "examples" / "cantilever"
    with open(example / "strains.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    names = [h for h in rows[0] if h in set(rows[0][1:])] if rows[0][0].lower().startswith(
        ("time", "sample", "load")) else rows[0]
    first = np.asarray([float(c) for c, h in zip(rows[1], rows[0]) if h in names])
    T = 120
    load = 1.0 + 0.02 * np.sin(2 * np.pi * np.arange(T) / T)
    rng = np.random.default_rng(0)
    clean = load[:, None] * first[None, :]
    noisy = clean * (1 + 0.05 / 3 * rng.standard_normal(clean.shape))
    holes = noisy.tolist()
    holes[5][0] = holes[9][2] = holes[9][3] = ""
    for name, data in (("clean", clean.tolist()), ("noisy", noisy.tolist()), ("holes", holes)):
        with open(tmp_path / f"{name}.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(names)
            w.writerows(data)
    model = str(example / "model.toml")
    out = {}
    for tag, src, extra in (
            ("truth", "clean", []), ("ifem", "noisy", ["--uncertainty", "noise"]),
            ("smooth", "noisy", ["--smooth", "--uncertainty", "noise"]),
            ("holes", "holes", ["--smooth", "--uncertainty", "noise", "--missing",
                                "reconstruct"])):
        assert main(["sense", model, str(tmp_path / f"{src}.csv"), "-o",
                     str(tmp_path / f"{tag}.out.csv"), "--no-progress", "--chunk", "2"]
                    + extra) == 0
        with open(tmp_path / f"{tag}.out.csv", newline="") as fh:
            r = list(csv.reader(fh))
        out[tag] = (r[0], r[1:])
    h = out["ifem"][0]
    assert out["smooth"][0] == h
    assert out["holes"][0] == h + ["status"]
    status = [row[-1] for row in out["holes"][1]]
    assert status[5] == f"without {names[0]}" and status[9] == f"without {names[2]};{names[3]}"
    assert status.count("ok") == T - 2
    val = {k: np.asarray([row[:len(h)] for row in v[1]], float) for k, v in out.items()}
    v, v_std = h.index("tip.v"), h.index("tip.v_std")
    truth = val["truth"][:, v]

    def err(tag):
        return np.sqrt(np.mean((val[tag][:, v] - truth) ** 2))

    assert err("smooth") < 0.7 * err("ifem") and err("holes") < 0.7 * err("ifem")
    assert np.median(val["ifem"][:, v_std] / val["smooth"][:, v_std]) > 2.0


def test_systematic_scale_is_the_forward_model_error_over_the_first_order_std():
    """kappa = RMS error / RMS first-order std over drawn installations (1 on held dofs and
    where the errors are the smaller), and per_sample_shape's systematic part is kappa times
    the first-order one."""
    from jifem.records import per_sample_shape, systematic_scale, systematic_std
    from jifem.uncertainty import half_widths, paper_perturbation, strain_jacobian_map
    op, model, _ = _cantilever()
    frame, sites = cantilever_inverse_frame(), paper.layout_sites("C4")
    plan = make_plan(frame, sites, "distributed")
    K = strain_jacobian_map(plan, frame, sites.x, sites.theta, sites.beta)
    pert = paper_perturbation()
    widths = half_widths(pert, jnp.full(8, paper.LENGTH), 8)
    eps = jax.random.normal(jax.random.key(9), (5, 8)) * 1e-4
    s = systematic_std(op.G, K, eps, widths, pert)
    kappa = systematic_scale(op.G, K, eps, 1.5 * s, widths, pert)
    live = np.asarray(jnp.max(s, axis=0)) > 0
    np.testing.assert_allclose(np.asarray(kappa)[live], 1.5, rtol=1e-12)
    np.testing.assert_array_equal(np.asarray(kappa)[~live], 1.0)
    # a discrepancy is a variance: errors smaller than the first-order std leave it as it is
    np.testing.assert_array_equal(systematic_scale(op.G, K, eps, 0.5 * s, widths, pert), 1.0)
    sh = per_sample_shape(op.G, K, eps, widths, pert, scale=kappa)
    np.testing.assert_allclose(sh.systematic_std, 1.5 * s * live, rtol=1e-12)


def test_model_scale_from_the_model_files_loads():
    """The band's model part of a model file (``io.record_io.model_scale``): on the steel tube
    (end form, three [[loads]]: the end form's linear moment cannot follow the line load's
    quadratic one) kappa > 1 at the tip point, 1 at the nodes and never below 1; the
    cantilever example has no [[loads]]: kappa 1, and it says so."""
    import pathlib

    from jifem.io.model_file import load_model, model_operator
    from jifem.io.record_io import model_scale
    root = pathlib.Path(__file__).parent.parent / "examples"
    for name, above in (("steel-tube", True), ("cantilever", False)):
        model = load_model(root / name / "model.toml")
        op = model_operator(model)
        G = np.concatenate([op.G, np.asarray(op.G_points).reshape(-1, op.G.shape[1])])
        ms = model_scale(model, G, n_draws=16)
        n_pts = 6 * len(model.points)
        assert ms.kappa.shape == (G.shape[0],) and np.all(ms.kappa >= 1.0)
        np.testing.assert_array_equal(ms.kappa[:G.shape[0] - n_pts], 1.0)
        assert bool(np.any(ms.kappa[G.shape[0] - n_pts:] > 1.0)) == above, (name, ms.why)
        assert ("no [[loads]]" in ms.why) != above and ms.draws == (48 if above else 0)


def test_cli_sense_smooth_reports_and_sets_the_model_part(tmp_path, capsys):
    """``sense --smooth --uncertainty full --json``: ``systematic_scale`` says what was applied
    (kappa 1 on the cantilever example, which has no [[loads]], on stderr too); ``off`` and a
    given K change only the std columns, K = 2 doubling each one's systematic part."""
    import csv
    import json
    import pathlib

    from jifem.cli import main
    from jifem.io.model_file import load_model
    cant = pathlib.Path(__file__).parent.parent / "examples" / "cantilever" / "model.toml"
    names = load_model(cant).names
    rng = np.random.default_rng(1)
    eps = 1e-4 * rng.uniform(0.5, 1.5, len(names))[None, :] * (
        1 + 0.01 * rng.standard_normal((120, len(names))))
    with open(tmp_path / "r.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        w.writerows(eps.tolist())
    out = {}
    for tag, extra in (("auto", []), ("off", ["--systematic-scale", "off"]),
                       ("two", ["--systematic-scale", "2"]),
                       ("noise", ["--uncertainty", "noise"])):
        capsys.readouterr()
        unc = [] if tag == "noise" else ["--uncertainty", "full"]
        assert main(["sense", str(cant), str(tmp_path / "r.csv"), "-o",
                     str(tmp_path / f"{tag}.csv"), "--no-progress", "--chunk", "2", "--smooth",
                     "--json"] + unc + extra) == 0
        cap = capsys.readouterr()
        with open(tmp_path / f"{tag}.csv", newline="") as fh:
            rows = list(csv.reader(fh))
        out[tag] = (json.loads(cap.out), cap.err, rows[0], np.asarray(rows[1:], float))
    info, err, head, auto = out["auto"]
    assert info["samples"] == 120 and not info["systematic_scale"]["applied"]
    assert "no [[loads]]" in info["systematic_scale"]["why"] and "no [[loads]]" in err
    assert set(info["systematic_scale"]["kappa"]) == {h for h in head if h + "_std" in head}
    assert out["off"][0]["systematic_scale"]["why"].startswith("kappa 1: switched off")
    assert out["two"][0]["systematic_scale"]["applied"]
    assert out["noise"][0]["systematic_scale"] is None
    np.testing.assert_array_equal(out["off"][3], auto)
    std = [j for j, h in enumerate(head) if h.endswith("_std")]
    mean = [j for j, h in enumerate(head) if not h.endswith("_std")]
    np.testing.assert_array_equal(out["two"][3][:, mean], auto[:, mean])
    rnd2 = out["noise"][3][:, std] ** 2
    sys2 = auto[:, std] ** 2 - rnd2
    np.testing.assert_allclose(out["two"][3][:, std] ** 2, rnd2 + 4.0 * sys2, rtol=1e-6,
                               atol=1e-12)
