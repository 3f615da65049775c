"""Proximal epigraph steps for max-min objectives (jifem.optim.maxmin)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import minimize

from jifem import conditioning, eig
from jifem.optim import maxmin as mm
from jifem.placement import space as lay
from jifem.placement import registry

END = registry.make_problem("end")
SPACE6 = lay.tube_space(6)


def _check_simplex_qp(d, G, rho, newton="cholesky"):
    """dual_weights against SLSQP on min_{lam in simplex} lam . d + rho/2 |G^T lam|^2."""
    lam = np.asarray(mm.dual_weights(jnp.asarray(d), jnp.asarray(G), rho, newton=newton))
    k = d.shape[0]
    obj = lambda v: v @ d + rho / 2 * np.sum((G.T @ v) ** 2)  # noqa: E731
    ref = minimize(obj, np.ones(k) / k, method="SLSQP", bounds=[(0, 1)] * k,
                   constraints=[{"type": "eq", "fun": lambda v: v.sum() - 1}],
                   options=dict(ftol=1e-15, maxiter=1000))
    assert np.all(np.isfinite(lam)) and abs(lam.sum() - 1) < 1e-12 and lam.min() >= 0
    assert obj(lam) <= obj(ref.x) + 1e-9 * abs(obj(ref.x))


@pytest.mark.parametrize("newton", sorted(mm.NEWTON))
def test_dual_weights_solve_the_simplex_qp(newton):
    rng = np.random.default_rng(0)
    d = 100.0 + rng.normal(size=8) * 1e-2
    G = rng.normal(size=(8, 5)) * 400.0  # badly conditioned, as on the gap
    _check_simplex_qp(d, G, 1e-5, newton)


def test_dual_weights_with_tied_pieces():
    """Conjugate eigenvalue pairs give equal pieces with equal gradients: the Newton systems are
    then nearly singular, and the weights must still solve the QP (no NaN, no uniform
    fallback)."""
    rng = np.random.default_rng(2)
    d = 1.0 + rng.uniform(size=6) * 1e-3
    G = rng.normal(size=(6, 5)) * 300.0
    _check_simplex_qp(np.concatenate([d, d]), np.concatenate([G, G]), 1e-4)  # every piece twice


def test_dual_weights_converged_in_the_default_iterations():
    """On the gap's own QPs (8 gratings, random layouts: the 12 closest pairs, box-scaled
    gradients) the default Newton budget reaches the value of a much longer run; and the Newton
    systems' Cholesky solve equals a dense solve."""
    space = lay.tube_space(8)
    problem = registry.make_problem("distributed")
    lo, hi = lay.bounds(space)
    z = lo + (hi - lo) * jax.random.uniform(jax.random.key(0), (64, space.n_dims))

    def pieces(z):
        w, _ = conditioning.eigenvalues(registry.matrix(lay.decode(z, space, 0), problem))
        return jnp.sqrt(eig.pair_sq_distances(w))

    # jitted: one compilation each instead of one per operation (eager vmap)
    d = jax.jit(jax.vmap(pieces))(z)
    G = jax.jit(jax.vmap(jax.jacfwd(pieces)))(z) * (hi - lo)
    idx = jnp.argsort(d, axis=-1)[:, :mm.N_ACTIVE]
    d, G = jnp.take_along_axis(d, idx, -1), jnp.take_along_axis(G, idx[..., None], 1)
    rho = jnp.full((64,), 1e-3)

    def value(lam):
        return jnp.sum(lam * d, -1) + rho / 2 * jnp.sum(jnp.einsum("bk,bkn->bn", lam, G) ** 2, -1)

    lam = jax.vmap(mm.dual_weights)(d, G, rho)
    ref = jax.vmap(lambda a, b, r: mm.dual_weights(a, b, r, 3 * mm.QP_ITERATIONS))(d, G, rho)
    assert np.all(np.asarray(value(lam) - value(ref)) <= 1e-6 * np.abs(np.asarray(value(ref))))
    A = np.random.default_rng(0).normal(size=(mm.N_ACTIVE, mm.N_ACTIVE))
    M = A @ A.T + 0.1 * np.eye(mm.N_ACTIVE)  # condition number about 1e4
    R = np.asarray(jax.random.normal(jax.random.key(1), (mm.N_ACTIVE, 2)))
    # jitted, as dual_weights runs it (eager, its unrolled loops compile op by op: seconds)
    X = jax.jit(mm._cholesky_solve)(jnp.asarray(M), jnp.asarray(R))
    np.testing.assert_allclose(np.asarray(X), np.linalg.solve(M, R), rtol=1e-9)


def test_maxmin_climbs_the_gap_and_never_decreases():
    lo, hi = lay.bounds(SPACE6)

    def pieces(z, c):
        w, _ = conditioning.eigenvalues(registry.matrix(lay.decode(z, SPACE6, c), END))
        return jnp.sqrt(eig.pair_sq_distances(w))

    z0 = lo + (hi - lo) * jax.random.uniform(jax.random.key(5), (3, SPACE6.n_dims))
    c0 = jnp.array([0, 2, 5])
    st = mm.maxmin_init_jit(pieces, z0, c0, lo, hi)
    v0 = np.asarray(st.value)
    np.testing.assert_allclose(v0, np.min(np.asarray(jax.vmap(pieces)(z0, c0)), axis=1))
    periodic = jnp.arange(SPACE6.n_dims) >= SPACE6.n_sensors
    prev = v0
    for _ in range(3):
        st = mm.maxmin_continue(st, pieces, c0, mm.MaxMinParams(), lo, hi, periodic, n_steps=20)
        assert np.all(np.asarray(st.value) >= prev)
        prev = np.asarray(st.value)
    assert np.all(prev > v0)  # every start climbed
    x = mm.maxmin_position(st, lo, hi)
    np.testing.assert_allclose(np.min(np.asarray(jax.vmap(pieces)(x, c0)), axis=1), prev,
                               rtol=1e-12)


def test_place_epigraph_polish_reproducible_never_worse_and_stopped_by_threshold():
    from jifem.placement import EpigraphConfig, RefineConfig, SwarmConfig
    from jifem.placement.search import place

    args = dict(swarm=SwarmConfig(4, 8, 10), refine=RefineConfig(steps=0))
    epi = EpigraphConfig(steps=10, n_starts=4)
    plain = place(jax.random.key(2), "gap", END, SPACE6, **args)
    a = place(jax.random.key(2), "gap", END, SPACE6, epigraph=epi, **args)
    b = place(jax.random.key(2), "gap", END, SPACE6, epigraph=epi, **args)
    assert a.value == b.value and np.array_equal(np.asarray(a.z), np.asarray(b.z))
    assert a.pso_value == plain.pso_value and a.value >= plain.value - 1e-9
    assert a.value > a.pso_value  # the epigraph steps climbed
    # a threshold between the swarms' value and the polished one stops the epigraph rounds
    cut = 0.5 * (a.pso_value + a.value)
    stop = place(jax.random.key(2), "gap", END, SPACE6, epigraph=epi, threshold=cut, **args)
    assert stop.reached and stop.value >= cut and stop.evaluations < a.evaluations
