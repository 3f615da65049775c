"""Stored compiled programs (jifem.optim.stored): the key names everything a program depends on,
a loaded program gives the plain jit's answer, and an unreadable file is compiled again."""

from __future__ import annotations

import glob
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jifem import config
from jifem.optim import pso, stored


def _sphere(x, centre):
    return jnp.sum((x - centre) ** 2)


def _shifted(shift):
    def f(x, centre):
        return jnp.sum((x - centre - shift) ** 2)
    return f


@pytest.fixture
def store(tmp_path):
    config.enable_program_store(str(tmp_path))
    stored._LOADED.clear()
    yield str(tmp_path)
    config.enable_program_store(None)
    stored._LOADED.clear()


def _run():
    obj = jax.tree_util.Partial(_sphere, jnp.array([0.3, -0.2]))
    keys = jax.random.split(jax.random.key(3), 2)
    return pso.pso_run_swarms(keys, obj, -jnp.ones(2), jnp.ones(2), n_particles=5,
                              n_iterations=4, shard=False)


def test_key_names_shapes_statics_and_closures():
    dyn = {"x": jnp.zeros(3), "f": jax.tree_util.Partial(_sphere, jnp.ones(3))}
    k = stored.program_key("f", {"n": 2}, dyn)
    assert k == stored.program_key("f", {"n": 2}, dyn)
    assert k != stored.program_key("f", {"n": 3}, dyn)
    assert k != stored.program_key("f", {"n": 2}, {**dyn, "x": jnp.zeros(4)})
    assert k != stored.program_key("f", {"n": 2}, {**dyn, "x": jnp.zeros(3, jnp.int32)})
    a = stored.program_key("f", {}, {"f": jax.tree_util.Partial(_shifted(1.0), jnp.ones(3))})
    b = stored.program_key("f", {}, {"f": jax.tree_util.Partial(_shifted(2.0), jnp.ones(3))})
    assert a is not None and b is not None and a != b  # same code, other closure value
    assert stored.program_key("f", {"n": object()}, dyn) is None  # no stable name: not stored


def test_stored_program_loads_and_equals_the_plain_jit(store):
    config.enable_program_store(None)
    plain = _run()
    config.enable_program_store(store)
    first = _run()  # compiled and written
    files = glob.glob(os.path.join(store, "*.exe"))
    assert files
    stored._LOADED.clear()
    loaded = _run()  # read back from the files
    for r in (first, loaded):
        np.testing.assert_array_equal(np.asarray(r.state.global_best_value), np.asarray(plain.state.global_best_value))
        np.testing.assert_array_equal(np.asarray(r.state.global_best_position),
                                      np.asarray(plain.state.global_best_position))
    for f in files:  # truncated files: compiled again, same answer
        with open(f, "wb") as fh:
            fh.write(b"not a program")
    stored._LOADED.clear()
    again = _run()
    np.testing.assert_array_equal(np.asarray(again.state.global_best_value),
                                  np.asarray(plain.state.global_best_value))


_CALLS = []  # the builds _build ran


def _build(n, scale):
    _CALLS.append(n)
    return {"x": np.arange(n) * scale, "y": jnp.ones(n)}


def test_stored_values_load_by_value_and_rebuild_when_unreadable(store):
    built = stored.stored_value(_build)
    first = built(3, 2.0)
    assert glob.glob(os.path.join(store, "build-*.pkl"))
    _CALLS.clear()
    again = built(3, 2.0)
    assert _CALLS == []  # loaded, not built
    np.testing.assert_array_equal(again["x"], first["x"])
    assert isinstance(again["y"], jax.Array)
    built(3, 3.0)  # another value: another key
    assert _CALLS == [3]
    assert stored.value_key("f", {"a": jnp.zeros(3)}) != stored.value_key("f", {"a": jnp.ones(3)})
    assert stored.value_key("f", {"k": jax.random.key(1)}) != stored.value_key(
        "f", {"k": jax.random.key(2)})
    assert stored.value_key("f", {"o": object()}) is None  # no stable name: built, not stored
    for f in glob.glob(os.path.join(store, "*.pkl")):
        with open(f, "wb") as fh:
            fh.write(b"not a value")
    _CALLS.clear()
    np.testing.assert_array_equal(built(3, 2.0)["x"], first["x"])
    assert _CALLS == [3]


def _square(x):
    return jnp.sum(x ** 2)


_square_jit = stored.stored(jax.jit(_square), _square)


def test_pending_is_the_compilation_a_call_still_needs(store, monkeypatch):
    monkeypatch.setattr(stored, "_SECONDS", {})
    monkeypatch.setattr(stored, "_READ", {})
    monkeypatch.setattr(stored, "DEFAULT_COMPILE_SECONDS", 7.0)
    x = jnp.arange(5.0)
    # nothing compiled yet: the default, when it exceeds the time left; else lowered, by size
    assert stored.pending(lambda: _square_jit(x), within=5.0) == 7.0
    chars = len(jax.jit(_square).lower(x).as_text())
    assert stored.pending(lambda: _square_jit(x)) == pytest.approx(
        chars * stored.DEFAULT_SECONDS_PER_CHAR)
    assert stored.pending(lambda: None) == 0.0  # no stored program called
    assert float(_square_jit(x)) == 30.0  # compiled, stored, its seconds recorded
    assert stored.pending(lambda: _square_jit(x)) == 0.0  # compiled in this process
    stored._LOADED.clear()
    assert stored.pending(lambda: _square_jit(x)) == 0.0  # in the store
    name = f"{_square.__module__}._square"
    seconds = stored._SECONDS[name]
    assert len(seconds) == 1 and os.path.exists(os.path.join(store, f"{name}.seconds"))
    (compiled, size), = seconds.values()
    assert size == chars
    # another shape: a new program, estimated by this function's recorded compilation
    assert stored.pending(lambda: _square_jit(jnp.arange(6.0))) == compiled
    monkeypatch.setattr(stored, "_SECONDS", {})  # another process reads the record back
    monkeypatch.setattr(stored, "_READ", {})
    assert stored.pending(lambda: _square_jit(jnp.arange(6.0))) == pytest.approx(compiled, abs=1e-3)
