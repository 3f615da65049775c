"""Tests of jifem.eig: the batched jnp eigenvalue kernel against LAPACK, flags, transforms, grads."""

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from jifem.eig import eigvals, eigvals_lapack, gap_error_bound, min_gap  # noqa: E402
from jifem.eig.condition import balanced  # noqa: E402
from jifem import paper  # noqa: E402
from jifem.section_fits import sensor_matrix, shear_ratios  # noqa: E402

# --- application-like matrices: the library's own sensor map on the paper's tube -------------
L_BEAM = paper.LENGTH
C1, C2, C3, C4 = (paper.LAYOUTS[k] for k in ("C1", "C2", "C3", "C4"))
_M_Y, _M_Z = shear_ratios(paper.section(), paper.material())


def build(x, th, b, form):
    """Square sensor map A (..., form, form): row i is T(theta_i, beta_i) @ H(x_i)."""
    return np.asarray(sensor_matrix(x, th, b, "end" if form == 6 else "distributed",
                                    radius=paper.RADIUS, nu=paper.POISSON, m_y=_M_Y, m_z=_M_Z))


def random_layouts(rng, n, form):
    x = rng.uniform(132, 528, (n, form))
    th = rng.uniform(-np.pi, np.pi, (n, form))
    b = np.zeros((n, form))
    b[np.arange(n), rng.integers(0, form, n)] = np.pi / 4
    return build(x, th, b, form)


def named(layout, form):
    a = np.array(layout, float)
    return build(a[:, 0] * L_BEAM, np.deg2rad(a[:, 1]), np.deg2rad(a[:, 2]), form)


def gap_np(w):
    d = np.abs(w[..., :, None] - w[..., None, :])
    iu = np.triu_indices(w.shape[-1], 1)
    return d[..., iu[0], iu[1]].min(-1)


def similar(rng, blocks):
    """Random well-conditioned similarity transform of a block-diagonal real matrix."""
    m = blocks.shape[-1]
    q, _ = np.linalg.qr(rng.normal(size=(m, m)))
    s = q @ np.diag(rng.uniform(0.5, 2.0, m))
    return s @ blocks @ np.linalg.inv(s)


