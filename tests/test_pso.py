"""PSO contract: reproducible, monotone, NaN-safe, freeze at the threshold, vmap = loop,
ask/tell by hand = pso_run, ask/tell under jit and vmap, a Partial objective compiled once,
sharded = unsharded (two forced host devices, in a subprocess), LAPACK-eig guard."""

import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

from jifem.optim import pso  # noqa: E402

LO, UP = -2.0 * jnp.ones(3), 2.0 * jnp.ones(3)


def rastrigin(z):
    return jnp.sum(z**2 - 2.0 * jnp.cos(2 * jnp.pi * z)) + 2.0 * z.shape[0]


def nan_half(z):
    # NaN and -inf on half the box: they must never become a best.
    v = jnp.sum((z - 1.0) ** 2)
    return jnp.where(z[0] < 0, jnp.where(z[1] < 0, jnp.nan, -jnp.inf), v)


def test_fixed_key_reproduces_run():
    a = pso.pso_run(jax.random.key(3), rastrigin, LO, UP, n_particles=8, n_iterations=20)
    b = pso.pso_run(jax.random.key(3), rastrigin, LO, UP, n_particles=8, n_iterations=20)
    c = pso.pso_run(jax.random.key(4), rastrigin, LO, UP, n_particles=8, n_iterations=20)
    np.testing.assert_array_equal(a.history, b.history)
    np.testing.assert_array_equal(a.state.position, b.state.position)
    assert not np.array_equal(a.state.position, c.state.position)


def test_best_value_never_gets_worse_and_stays_in_box():
    res = pso.pso_run(jax.random.key(0), rastrigin, LO, UP, n_particles=8, n_iterations=20)
    h = np.asarray(res.history)
    assert np.all(np.diff(h) <= 0)
    assert h[-1] == float(res.state.global_best_value)
    assert float(rastrigin(res.state.global_best_position)) == pytest.approx(h[-1])
    for a in (res.state.position, res.state.best_position):
        assert np.all(np.asarray(a) >= np.asarray(LO)) and np.all(np.asarray(a) <= np.asarray(UP))
    assert int(res.state.step) == 20


def test_nan_and_minus_inf_never_become_best():
    res = pso.pso_run(jax.random.key(1), nan_half, LO, UP, n_particles=8, n_iterations=20)
    st = res.state
    assert np.all(np.isfinite(np.asarray(res.history)))
    assert np.all(np.asarray(st.best_position)[np.isfinite(np.asarray(st.best_value)), 0] >= 0)
    assert float(st.global_best_position[0]) >= 0
    assert np.all(np.asarray(st.best_value) > -np.inf)


def test_all_nan_objective_keeps_inf_best():
    st = pso.pso_init(jax.random.key(0), LO, UP, 4)
    for i in (1, 2):  # the initial evaluation, then one iteration
        st = pso.pso_step(jax.random.key(i), st, lambda z: jnp.nan * z[0], pso.PSOParams(), LO,
                          UP)
    assert float(st.global_best_value) == np.inf and int(st.step) == 1


def test_threshold_freezes_state_and_reports_iteration():
    params = pso.PSOParams(threshold=1.0)
    res = pso.pso_run(jax.random.key(0), lambda z: jnp.sum(z**2), LO, UP, params,
                      n_particles=8, n_iterations=60)
    k = int(res.state.step)
    h = np.asarray(res.history)
    assert 0 < k < 60
    assert h[k - 1] <= 1.0 and (k == 1 or h[k - 2] > 1.0)
    np.testing.assert_array_equal(h[k - 1:], h[k - 1])  # frozen after the stop


def test_velocity_clamp_and_reflection():
    params = pso.PSOParams(velocity_clamp=0.1, restitution=1.0)
    st = pso.pso_init(jax.random.key(0), LO, UP, 8, params)
    for i in range(6):
        st = pso.pso_step(jax.random.key(i + 1), st, rastrigin, params, LO, UP)
        assert np.all(np.abs(np.asarray(st.velocity)) <= 0.1 * 4.0 + 1e-12)


