import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jifem import paper
from jifem import section_fits as sf
from jifem.section_fits import FORMS, basis, fit_operator, fit_parameters, section_strains, \
    sensor_matrix, shear_ratios, sites_matrix, solve_parameters
from jifem.sensors import make_sites

SEC, MAT = paper.section(), paper.material()
M_Y, M_Z = shear_ratios(SEC, MAT)


def _A(x, theta, beta, form):
    return sensor_matrix(x, theta, beta, form, radius=SEC.R, nu=MAT.nu, m_y=M_Y, m_z=M_Z)


def test_basis_encodes_equilibrium():
    # e4 = m_y e2', e5 = m_z e3' for any parameters, both forms
    for form, n in FORMS.items():
        p = jnp.asarray(np.random.default_rng(0).normal(size=n))
        e = lambda x: basis(x, form, M_Y, M_Z) @ p  # noqa: E731
        x = jnp.asarray(123.0)
        de = jax.jacfwd(e)(x)
        np.testing.assert_allclose(e(x)[3], M_Y * de[1], rtol=1e-12)
        np.testing.assert_allclose(e(x)[4], M_Z * de[2], rtol=1e-12)
        np.testing.assert_allclose(de[jnp.array([0, 5])], 0.0, atol=1e-15)


def test_m_y_value():
    expected = MAT.E * SEC.Iy / (SEC.k2z * MAT.G * SEC.A)
    assert float(M_Y) == pytest.approx(expected)


@pytest.mark.parametrize("name", sorted(paper.LAYOUTS))
def test_round_trip_strains_from_known_parameters_solve_back(name):
    form = paper.LAYOUT_FORM[name]
    A = sites_matrix(paper.layout_sites(name), SEC, MAT, form)
    p = jnp.asarray(np.random.default_rng(1).normal(size=FORMS[form])) * jnp.logspace(-6, -4, FORMS[form])
    eps = A @ p
    got = solve_parameters(A, eps)
    np.testing.assert_allclose(got, p, rtol=1e-7, atol=1e-12 * float(jnp.abs(p).max()))


def test_weighted_least_squares_with_more_gratings():
    rng = np.random.default_rng(2)
    n = 20
    x, th = rng.uniform(100, 600, n), rng.uniform(-np.pi, np.pi, n)
    be = np.where(np.arange(n) % 3 == 0, np.pi / 4, 0.0)
    A = _A(x, th, be, "distributed")
    p = rng.normal(size=8) * 1e-5
    noise = rng.normal(size=n) * 1e-7
    w = rng.uniform(0.5, 2.0, n)
    got = fit_parameters(A, A @ p + noise, w).p
    sw = np.sqrt(w)[:, None]
    A64 = np.asarray(A)
    ref = np.linalg.lstsq(sw * A64, sw[:, 0] * (A64 @ p + noise), rcond=None)[0]
    np.testing.assert_allclose(got, ref, rtol=1e-8)
    # exact data: recovers p
    np.testing.assert_allclose(fit_parameters(A, A @ p, w).p, p, rtol=1e-8)


def test_singular_layout_all_beta_zero_raises_with_condition_number():
    s = paper.layout_sites("C3")
    A = _A(s.x, s.theta, jnp.zeros(6), "end")
    with pytest.raises(ValueError, match="condition number"):
        solve_parameters(A, jnp.ones(6))
    res = jax.jit(fit_parameters)(A, jnp.ones(6))  # inside jit: a status, no NaN silently
    assert not bool(res.ok)
    assert bool(jnp.all(jnp.isnan(res.p)))


def test_fit_operator_batch_and_jit():
    A = sites_matrix(paper.layout_sites("C4"), SEC, MAT, "distributed")
    eps = jnp.asarray(np.random.default_rng(3).normal(size=(5, 8))) * 1e-4
    batch = fit_parameters(A, eps).p
    loop = jnp.stack([fit_parameters(A, e).p for e in eps])
    np.testing.assert_allclose(batch, loop, rtol=1e-12)
    op1, op2 = fit_operator(A), jax.jit(fit_operator)(A)
    np.testing.assert_allclose(op1.P, op2.P, rtol=1e-12)


def test_fit_operator_vmaps_over_layouts_and_differentiates():
    rng = np.random.default_rng(4)
    x = jnp.asarray(rng.uniform(132, 528, (4, 6)))
    th = jnp.asarray(rng.uniform(-np.pi, np.pi, (4, 6)))
    be = jnp.zeros((4, 6)).at[:, 2].set(np.pi / 4)
    As = _A(x, th, be, "end")
    vm = jax.vmap(lambda A: fit_operator(A).P)(As)
    np.testing.assert_allclose(vm, jnp.stack([fit_operator(a).P for a in As]), rtol=1e-10)
    f = lambda xx: jnp.sum(fit_operator(_A(xx, th[0], be[0], "end")).P[:, 0] ** 2)  # noqa: E731
    g = jax.grad(f)(x[0])
    h = 1e-4
    fd = jnp.array([(f(x[0].at[i].add(h)) - f(x[0].at[i].add(-h))) / (2 * h) for i in range(6)])
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-12 * float(jnp.abs(g).max()))


def test_section_strains_from_parameters():
    p = jnp.arange(1.0, 9.0)
    x = jnp.array([0.0, 10.0])
    e = section_strains(p, x, "distributed", 2.0, 3.0)
    np.testing.assert_allclose(e[1], [1, 2 * 100 + 3 * 10 + 4, 5 * 100 + 6 * 10 + 7,
                                      2 * (2 * 2 * 10 + 3), 3 * (2 * 5 * 10 + 6), 8])


def test_unknown_form_raises():
    with pytest.raises(ValueError, match="form"):
        basis(1.0, "cubic", 1.0, 1.0)
    with pytest.raises(ValueError):
        make_sites([], [], [])


def _svd_operands(jaxpr):
    """Shapes of every svd operand in a jaxpr, sub-jaxprs (loops, custom rules) included."""
    out = []
    for eqn in jaxpr.eqns:
        if eqn.primitive.name == "svd":
            out.append(tuple(eqn.invars[0].aval.shape))
        for p in eqn.params.values():
            for sub in (p if isinstance(p, (list, tuple)) else [p]):
                inner = getattr(sub, "jaxpr", sub)
                if hasattr(inner, "eqns"):
                    out += _svd_operands(inner)
    return out


def test_the_fit_status_never_runs_a_batched_svd():
    """Under vmap the status SVD is a loop of single-matrix SVDs (jaxlib's batched SVD waits on
    XLA's CPU pool from inside it and hung a frame search on 2 cores), with the same values, and
    it adds nothing to the gradient."""
    A = jax.random.normal(jax.random.key(1), (2, 3, 18, 8))
    fit = jax.vmap(jax.vmap(sf.fit_operator))
    shapes = _svd_operands(jax.make_jaxpr(fit)(A).jaxpr)
    assert shapes and all(len(s) == 2 for s in shapes), shapes
    B = np.asarray(A) / np.linalg.norm(np.asarray(A), axis=-2, keepdims=True)  # unit columns
    s = np.linalg.svd(B, compute_uv=False)
    np.testing.assert_allclose(np.asarray(fit(A).cond), s[..., 0] / s[..., -1], rtol=1e-10)
    g = jax.grad(lambda a: jnp.sum(jax.vmap(jax.vmap(lambda b: sf.fit_operator(b).P))(a) ** 2))(A)
    assert np.all(np.isfinite(np.asarray(g)))
