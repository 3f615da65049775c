"""Perturbation model (paper eq. 29): the defaults are the paper's, keys reproduce draws, the
optional gauge-factor error and common drift act as stated, zero perturbation is the noise-free
answer (also through the robust criterion). The distributions of the misplacements and of the
strain noise are checked once, through the Monte-Carlo chain, in tests/test_studies_robustness.py."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

from jifem import paper  # noqa: E402
from jifem.uncertainty import perturbation as pert  # noqa: E402

N_DRAWS, N_SITES = 4000, 8


@pytest.fixture(scope="module")
def draws():
    return pert.draw(jax.random.key(0), N_DRAWS, N_SITES)


def test_defaults_are_the_papers():
    p = pert.Perturbation()
    assert p.dx_over_L == paper.PERTURBATION["dx_over_L"]
    assert p.dtheta == pytest.approx(np.deg2rad(9.0))
    assert p.dbeta == pytest.approx(np.deg2rad(9.0))
    assert p.noise_3sigma == 0.05
    assert p.gauge_sigma == 0.0 and p.temperature_sigma == 0.0
    assert pert.paper_perturbation(0.01, 2e-6).gauge_sigma == 0.01


def test_draws_reproducible_and_shaped(draws):
    again = pert.draw(jax.random.key(0), N_DRAWS, N_SITES)
    other = pert.draw(jax.random.key(1), N_DRAWS, N_SITES)
    np.testing.assert_array_equal(draws.u, again.u)
    assert not np.array_equal(draws.u, other.u)
    assert draws.u.shape == (N_DRAWS, N_SITES, 3) and draws.z.shape == (N_DRAWS, N_SITES)
    assert draws.tau.shape == (N_DRAWS,) and draws.u.dtype == jnp.float64
    assert draws.n_draws == N_DRAWS
    with pytest.raises(ValueError):
        pert.draw(jax.random.key(0), 0, 3)


def test_gauge_factor_and_common_temperature_drift(draws):
    eps = jnp.full((N_DRAWS, N_SITES), 2e-4)
    drift = pert.Perturbation(0.0, 0.0, 0.0, 0.0, 0.0, 1e-5)
    d = np.asarray(pert.noisy(eps, draws, drift) - eps)
    np.testing.assert_allclose(d, d[:, :1] * np.ones((1, N_SITES)))  # one drift per fibre
    assert d[:, 0].std() == pytest.approx(1e-5, rel=0.05)
    gauge = pert.Perturbation(0.0, 0.0, 0.0, 0.0, 0.02, 0.0)
    r = np.asarray(pert.noisy(eps, draws, gauge)) / 2e-4 - 1
    assert r.std() == pytest.approx(0.02, rel=0.05)
    # leading axes (load cases) broadcast
    assert pert.noisy(jnp.ones((3, N_DRAWS, N_SITES)), draws, pert.Perturbation()).shape == (
        3, N_DRAWS, N_SITES)


def test_zero_perturbation_gives_the_noise_free_answer(draws):
    sites = paper.layout_sites("C4")
    small = jax.tree_util.tree_map(lambda a: a[:5], draws)
    act = pert.perturb_sites(sites, small, pert.NO_PERTURBATION, paper.LENGTH)
    for a, b in ((act.x, sites.x), (act.theta, sites.theta), (act.beta, sites.beta)):
        np.testing.assert_array_equal(np.asarray(a), np.broadcast_to(np.asarray(b), (5, 8)))
    assert act.member.shape == (5, 8)
    eps = jax.random.normal(jax.random.key(3), (5, 8))
    np.testing.assert_array_equal(pert.noisy(eps, small, pert.NO_PERTURBATION), eps)


def test_robust_criterion_without_perturbation_is_the_noise_free_error():
    from jifem.forward.recovery import site_strains_on_chain
    from jifem.inverse import cantilever_tip_operator
    from jifem.placement import criteria
    from jifem.placement.problem import tube_problem

    tube = tube_problem("end", n_elements=10)
    rm = criteria.robust_model(tube, np.zeros(6, np.int32), jax.random.key(0),
                               estimator="montecarlo", n_draws=3, dofs=("v", "w"),
                               perturbation=pert.NO_PERTURBATION)
    sites = paper.layout_sites("C3")
    mag, ok = jax.jit(criteria.error_norm_draws)(sites, rm)
    assert bool(ok)
    op = cantilever_tip_operator(sites.x, sites.theta, sites.beta, length=paper.LENGTH,
                                 section=paper.section(), material=paper.material(), form="end")
    @jax.jit
    def reference(rm, sites):
        def one(sol, ref):
            eps = site_strains_on_chain(rm.model, sol, rm.chain, sites.x, sites.theta, sites.beta)
            return jnp.linalg.norm(op.G[1:3] @ eps - ref)
        return jax.vmap(one)(rm.solutions, rm.reference[:, 0, :])

    err = np.asarray(reference(rm, sites))
    np.testing.assert_allclose(mag, np.broadcast_to(err[:, None], mag.shape), rtol=1e-8,
                               atol=1e-9)  # every draw alike: the noise-free error
    # Load A is an end load: the end-load element is exact there.
    assert float(jnp.max(mag[0])) < 1e-8