def test_chunked_scan_equals_whole_run():
    k_init, k_steps = jax.random.split(jax.random.key(5))
    params = pso.PSOParams()
    st = pso.pso_init(k_init, LO, UP, 8, params)
    st = pso.pso_tell(st, st.position, jax.vmap(rastrigin)(st.position), params)
    whole, h = pso.pso_scan(k_steps, st, rastrigin, params, LO, UP, n_iterations=12)
    a, h1 = pso.pso_scan(k_steps, st, rastrigin, params, LO, UP, n_iterations=5)
    b, h2 = pso.pso_scan(k_steps, a, rastrigin, params, LO, UP, n_iterations=7, start=5)
    np.testing.assert_array_equal(whole.position, b.position)
    np.testing.assert_array_equal(h, np.concatenate([h1, h2]))


def test_vmap_over_swarms_equals_loop_and_chunks():
    keys = jax.random.split(jax.random.key(2), 3)
    many = pso.pso_run_swarms(keys, rastrigin, LO, UP, n_particles=6, n_iterations=10)
    chunked = pso.pso_run_swarms(keys, rastrigin, LO, UP, n_particles=6, n_iterations=10,
                                 chunk=4, callback=lambda done, st: None)
    for s in range(3):
        one = pso.pso_run(keys[s], rastrigin, LO, UP, n_particles=6, n_iterations=10)
        np.testing.assert_allclose(many.history[s], one.history, rtol=1e-12, atol=0)
        np.testing.assert_allclose(many.state.global_best_position[s],
                                   one.state.global_best_position, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(many.history, chunked.history)


def _assert_states_equal(a, b):
    for name, x, y in zip(pso.PSOState._fields, a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=name)


@pytest.mark.parametrize("objective, threshold", [(rastrigin, -np.inf), (rastrigin, 1.5),
                                                  (nan_half, -np.inf)])
def test_ask_tell_by_hand_equals_pso_run(objective, threshold):
    """init, then ask / evaluate (vmapped) / tell in a Python loop with pso_run's keys: exactly
    pso_run's state and history (the threshold case freezes on the way).

    ask, the evaluation and tell are jitted, as they are inside pso_run: op by op, without jit,
    XLA does not fuse the velocity update's multiply-adds or the objective's sums, and the
    results can differ from the jitted ones in the last bit.
    """
    params = pso.PSOParams(threshold=threshold)
    key = jax.random.key(11)
    res = pso.pso_run(key, objective, LO, UP, params, n_particles=8, n_iterations=15)
    ask, tell = jax.jit(pso.pso_ask), jax.jit(pso.pso_tell)
    evaluate = jax.jit(jax.vmap(objective))
    k_init, k_steps = jax.random.split(key)
    st = pso.pso_init(k_init, LO, UP, 8, params)
    assert int(st.step) == -1 and float(st.global_best_value) == np.inf
    x, st = ask(jax.random.key(99), st, params, LO, UP)  # a new swarm: key unused
    np.testing.assert_array_equal(x, st.position)
    st = tell(st, x, evaluate(x), params)
    assert int(st.step) == 0
    history = []
    for i in range(15):
        x, st = ask(jax.random.fold_in(k_steps, i), st, params, LO, UP)
        st = tell(st, x, evaluate(x), params)
        history.append(st.global_best_value)
    _assert_states_equal(st, res.state)
    np.testing.assert_array_equal(np.asarray(history), res.history)
    if threshold > -np.inf:
        assert int(st.step) < 15  # frozen before the end


def test_ask_tell_jit_and_vmap_over_swarms():
    """jit(vmap(ask)) / jit(vmap(tell)) over 3 swarms equal each swarm's unjitted loop and
    pso_run_swarms, and each compiles once for the whole loop."""
    params, n_particles, n_iterations = pso.PSOParams(), 6, 10
    keys = jax.random.split(jax.random.key(2), 3)
    k_init, k_steps = jnp.moveaxis(jax.vmap(jax.random.split)(keys), 1, 0)
    traces = []

    def ask(k, st):
        traces.append("ask")
        return pso.pso_ask(k, st, params, LO, UP)

    def tell(st, x, v):
        traces.append("tell")
        return pso.pso_tell(st, x, v, params)

    ask_many, tell_many = jax.jit(jax.vmap(ask)), jax.jit(jax.vmap(tell))
    evaluate = jax.vmap(jax.vmap(rastrigin))
    states = jax.vmap(lambda k: pso.pso_init(k, LO, UP, n_particles, params))(k_init)
    x, states = ask_many(k_init, states)  # new swarms: their initial positions
    states = tell_many(states, x, evaluate(x))
    for i in range(n_iterations):
        ks = jax.vmap(jax.random.fold_in, in_axes=(0, None))(k_steps, i)
        x, states = ask_many(ks, states)
        states = tell_many(states, x, evaluate(x))
    assert traces == ["ask", "tell"]  # one trace each: the loop reuses the compilations
    ref = pso.pso_run_swarms(keys, rastrigin, LO, UP, params, n_particles=n_particles,
                             n_iterations=n_iterations)
    for name, x, y in zip(pso.PSOState._fields, states, ref.state):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-12, atol=0,
                                   err_msg=name)
    for s in range(3):  # one swarm by hand, no jit, no vmap
        st = pso.pso_init(k_init[s], LO, UP, n_particles, params)
        st = pso.pso_tell(st, st.position, jax.vmap(rastrigin)(st.position), params)
        for i in range(n_iterations):
            x, st = pso.pso_ask(jax.random.fold_in(k_steps[s], i), st, params, LO, UP)
            st = pso.pso_tell(st, x, jax.vmap(rastrigin)(x), params)
        one = jax.tree_util.tree_map(lambda a: a[s], states)
        for name, x, y in zip(pso.PSOState._fields, st, one):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-12, atol=0,
                                       err_msg=name)


