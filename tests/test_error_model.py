"""Analytic error model (jifem.uncertainty.moments) against the Monte Carlo, and the per-entry
criteria."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from jifem import paper
from jifem.placement import criteria as rc
from jifem.placement import registry
from jifem.placement import space as lay
from jifem.placement.problem import tube_problem
from jifem.placement import CorrectedConfig, SwarmConfig
from jifem.placement.search import place_robust
from jifem.studies import cantilever as study
from jifem.uncertainty import moments as em
from jifem.uncertainty import perturbation as pert
from jifem.uncertainty import sampling as mc
from jifem.uncertainty import statistics as ust

N_ELEMENTS = 40  # same total loads as the paper's 200 (quick)


@pytest.fixture(scope="module")
def reference():
    return study.cantilever_reference(N_ELEMENTS)


_moments = jax.jit(em.setup_moments, static_argnames=("method", "order"))


@pytest.mark.parametrize("name", ["C1", "C3", "C2", "C4"])
def test_analytic_std_matches_monte_carlo(reference, name):
    """std of tip v, w within 10 % of a 1000-draw Monte Carlo (sampling error ~2.2 %), loads A-C."""
    p = pert.Perturbation()
    for case in "ABC":
        setup = study.cantilever_setup(reference, case, paper.layout_sites(name),
                                       paper.LAYOUT_FORM[name])
        err = np.asarray(study.run_robustness(jax.random.key(3), setup, p, 1000).errors)
        mom = _moments(setup, p)
        np.testing.assert_allclose(np.asarray(mom.std)[1:3], err.std(0)[1:3], rtol=0.10)
        np.testing.assert_allclose(np.asarray(mom.bias)[1:3], err.mean(0)[1:3],
                                   atol=0.1 * float(err.std(0)[1:3].max()))


def test_taylor_first_order_misses_the_shear_staircase(reference):
    """Under nodal loads the shear force is a staircase: its x slope within an element is 0, so
    the jacfwd (Taylor) model underestimates w's spread under load B, quadrature does not."""
    p = pert.Perturbation()
    setup = study.cantilever_setup(reference, "B", paper.layout_sites("C3"), "end")
    quad = np.asarray(_moments(setup, p).std)[2]
    taylor = np.asarray(_moments(setup, p, method="taylor", order=1).std)[2]
    assert taylor < 0.95 * quad


def test_zero_perturbation_gives_the_noise_free_answer(reference):
    setup = study.cantilever_setup(reference, "A", paper.layout_sites("C3"), "end")
    mom = _moments(setup, pert.NO_PERTURBATION)
    np.testing.assert_allclose(np.asarray(mom.cov), 0.0, atol=1e-20)
    bias = np.asarray(study.nominal_outputs(setup) - setup.reference)
    np.testing.assert_allclose(np.asarray(mom.bias), bias, atol=1e-9)


def test_abs_quantile_is_the_folded_normal_and_corrects_for_uniform_tails():
    mean, var = np.array([0.0, 1.5, -2.0]), np.array([1.0, 4.0, 0.25])
    q = np.asarray(ust.abs_quantile(mean, var, 0.95))
    want = stats.foldnorm.ppf(0.95, np.abs(mean) / np.sqrt(var), scale=np.sqrt(var))
    np.testing.assert_allclose(q, want, rtol=1e-9)
    # Sum of 4 equal uniforms: excess kurtosis -0.3; the corrected quantile is closer.
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (400000, 4)).sum(1)
    k4 = 4 * em.KAPPA4_UNIFORM
    mc = np.quantile(np.abs(x), 0.95)
    plain = float(ust.abs_quantile(0.0, 4 / 3, 0.95))
    corrected = float(ust.abs_quantile(0.0, 4 / 3, 0.95, 0.0, k4))
    assert abs(corrected - mc) < 0.3 * abs(plain - mc)


def test_abs_quantile_jit_vmap_grad():
    f = jax.jit(jax.vmap(lambda m, v: ust.abs_quantile(m, v, 0.95, 0.01, -0.05)))
    m, v = jnp.array([0.2, -0.3]), jnp.array([1.0, 2.0])
    q = f(m, v)
    assert q.shape == (2,)
    g = jax.grad(lambda m: ust.abs_quantile(m, 1.0, 0.95, 0.01, -0.05))(0.2)
    h = 1e-6
    fd = (ust.abs_quantile(0.2 + h, 1.0, 0.95, 0.01, -0.05)
          - ust.abs_quantile(0.2 - h, 1.0, 0.95, 0.01, -0.05)) / (2 * h)
    assert float(g) == pytest.approx(float(fd), rel=1e-5)


@pytest.fixture(scope="module")
def tube():
    return tube_problem("end", n_elements=N_ELEMENTS)


@pytest.fixture(scope="module")
def entries(tube):
    kw = dict(baseline=paper.layout_sites("C3"), dofs=("v", "w"))
    member = np.zeros(6, np.int32)
    return (rc.robust_model(tube, member, jax.random.key(5), estimator="montecarlo",
                            n_draws=500, **kw),
            rc.robust_model(tube, member, **kw))


