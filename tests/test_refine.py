"""Bounded optax refinement: never returns a worse true value, stays in the box, converges."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

jax.config.update("jax_enable_x64", True)

from jifem.optim import refine as rf  # noqa: E402
from jifem.placement import registry  # noqa: E402
from jifem.placement import space as lay  # noqa: E402

LO, UP = -jnp.ones(2), jnp.ones(2)


def quad(z):
    return jnp.sum((z - jnp.array([0.3, 2.0])) ** 2)  # minimum outside the box in z[1]


def test_box_reparametrisation_round_trip():
    x = jnp.array([-0.5, 0.7])
    np.testing.assert_allclose(rf.to_box(rf.from_box(x, LO, UP), LO, UP), x, rtol=1e-12)


def test_refine_converges_inside_the_box():
    res = rf.refine(quad, quad, jnp.array([-0.8, -0.8]), LO, UP, n_steps=300,
                    optimizer=optax.adam(0.1))
    assert float(res.value) < float(res.initial_value)
    assert np.all(np.asarray(res.position) >= -1) and np.all(np.asarray(res.position) <= 1)
    np.testing.assert_allclose(res.position, [0.3, 1.0], atol=2e-2)


def test_refine_never_returns_worse_true_value_with_misleading_smooth_cost():
    # The smoothed cost pulls away from the true optimum: the start must be kept.
    true = lambda z: jnp.sum(z**2)  # noqa: E731
    smooth = lambda z: -jnp.sum(z**2)  # noqa: E731
    x0 = jnp.array([0.01, -0.02])
    res = rf.refine(true, smooth, x0, LO, UP, n_steps=20)
    assert float(res.value) == pytest.approx(float(true(x0)))
    np.testing.assert_allclose(res.position, x0)
    assert np.all(np.asarray(res.history) >= float(res.value))


def test_refine_nan_gradients_do_not_poison_state():
    smooth = lambda z: jnp.where(z[0] > 0.5, jnp.nan, jnp.sum((z - 0.9) ** 2))  # noqa: E731
    res = rf.refine(lambda z: jnp.sum((z - 0.9) ** 2), smooth, jnp.zeros(2), LO, UP, n_steps=50,
                    optimizer=optax.adam(0.1))
    assert np.all(np.isfinite(np.asarray(res.position)))
    assert float(res.value) <= float(res.initial_value)


def test_refine_gap_at_fixed_slot_does_not_get_worse():
    space = lay.tube_space(6)
    problem = registry.make_problem("end")
    entry = registry.get("gap")
    lo, up = lay.bounds(space)
    true = lambda z: -entry.value(lay.decode(z, space, 4), problem)  # noqa: E731
    smooth = lambda z: -entry.smooth(lay.decode(z, space, 4), problem)  # noqa: E731
    starts = lo + (up - lo) * jax.random.uniform(jax.random.key(0), (3, 12))
    run = jax.jit(jax.vmap(lambda x0: rf.refine(true, smooth, x0, lo, up, n_steps=30)))
    res = run(starts)
    assert np.all(np.asarray(res.value) <= np.asarray(res.initial_value))
    assert np.all(np.isfinite(np.asarray(res.value)))
    assert np.any(np.asarray(res.value) < np.asarray(res.initial_value))  # it does help
    assert np.all(np.asarray(res.position) >= np.asarray(lo)) and np.all(
        np.asarray(res.position) <= np.asarray(up))
