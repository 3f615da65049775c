"""The Fisher criteria (D-, A-, E-optimal): closed forms on a tiny map, invariances, the noise
model's scaling and the registry entries on the paper's layouts; the greedy D-optimal pick and
the swarms it seeds (``init="greedy"``)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

from jifem import conditioning as cn  # noqa: E402
from jifem import paper  # noqa: E402
from jifem.placement import greedy, registry  # noqa: E402
from jifem.placement import space as sp  # noqa: E402
from jifem.placement.configs import SwarmConfig  # noqa: E402
from jifem.placement.search import place  # noqa: E402


def test_closed_form_on_a_diagonal_map():
    a = np.array([2.0, 0.5, 3.0])
    W = jnp.asarray(np.vstack([np.diag(a), np.zeros((1, 3))]))  # a zero row adds nothing
    assert float(cn.fisher_d(W)) == pytest.approx(np.sum(np.log(a**2)), rel=1e-12)
    assert float(cn.fisher_a(W)) == pytest.approx(np.sum(1 / a**2), rel=1e-12)
    assert float(cn.fisher_e(W)) == pytest.approx(0.25, rel=1e-12)
    soft = float(cn.soft_fisher_e(W))
    assert 0.25 / 3 ** (1 / 8) - 1e-12 <= soft <= 0.25 + 1e-12
    singular = W.at[1, 1].set(0.0)
    assert float(cn.fisher_d(singular)) == -np.inf and float(cn.fisher_a(singular)) == np.inf
    assert float(cn.fisher_e(singular)) == 0.0 and float(cn.soft_fisher_e(singular)) == 0.0


def test_rows_rotated_or_permuted_change_nothing():
    W = jax.random.normal(jax.random.key(0), (7, 4))
    Q, _ = jnp.linalg.qr(jax.random.normal(jax.random.key(1), (7, 7)))
    for f in (cn.fisher_d, cn.fisher_a, cn.fisher_e):
        v = float(f(W))
        assert float(f(Q @ W)) == pytest.approx(v, rel=1e-10)
        assert float(f(W[::-1])) == pytest.approx(v, rel=1e-12)


def test_registry_whitens_by_the_noise_and_the_parameter_scales():
    sites = paper.layout_sites("C3")
    p1 = registry.make_problem("end")
    p2 = registry.make_problem("end", strain_sigma=2e-6)
    v1, v2 = (registry.evaluate_all(sites, p, ("d_optimal", "a_optimal", "e_optimal"))
              for p in (p1, p2))
    assert v2["d_optimal"] == pytest.approx(v1["d_optimal"] - 6 * np.log(4.0), rel=1e-12)
    assert v2["a_optimal"] == pytest.approx(4 * v1["a_optimal"], rel=1e-12)
    assert v2["e_optimal"] == pytest.approx(v1["e_optimal"] / 4, rel=1e-12)
    # the same value by hand: F = S^-1 A^T A S^-1 / sigma_ue^2, S the RMS surface strain
    A = np.asarray(registry.matrix(sites, p1))
    S = np.asarray(registry.parameter_scales(p1))
    F = (A / S).T @ (A / S)
    assert v1["a_optimal"] == pytest.approx(np.trace(np.linalg.inv(F)), rel=1e-10)
    # the scales do not depend on the layout: a whole-surface RMS of sensor_matrix's columns
    assert S.shape == (6,) and np.all(S > 0)
    with pytest.raises(ValueError, match="strain_sigma must be > 0"):
        registry.make_problem("end", strain_sigma=0.0)


def test_fisher_criteria_prefer_the_papers_c3_to_its_c1():
    c1, c3 = paper.layout_sites("C1"), paper.layout_sites("C3")
    p = registry.make_problem("end")
    names = ("d_optimal", "a_optimal", "e_optimal")
    v1, v3 = registry.evaluate_all(c1, p, names), registry.evaluate_all(c3, p, names)
    assert v3["d_optimal"] > v1["d_optimal"] and v3["e_optimal"] > v1["e_optimal"]
    assert v3["a_optimal"] < v1["a_optimal"]


def test_greedy_pick_keeps_the_rule_and_beats_c3_in_d_optimality():
    p, space = registry.make_problem("end"), sp.tube_space(6, "end")
    s = greedy.greedy_d_optimal(p, space)
    beta = np.degrees(np.asarray(s.beta))
    assert np.sum(np.isclose(beta, 45.0)) == 1 and np.sum(np.isclose(beta, 0.0)) == 5
    x = np.asarray(s.x) / paper.LENGTH
    assert np.all((x >= 0.2 - 1e-12) & (x <= 0.8 + 1e-12)) and np.all(np.diff(x) >= 0)
    d = registry.evaluate_all(s, p, ("d_optimal",))["d_optimal"]
    assert d > registry.evaluate_all(paper.layout_sites("C3"), p, ("d_optimal",))["d_optimal"]


def test_greedy_seed_is_a_particle_of_every_swarm():
    p, space = registry.make_problem("end"), sp.tube_space(6, "end")
    res = place(jax.random.key(3), "cond", p, space, swarm=SwarmConfig(2, 3, 1), init="greedy")
    seed_cond = registry.evaluate_all(greedy.greedy_d_optimal(p, space), p, ("cond",))["cond"]
    assert np.all(res.history[:, 0] <= seed_cond * (1 + 1e-9))  # minimised: never worse
    with pytest.raises(ValueError, match="unknown init 'qr'"):
        place(jax.random.key(3), "cond", p, space, swarm=SwarmConfig(1, 2, 1), init="qr")