def test_partial_objective_reuses_the_compilation():
    """A Partial of one function with new data (same shapes) is traced once: the data is a
    traced argument of pso_run's jit, not a constant of a new closure."""
    traces = []

    def shifted(centre, z):
        traces.append(1)
        return jnp.sum((z - centre) ** 2)

    runs = [pso.pso_run(jax.random.key(0), jax.tree_util.Partial(shifted, c), LO, UP,
                        n_particles=6, n_iterations=30) for c in (0.5 * jnp.ones(3),
                                                                  -jnp.ones(3))]
    assert len(traces) <= 2  # the initial evaluation and the scan body, both in one trace
    n = len(traces)
    for c, res in zip((0.5, -1.0), runs):
        np.testing.assert_allclose(res.state.global_best_position, c, atol=0.3)
    pso.pso_run(jax.random.key(1), jax.tree_util.Partial(shifted, jnp.zeros(3)), LO, UP,
                n_particles=6, n_iterations=30)
    assert len(traces) == n


def test_guard_detects_host_eig():
    eig_obj = lambda z: jnp.min(jnp.abs(jnp.linalg.eigvals(jnp.diag(z) + 1.0)))  # noqa: E731
    assert pso.uses_host_eig(eig_obj, 3)
    assert not pso.uses_host_eig(rastrigin, 3)


SHARDED = textwrap.dedent("""
    import os
    os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"
    import jax, jax.numpy as jnp, numpy as np
    jax.config.update("jax_enable_x64", True)
    from jifem.optim import pso
    assert jax.device_count() == 2
    f = lambda z: jnp.sum(z**2 - 2.0 * jnp.cos(2 * jnp.pi * z))
    lo, up = -2.0 * jnp.ones(3), 2.0 * jnp.ones(3)
    keys = jax.random.split(jax.random.key(7), 4)
    a = pso.pso_run_swarms(keys, f, lo, up, n_particles=6, n_iterations=8, shard=True)
    b = pso.pso_run_swarms(keys, f, lo, up, n_particles=6, n_iterations=8, shard=False)
    assert len(a.history.sharding.device_set) == 2, a.history.sharding
    np.testing.assert_allclose(a.history, b.history, rtol=1e-12, atol=0)
    np.testing.assert_allclose(a.state.position, b.state.position, rtol=1e-12, atol=0)
    g = lambda z: jnp.min(jnp.abs(jnp.linalg.eigvals(jnp.diag(z) + 1.0)))
    try:
        pso.pso_run_swarms(keys, g, lo, up, n_particles=6, n_iterations=2, shard=True)
    except ValueError as err:
        assert "kernel" in str(err)
    else:
        raise AssertionError("lapack eig sharded over 2 devices must be refused")
    try:
        pso.pso_run_swarms(keys[:3], f, lo, up, n_particles=6, n_iterations=2, shard=True)
    except ValueError as err:
        assert "evenly" in str(err)
    else:
        raise AssertionError("3 swarms on 2 devices must be refused")
    print("OK")
""")


