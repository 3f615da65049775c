import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import numpy_end_form_map, numpy_gap

from jifem import conditioning, paper
from jifem.section_fits import sensor_matrix, shear_ratios, sites_matrix

SEC, MAT = paper.section(), paper.material()
M_Y, M_Z = shear_ratios(SEC, MAT)


def _A(x, theta, beta, form="end", radius=SEC.R, m=(M_Y, M_Z)):
    return sensor_matrix(x, theta, beta, form, radius=radius, nu=MAT.nu, m_y=m[0], m_z=m[1])


def _random_layouts(n, m=6, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(132, 528, (n, m))
    th = rng.uniform(-np.pi, np.pi, (n, m))
    be = np.zeros((n, m))
    be[np.arange(n), rng.integers(0, m, n)] = np.pi / 4
    return jnp.asarray(x), jnp.asarray(th), jnp.asarray(be)


VALUE_FNS = [conditioning.eig_gap, conditioning.soft_gap, conditioning.cond, conditioning.sigma_min, conditioning.logdet,
             conditioning.soft_log_cond, conditioning.soft_sigma_min]


def test_gap_matches_numpy_on_paper_layouts():
    for name in paper.LAYOUTS:
        A = sites_matrix(paper.layout_sites(name), SEC, MAT, paper.LAYOUT_FORM[name])
        assert float(conditioning.eig_gap(A)) == pytest.approx(numpy_gap(A), rel=1e-10)


@pytest.mark.parametrize("fn", VALUE_FNS, ids=lambda f: f.__name__)
def test_jit_equals_eager_and_vmap_equals_loop(fn):
    x, th, be = _random_layouts(8)
    As = _A(x, th, be)
    eager = jnp.stack([fn(a) for a in As])
    np.testing.assert_allclose(jax.jit(jax.vmap(fn))(As), eager, rtol=1e-9)
    np.testing.assert_allclose(fn(As), eager, rtol=1e-9)  # batched input directly


def test_gap_depends_on_row_order_but_scaled_criteria_do_not():
    A = sites_matrix(paper.layout_sites("C3"), SEC, MAT, "end")
    perm = jnp.array([5, 3, 1, 0, 2, 4])
    Ap = A[perm]
    assert abs(float(conditioning.eig_gap(Ap)) - float(conditioning.eig_gap(A))) > 0.1  # order matters
    for fn in (conditioning.cond, conditioning.sigma_min, conditioning.logdet):
        assert float(fn(Ap)) == pytest.approx(float(fn(A)), rel=1e-10)


def test_gap_depends_on_length_unit_but_scaled_criteria_do_not():
    s = paper.layout_sites("C3")
    A_mm = _A(s.x, s.theta, s.beta)
    A_m = _A(s.x / 1000, s.theta, s.beta, radius=SEC.R / 1000, m=(M_Y / 1e6, M_Z / 1e6))
    assert abs(float(conditioning.eig_gap(A_m)) - float(conditioning.eig_gap(A_mm))) > 1.0
    for fn in (conditioning.cond, conditioning.sigma_min, conditioning.logdet):
        assert float(fn(A_m)) == pytest.approx(float(fn(A_mm)), rel=1e-9)


def test_gap_is_blind_to_a_near_zero_eigenvalue():
    # a well-separated spectrum with one eigenvalue at ~0 has a good gap but a huge condition number
    V = jnp.asarray(np.random.default_rng(5).normal(size=(6, 6))) + 3 * jnp.eye(6)
    A = V @ jnp.diag(jnp.array([1e-9, 10.0, 20.0, 30.0, 40.0, 50.0])) @ jnp.linalg.inv(V)
    assert float(conditioning.eig_gap(A)) == pytest.approx(10.0)
    assert float(conditioning.cond(A)) > 1e9


def test_smoothed_criteria_bound_the_true_ones():
    x, th, be = _random_layouts(20, seed=1)
    As = _A(x, th, be)
    gap, sg = conditioning.eig_gap(As), conditioning.soft_gap(As)
    assert bool(jnp.all(sg <= gap + 1e-9)) and bool(jnp.all(sg >= gap - 0.1 * np.log(15) - 1e-6))
    lc = jnp.log(conditioning.cond(As))
    slc = conditioning.soft_log_cond(As)
    assert bool(jnp.all(slc >= lc - 1e-9)) and bool(jnp.all(slc <= lc + np.log(6) / 8 + 1e-9))
    smin = conditioning.sigma_min(As)
    assert bool(jnp.all(conditioning.soft_sigma_min(As) <= smin + 1e-12))


@pytest.mark.parametrize("fn", [conditioning.soft_gap, conditioning.soft_log_cond, conditioning.soft_sigma_min,
                                conditioning.logdet], ids=lambda f: f.__name__)
def test_gradients_of_smoothed_criteria_match_finite_differences(fn):
    x, th, be = _random_layouts(3, seed=2)
    for i in range(3):
        f = lambda z: fn(_A(z[:6], z[6:], be[i]))  # noqa: E731
        z = jnp.concatenate([x[i], th[i]])
        g = jax.grad(f)(z)
        h = jnp.concatenate([jnp.full(6, 1e-3), jnp.full(6, 1e-6)])
        fd = jnp.array([(f(z.at[k].add(h[k])) - f(z.at[k].add(-h[k]))) / (2 * h[k]) for k in range(12)])
        np.testing.assert_allclose(g, fd, rtol=2e-4, atol=1e-6 * float(jnp.abs(g).max()))


@pytest.mark.parametrize("fn", [conditioning.soft_gap, conditioning.soft_log_cond, conditioning.soft_sigma_min,
                                conditioning.logdet], ids=lambda f: f.__name__)
def test_smoothed_gradients_finite_at_degenerate_points(fn):
    for A in (jnp.eye(6), jnp.diag(jnp.array([1.0, 1.0, 2.0, 2.0, 3.0, 3.0]))):
        g = jax.grad(fn)(A)
        assert bool(jnp.all(jnp.isfinite(g))), fn.__name__


def test_singular_layout_values():
    s = paper.layout_sites("C3")
    A = _A(s.x, s.theta, jnp.zeros(6))
    assert float(conditioning.cond(A)) > 1e12 or not np.isfinite(float(conditioning.cond(A)))
    assert float(conditioning.logdet(A)) < -25
    assert float(conditioning.sigma_min(A)) < 1e-6


def test_dtype_is_preserved():
    A32 = jnp.asarray(np.random.default_rng(0).normal(size=(6, 6)), jnp.float32)
    for fn in (conditioning.cond, conditioning.sigma_min, conditioning.logdet, conditioning.soft_log_cond):
        assert fn(A32).dtype == jnp.float32


def test_non_square_gap_raises():
    with pytest.raises(ValueError, match="square"):
        conditioning.eig_gap(jnp.ones((8, 6)))


@pytest.mark.parametrize("name", ["C1", "C3"])
def test_gap_of_the_paper_layouts_against_an_independent_numpy_map(name):
    """jifem's A and gap equal a numpy re-derivation with the corrected -sin(theta) on e5, and the
    paper's printed +sin(theta) (a typo, docs/reference.md section 2) gives a different gap."""
    rows = paper.LAYOUTS[name]
    A_np = numpy_end_form_map(rows)
    A = sites_matrix(paper.layout_sites(name), SEC, MAT, "end")
    np.testing.assert_allclose(A, A_np, rtol=1e-12, atol=1e-12)
    assert float(conditioning.eig_gap(A)) == pytest.approx(numpy_gap(A_np), rel=1e-10)
    typo = numpy_gap(numpy_end_form_map(rows, e5_sign=+1.0))
    if name == "C1":  # its 45-degree grating has sin(theta) != 0; C3's has sin(theta) = 0
        assert abs(typo - numpy_gap(A_np)) > 0.5 * numpy_gap(A_np)
    else:
        assert typo == pytest.approx(numpy_gap(A_np), rel=1e-12)