def special_matrices(rng):
    """(matrix, exact eigenvalues) pairs: complex pairs, repeated, near-repeated, 6 decades."""
    out = []
    rot = np.zeros((6, 6))
    for k, (a, b) in enumerate([(1.0, 2.0), (-3.0, 0.5), (0.2, 7.0)]):
        rot[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[a, b], [-b, a]]
    out.append((similar(rng, rot), np.array([1 + 2j, 1 - 2j, -3 + 0.5j, -3 - 0.5j, 0.2 + 7j, 0.2 - 7j])))
    lam = np.array([1.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    out.append((similar(rng, np.diag(lam)), lam))
    lam = np.array([1.0, 1.0 + 1e-7, 2.0, 3.0, 4.0, 4.0 + 1e-6])
    out.append((similar(rng, np.diag(lam)), lam))
    lam = np.logspace(-3, 3, 6)
    out.append((similar(rng, np.diag(lam)), lam))
    lam = np.array([-1e3, -1.0, 1e-3, 0.5, 20.0, 700.0])
    d = np.array([1.0, 1e3, 1e3, 1.0, 1e-3, 1.0])  # badly scaled columns, as with mm units
    out.append((similar(rng, np.diag(lam)) * d / d[:, None], lam))
    return out


N_RANDOM = 10_000


@pytest.fixture(scope="module")
def batch6():
    """10^4 random 6 x 6 layouts, then C1, C3 and the special matrices: one compile."""
    rng = np.random.default_rng(0)
    specials = special_matrices(rng)
    a = np.concatenate(
        [random_layouts(rng, N_RANDOM, 6), named(C1, 6)[None], named(C3, 6)[None]]
        + [s[0][None] for s in specials]
    )
    w, ok = eigvals(jnp.asarray(a))
    return a, np.asarray(w), np.asarray(ok), specials


@pytest.fixture(scope="module")
def batch8():
    rng = np.random.default_rng(1)
    a = np.concatenate([random_layouts(rng, N_RANDOM, 8), named(C2, 8)[None], named(C4, 8)[None]])
    w, ok = eigvals(jnp.asarray(a))
    return a, np.asarray(w), np.asarray(ok)


def test_gap_of_6x6_layouts_agrees_with_lapack_and_disagreements_are_flagged(batch6):
    a, w, ok, _ = batch6
    g, g_ref = gap_np(w[:N_RANDOM]), gap_np(np.linalg.eigvals(a[:N_RANDOM]))
    agree = np.abs(g - g_ref) <= 1e-9 * g_ref
    assert agree.mean() >= 0.999
    assert np.all(agree | ~ok[:N_RANDOM])  # every disagreement is flagged


def test_gap_of_8x8_layouts_agrees_with_lapack_to_its_own_reproducibility(batch8):
    # With eigenvalues from 1e-2 to 1e6, LAPACK's gap is reproducible only to ~1e-8: LAPACK on A
    # and on A^T (same spectrum) differ by more than 1e-9 in ~3 % of these layouts. The kernel
    # is at least as close to LAPACK as LAPACK is to itself.
    a, w, ok = batch8
    ok = ok[:N_RANDOM]
    ref = np.linalg.eigvals(a[:N_RANDOM])
    g, g_ref = gap_np(w[:N_RANDOM]), gap_np(ref)
    g_t = gap_np(np.linalg.eigvals(np.swapaxes(a[:N_RANDOM], -1, -2)))
    rel = np.abs(g - g_ref) / g_ref
    rel_lapack = np.abs(g_t - g_ref) / g_ref
    assert ok.mean() >= 0.999
    assert (rel <= 1e-9).mean() >= (rel_lapack <= 1e-9).mean()
    assert (rel[ok] <= 1e-6).mean() >= 0.999
    assert np.all(rel[ok] <= 1e-4)


def test_every_disagreement_with_lapack_lies_within_twice_the_gap_error_bound(batch6, batch8):
    # Two backward-stable solvers may differ by up to twice the first-order bound; so may LAPACK
    # on A and on A^T. A disagreement beyond 1e-9 is therefore always flagged by the bound.
    bound_fn = jax.jit(gap_error_bound)
    for a, w, ok in [(batch6[0][:N_RANDOM], batch6[1][:N_RANDOM], batch6[2][:N_RANDOM]),
                     (batch8[0][:N_RANDOM], batch8[1][:N_RANDOM], batch8[2][:N_RANDOM])]:  # fmt: skip
        bound = np.asarray(bound_fn(jnp.asarray(a), jnp.asarray(w)))
        g, g_ref = gap_np(w), gap_np(np.linalg.eigvals(a))
        g_t = gap_np(np.linalg.eigvals(np.swapaxes(a, -1, -2)))
        assert ok.all() and np.all(np.isfinite(bound)) and np.all(bound > 0)
        assert np.all(np.abs(g - g_ref) <= 2 * bound)
        assert np.all(np.abs(g_t - g_ref) <= 2 * bound)
        flagged = 2 * bound > 1e-9 * g_ref
        assert np.all((np.abs(g - g_ref) <= 1e-9 * g_ref) | flagged)
    # measured: 1.2 % of the 6 x 6 gaps are not certain to 1e-9, so the bound is not vacuous there
    assert (2 * np.asarray(bound_fn(jnp.asarray(batch6[0][:N_RANDOM]), jnp.asarray(batch6[1][:N_RANDOM])))
            > 1e-9 * gap_np(batch6[1][:N_RANDOM])).mean() < 0.03  # fmt: skip


def test_gap_error_bound_closed_form_and_lapack_condition_numbers():
    eps = np.finfo(float).eps
    bound_fn = jax.jit(gap_error_bound)  # eager, its inverse iterations compile op by op: 10 s
    # [[1, 1], [-0.75, 3]] (already balanced): eigenvalues 1.5 and 2.5, right vectors (2, 1),
    # (2, 3), left vectors (3, -2), (1, -2): s = 4 / sqrt(65) for both; ||B||_F^2 = 11.5625
    a = jnp.array([[1.0, 1.0], [-0.75, 3.0]])
    np.testing.assert_allclose(float(bound_fn(a, jnp.array([1.5 + 0j, 2.5 + 0j]))),
                               2 * eps * np.sqrt(11.5625) * np.sqrt(65) / 2, rtol=1e-9)  # fmt: skip
    # non-normal matrices: m eps ||B||_F (1 / s_j + 1 / s_k) with LAPACK's eigenvectors of B
    rng = np.random.default_rng(7)
    a = rng.normal(size=(50, 5, 5)) + np.triu(rng.normal(size=(50, 5, 5)) * 5, 1)
    w = np.linalg.eigvals(a)
    got = np.asarray(bound_fn(jnp.asarray(a), jnp.asarray(w)))
    b = np.asarray(balanced(jnp.asarray(a)))
    wb, xr = np.linalg.eig(b)
    yl = np.conj(np.linalg.inv(xr)).swapaxes(-1, -2)  # columns: y_i with y_i^H B = w_i y_i^H
    s = np.abs(np.sum(np.conj(yl) * xr, axis=-2)) / (np.linalg.norm(yl, axis=-2)
                                                     * np.linalg.norm(xr, axis=-2))  # fmt: skip
    iu = np.triu_indices(5, 1)
    p = np.abs(wb[:, iu[0]] - wb[:, iu[1]]).argmin(-1)
    r = np.arange(50)
    want = 5 * eps * np.linalg.norm(b, axis=(-2, -1)) * (1 / s[r, iu[0][p]] + 1 / s[r, iu[1][p]])
    np.testing.assert_allclose(got, want, rtol=1e-6)
    with pytest.raises(ValueError, match="m >= 2"):
        gap_error_bound(jnp.ones((3, 3)), jnp.ones(2))


def test_named_layouts_match_lapack(batch6, batch8):
    a6, w6, ok6, _ = batch6
    a8, w8, ok8 = batch8
    for a, w, ok in [(a6[N_RANDOM : N_RANDOM + 2], w6[N_RANDOM : N_RANDOM + 2], ok6),
                     (a8[N_RANDOM:], w8[N_RANDOM:], ok8)]:  # fmt: skip
        np.testing.assert_allclose(gap_np(w), gap_np(np.linalg.eigvals(a)), rtol=1e-9)
    assert ok6[N_RANDOM : N_RANDOM + 2].all() and ok8[N_RANDOM:].all()
    assert 1.0 < gap_np(w6[N_RANDOM + 1]) < 100.0  # C3: "tens" (the paper printed 11.45)


def _match(w, lam):
    """Distance of each exact eigenvalue to the nearest computed one."""
    return np.abs(lam[:, None] - w[None, :]).min(axis=1)


def test_complex_pairs_repeated_and_spread_eigenvalues(batch6):
    _, w, ok, specials = batch6
    ws = w[N_RANDOM + 2 :]
    assert ok[N_RANDOM + 2 :].all()
    (pairs, lam_p), (rep, lam_r), (near, lam_n), (spread, lam_s), (scaled, lam_c) = specials
    np.testing.assert_array_less(_match(ws[0], lam_p), 1e-12 * 10)
    np.testing.assert_allclose(np.sort(ws[0].imag), np.sort(-ws[0].imag), atol=1e-12)  # conj
    assert np.abs(ws[1].imag).max() < 1e-6  # a repeated real eigenvalue stays real
    np.testing.assert_array_less(_match(ws[1], lam_r), 1e-7)
    np.testing.assert_array_less(_match(ws[2], lam_n), 1e-7)
    np.testing.assert_allclose(gap_np(ws[2]), 1e-7, rtol=1e-3)
    for wk, lam in [(ws[3], lam_s), (ws[4], lam_c)]:  # six decades: relative accuracy each
        np.testing.assert_array_less(_match(wk, lam) / np.abs(lam), 1e-9)


def test_jit_equals_no_jit_and_any_batch_shape(batch6):
    a = jnp.asarray(batch6[0][:64])
    w, ok = eigvals(a)
    wj, okj = jax.jit(eigvals)(a)
    np.testing.assert_allclose(np.asarray(wj), np.asarray(w), rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(okj, ok)
    w4, ok4 = eigvals(a.reshape(4, 16, 6, 6))  # same (n, m): no new compile
    assert w4.shape == (4, 16, 6) and ok4.shape == (4, 16)
    np.testing.assert_array_equal(np.asarray(w4).reshape(64, 6), np.asarray(w))


def test_vmap_equals_loop(batch6):
    # slices of 64: the shape test_jit_equals_no_jit_and_any_batch_shape compiled (the kernel
    # takes seconds to compile per batch shape)
    a = jnp.asarray(batch6[0][:128]).reshape(2, 64, 6, 6)
    wv, okv = jax.vmap(eigvals)(a)
    for i in range(2):
        wi, oki = eigvals(a[i])
        np.testing.assert_allclose(np.asarray(wv[i]), np.asarray(wi), rtol=1e-13, atol=1e-13)
        np.testing.assert_array_equal(okv[i], oki)


def _gap_sum(a):
    return jnp.sum(min_gap(eigvals(a)[0]))


def _batch64(batch6, head):
    """``head`` (k, 6, 6), then the first 64 - k random layouts: the batch shape that
    test_jit_equals_no_jit_and_any_batch_shape compiles (the kernel compiles per batch shape)."""
    return jnp.asarray(np.concatenate([head, batch6[0][: 64 - len(head)]]))


def test_gradient_of_min_gap_matches_finite_differences(batch6):
    rng = np.random.default_rng(3)
    a = _batch64(batch6, np.stack([named(C1, 6), named(C3, 6), random_layouts(rng, 1, 6)[0]]))
    d = jnp.asarray(rng.normal(size=a.shape)) * jnp.abs(a)  # relative perturbation direction
    g = jax.grad(_gap_sum)(a)
    _, jvp = jax.jvp(_gap_sum, (a,), (d,))
    gaps = lambda x: min_gap(eigvals(x)[0])  # noqa: E731
    for i in range(3):  # C1, C3, the random layout: each one's gap by central differences
        di = d * (jnp.arange(a.shape[0]) == i)[:, None, None]
        h = 1e-6
        fd = (gaps(a + h * di)[i] - gaps(a - h * di)[i]) / (2 * h)
        np.testing.assert_allclose(float(jnp.sum(g * di)), float(fd), rtol=1e-5)
    np.testing.assert_allclose(float(jvp), float(jnp.sum(g * d)), rtol=1e-10)


def test_gradient_is_finite_at_repeated_eigenvalues(batch6):
    jordan = np.diag([2.0, 2.0, 2.0, 3.0, 4.0, 5.0]) + np.diag([1.0, 1.0, 0, 0, 0], 1)
    a = _batch64(batch6, np.stack([np.diag([1.0, 1.0, 2.0, 3.0, 4.0, 5.0]), jordan, np.eye(6)]))
    g = jax.grad(_gap_sum)(a)
    assert np.all(np.isfinite(np.asarray(g)))


def _lapack_gap_sum(a):
    return jnp.sum(min_gap(eigvals_lapack(a)[0]))


@pytest.mark.parametrize("m", [6, 8])
def test_lapack_derivative_matches_finite_differences_and_jax_rule(m):
    rng = np.random.default_rng(4)
    a = jnp.asarray(random_layouts(rng, 3, m))
    d = jnp.asarray(rng.normal(size=a.shape)) * jnp.abs(a)
    g = jax.grad(_lapack_gap_sum)(a)
    h = 1e-6
    fd = (_lapack_gap_sum(a + h * d) - _lapack_gap_sum(a - h * d)) / (2 * h)
    np.testing.assert_allclose(float(jnp.sum(g * d)), float(fd), rtol=1e-5)
    # the Jacobian of the eigenvalues equals JAX's own rule for eigvals
    w_of = lambda x: eigvals_lapack(x)[0]  # noqa: E731
    j_ours = jax.jvp(w_of, (a,), (d,))[1]
    j_jax = jax.jvp(jnp.linalg.eigvals, (a,), (d,))[1]
    np.testing.assert_allclose(np.asarray(j_ours), np.asarray(j_jax), rtol=1e-8, atol=1e-10)


def test_lapack_derivative_is_finite_at_repeated_eigenvalues():
    jordan = np.diag([2.0, 2.0, 2.0, 3.0, 4.0, 5.0]) + np.diag([1.0, 1.0, 0, 0, 0], 1)
    a = jnp.asarray(np.stack([np.diag([1.0, 1.0, 2.0, 3.0, 4.0, 5.0]), jordan]))
    g = jax.grad(lambda x: jnp.sum(jnp.abs(eigvals_lapack(x)[0])))(a)
    assert np.all(np.isfinite(np.asarray(g)))


def test_lowering_has_no_lapack_call_or_callback():
    x = jnp.ones((8, 6, 6)) + jnp.eye(6)
    text = jax.jit(eigvals).lower(x).as_text().lower()
    assert "lapack" not in text and "callback" not in text and "custom_call" not in text
    assert "lapack" in jax.jit(eigvals_lapack).lower(x).as_text().lower()  # the test can see one


def test_float32_runs(batch6):
    a = batch6[0][:256]
    w, ok = eigvals(jnp.asarray(a, jnp.float32))
    assert w.dtype == jnp.complex64 and ok.dtype == jnp.bool_
    rel = np.abs(gap_np(np.asarray(w)) - gap_np(np.linalg.eigvals(a))) / gap_np(np.linalg.eigvals(a))
    assert np.asarray(ok).mean() > 0.95
    assert np.median(rel[np.asarray(ok)]) < 1e-3


@pytest.mark.parametrize("m", [2, 3, 5])  # m = 12 works but compiles for ~3 min (see README_eig)
def test_other_sizes_match_lapack(m):
    rng = np.random.default_rng(m)
    a = rng.normal(size=(32, m, m)) * np.logspace(-2, 2, m)  # badly scaled columns
    w, ok = eigvals(jnp.asarray(a))
    assert np.asarray(ok).all()
    ref = np.linalg.eigvals(a)
    for wi, ri in zip(np.asarray(w), ref):
        np.testing.assert_array_less(_match(wi, ri), 1e-9 * np.abs(ri).max())


def test_tiny_budget_flags_unconverged_matrices(batch6):
    a = batch6[0][:512]
    w, ok = eigvals(jnp.asarray(a), max_sweeps=3)
    ok = np.asarray(ok)
    assert 0 < ok.sum() < ok.size
    ref = np.linalg.eigvals(a[ok])
    np.testing.assert_allclose(gap_np(np.asarray(w)[ok]), gap_np(ref), rtol=1e-8)


def test_min_gap_and_lapack_wrapper():
    w = jnp.array([[0.0, 3.0, 1.0 + 1.0j], [2.0, 2.0, 5.0]])
    np.testing.assert_allclose(min_gap(w), [np.sqrt(2.0), 0.0])
    assert np.all(np.isfinite(np.asarray(jax.grad(lambda x: min_gap(x).sum())(jnp.real(w)))))
    wl, okl = eigvals_lapack(jnp.eye(3)[None])
    assert wl.shape == (1, 3) and okl.shape == (1,) and bool(okl[0])
    wm, okm = eigvals(jnp.eye(3)[None], method="lapack")
    np.testing.assert_array_equal(np.asarray(wm), np.asarray(wl))


@pytest.mark.parametrize(
    "bad, kwargs", [(np.ones((3, 4)), {}), (np.ones(3), {}), (np.eye(3), {"method": "x"})]
)
def test_bad_input_raises(bad, kwargs):
    with pytest.raises(ValueError):
        eigvals(bad, **kwargs)