def _run_on_two_host_devices(script: str, timeout: int) -> None:
    """Run ``script`` in a fresh interpreter with 2 forced CPU devices; it must print OK."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         env=env, timeout=timeout)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "OK" in out.stdout


def test_sharded_run_equals_unsharded_on_two_host_devices():
    _run_on_two_host_devices(SHARDED, timeout=120)


SHARDED_KERNEL = textwrap.dedent("""
    import os
    os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"
    import jax, jax.numpy as jnp, numpy as np
    jax.config.update("jax_enable_x64", True)
    from jifem.placement import registry, space as lay
    from jifem.optim import pso
    space = lay.tube_space(6)
    problem = registry.make_problem("end", eig_method="kernel")
    entry = registry.get("gap")
    obj = lay.make_objective(lambda s: entry.value(s, problem), space, "max")
    lo, up = lay.bounds(space)
    assert not pso.uses_host_eig(obj, 12)
    keys = jax.random.split(jax.random.key(0), 2)
    a = pso.pso_run_swarms(keys, obj, lo, up, n_particles=4, n_iterations=3, shard=True)
    b = pso.pso_run_swarms(keys, obj, lo, up, n_particles=4, n_iterations=3, shard=False)
    np.testing.assert_allclose(a.history, b.history, rtol=1e-10)
    print("OK")
""")


@pytest.mark.skipif(os.environ.get("JIFEM_SLOW") != "1",
                    reason="the plain-jnp eigenvalue kernel takes ~1 min to compile on 2 CPU "
                           "cores; set JIFEM_SLOW=1")
def test_sharded_kernel_gap_equals_unsharded():
    _run_on_two_host_devices(SHARDED_KERNEL, timeout=600)


def test_a_gate_stops_the_swarms_before_their_start_or_before_a_chunk():
    """pso_run_swarms(gate=...): asked before the start and each chunk with a thunk of that
    call; True stops there (None before the start; the start's state, no history, after it)."""
    keys = jax.random.split(jax.random.key(0), 2)
    lo, hi = -jnp.ones(2), jnp.ones(2)
    asked = []

    def never(program):
        asked.append(program)
        return True

    assert pso.pso_run_swarms(keys, _gate_sphere, lo, hi, n_particles=4, n_iterations=6,
                              chunk=3, gate=never) is None
    assert len(asked) == 1 and callable(asked[0])
    calls = []

    def after_start(program):
        calls.append(program)
        return len(calls) > 1  # the start runs, the first chunk does not

    res = pso.pso_run_swarms(keys, _gate_sphere, lo, hi, n_particles=4, n_iterations=6,
                             chunk=3, gate=after_start)
    assert res.history.shape == (2, 0)
    np.testing.assert_array_equal(np.asarray(res.state.step), [0, 0])  # evaluated, not moved
    assert np.all(np.isfinite(np.asarray(res.state.global_best_value)))
    whole = pso.pso_run_swarms(keys, _gate_sphere, lo, hi, n_particles=4, n_iterations=6,
                               chunk=3, gate=lambda program: False)
    plain = pso.pso_run_swarms(keys, _gate_sphere, lo, hi, n_particles=4, n_iterations=6, chunk=3)
    np.testing.assert_array_equal(np.asarray(whole.history), np.asarray(plain.history))


def _gate_sphere(x):
    return jnp.sum(x ** 2)