def test_entry_criteria_against_numpy(entries, tube):
    mc_model, _ = entries
    sites = paper.layout_sites("C1")
    errors = jax.jit(rc.point_errors)
    err, ok = errors(sites, mc_model)  # (3, n_draws, 1, 2)
    q = np.quantile(np.abs(np.asarray(err)[:, :, 0, :]), 0.95, axis=1)  # (3, 2)
    tip = np.asarray(tube.reference)[:, 0, 1:3]
    base_err, _ = errors(paper.layout_sites("C3"), mc_model)
    base = np.quantile(np.abs(np.asarray(base_err)[:, :, 0, :]), 0.95, axis=1)
    relative = rc.robust_model(tube, np.zeros(6, np.int32), jax.random.key(5),
                               estimator="montecarlo", n_draws=500, dofs=("v", "w"),
                               against="reference")
    rel = float(jax.jit(registry.get("robust_relative").value)(
        sites, registry.make_problem("end", robust=relative)))
    ratio = float(jax.jit(registry.get("robust_ratio").value)(
        sites, registry.make_problem("end", robust=mc_model)))
    assert bool(ok)
    assert rel == pytest.approx(np.max(q / np.abs(tip)), rel=1e-10)
    assert ratio == pytest.approx(np.max(q / base), rel=1e-10)
    assert ratio > 1.5  # C1 is far worse than C3 (paper Tables 5-7)


def test_analytic_entry_criterion_jit_vmap_grad(entries):
    _, an = entries
    problem = registry.make_problem("end", robust=an)
    c3 = paper.layout_sites("C3")
    crit = registry.get("robust_ratio")
    assert float(jax.jit(crit.value)(c3, problem)) == pytest.approx(1.0, rel=1e-9)
    xs = jnp.stack([c3.x, c3.x * 1.01])
    space = lay.tube_space(6)
    v = jax.jit(jax.vmap(lambda x: crit.value(lay.decode(jnp.concatenate([x, c3.theta]),
                                                         space), problem)))(xs)
    assert v.shape == (2,) and np.all(np.isfinite(np.asarray(v)))

    def f(x):
        return crit.smooth(type(c3)(x=x, theta=c3.theta, beta=c3.beta, member=c3.member), problem)

    g = np.asarray(jax.jit(jax.grad(f))(c3.x))
    h, i = 1e-3, 1
    e = np.zeros(6)
    e[i] = h
    fj = jax.jit(f)  # eager, the entry model runs op by op: ~10 s of small compilations
    fd = (float(fj(c3.x + e)) - float(fj(c3.x - e))) / (2 * h)
    assert g[i] == pytest.approx(fd, rel=1e-3, abs=1e-7)


def test_search_estimate_agrees_with_fresh_draws(tube):
    """Screen, polish corrected by 1000 draws, decide on 1000 others (one shape: one compilation):
    the estimate holds on 2000 fresh."""
    c3 = paper.layout_sites("C3")
    kw = dict(dofs=("v", "w"))
    res = place_robust(jax.random.key(0), tube, [lay.tube_space(6)], c3,
                       swarm=SwarmConfig(1, 8, 4),
                       corrected=CorrectedConfig(steps=3, rounds=2, candidates=2, draws=1000),
                       model=kw)
    k_polish = jax.random.split(jax.random.key(0), 3)[1]
    member = np.zeros(6, np.int32)
    polish = rc.robust_model(tube, member, k_polish, estimator="montecarlo", n_draws=1000,
                             baseline=c3, **kw)
    worst = jax.jit(rc.worst_ratio)
    assert res.polished == pytest.approx(float(worst(res.sites, polish)), rel=1e-9)
    fresh = rc.robust_model(tube, member, jax.random.key(99), estimator="montecarlo",
                            n_draws=2000, baseline=c3, **kw)
    value = float(worst(res.sites, fresh))
    assert value == pytest.approx(res.value, rel=0.05)


def test_restarts_keep_the_best_decided_pass_on_the_same_draws(tube):
    """Two more passes (other swarm seeds): the first pass is the one-pass search, the best
    decided value is no worse, and it is the found layout's ratio on the decision's draws; a
    deadline already past runs one pass."""
    import time

    c3 = paper.layout_sites("C3")
    kw = dict(swarm=SwarmConfig(1, 8, 4), model=dict(dofs=("v", "w")),
              corrected=CorrectedConfig(steps=3, rounds=2, candidates=2, draws=1000))
    one = place_robust(jax.random.key(0), tube, [lay.tube_space(6)], c3, **kw)
    three = place_robust(jax.random.key(0), tube, [lay.tube_space(6)], c3, restarts=2, **kw)
    assert (one.passes, three.passes) == (1, 3)
    assert three.value <= one.value and three.evaluations > 2 * one.evaluations
    k_decide = jax.random.split(jax.random.key(0), 3)[2]
    decide = rc.robust_model(tube, np.zeros(6, np.int32), k_decide, estimator="montecarlo",
                             n_draws=1000, baseline=c3, dofs=("v", "w"))
    assert float(jax.jit(rc.worst_ratio)(three.sites, decide)) == pytest.approx(three.value,
                                                                                rel=1e-9)
    late = place_robust(jax.random.key(0), tube, [lay.tube_space(6)], c3, restarts=2,
                        deadline=time.perf_counter() - 1.0, **kw)
    assert late.passes == 1
