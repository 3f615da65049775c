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
from jifem.optim import prefetch, pso, stored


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
    monkeypatch.setattr(stored, "_LOAD_RATE", {})  # no other program's load recorded either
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
    name = f"{_square.__module__}._square"
    exe, = glob.glob(os.path.join(store, "square-*.exe"))
    # in the store: its load, the file's size at the default rate (no load recorded yet)
    assert stored.pending(lambda: _square_jit(x)) == pytest.approx(
        os.path.getsize(exe) * stored.DEFAULT_LOAD_SECONDS_PER_BYTE)
    seconds = stored._SECONDS[name]
    assert len(seconds) == 1 and os.path.exists(os.path.join(store, f"{name}.seconds"))
    (compiled, size), = seconds.values()
    assert size == chars
    # another shape: a new program, estimated by this function's recorded compilation and run
    run, = stored._RUNS[name].values()
    assert stored.pending(lambda: _square_jit(jnp.arange(6.0))) == pytest.approx(compiled + run)
    monkeypatch.setattr(stored, "_SECONDS", {})  # another process reads the records back
    monkeypatch.setattr(stored, "_RUNS", {})
    monkeypatch.setattr(stored, "_READ", {})
    assert stored.pending(lambda: _square_jit(jnp.arange(6.0))) == pytest.approx(compiled + run,
                                                                                 abs=1e-3)


def test_pending_adds_a_stored_programs_load_and_first_run_by_the_records(store, monkeypatch):
    for table in ("_SECONDS", "_RUNS", "_LOAD_RATE", "_READ"):
        monkeypatch.setattr(stored, table, {})
    monkeypatch.setattr(stored, "_RAN", set())
    x = jnp.arange(7.0)
    float(_square_jit(x))  # compiled, stored, its first run timed and recorded
    assert stored.pending(lambda: _square_jit(x)) == 0.0  # ran here: the pacer measures it
    name = f"{_square.__module__}._square"
    exe, = [f for f in glob.glob(os.path.join(store, "square-*.exe"))
            if stored._RUNS[name].get(os.path.basename(f)[-44:-4]) is not None]
    # another process: the records read back (run 2 s, a load at 1e-3 s per byte)
    key = os.path.basename(exe)[-44:-4]
    with open(os.path.join(store, f"{name}.seconds"), "a") as f:
        f.write(f"{key} run 2.0\n{key} load 5.0 5000\n")
    for table in ("_SECONDS", "_RUNS", "_LOAD_RATE", "_READ"):
        monkeypatch.setattr(stored, table, {})
    monkeypatch.setattr(stored, "_RAN", set())
    stored._LOADED.clear()
    assert stored.pending(lambda: _square_jit(x)) == pytest.approx(
        os.path.getsize(exe) * 1e-3 + 2.0)
    float(_square_jit(x))  # loaded and run: both measured in this process now
    assert stored.pending(lambda: _square_jit(x)) == 0.0


_BUILDS = []


@stored.stored_value
def _slow_value(n):
    _BUILDS.append(n)
    return {"x": np.arange(n, dtype=float)}


def test_pending_of_a_stored_value_is_its_recorded_build_or_its_load(store, monkeypatch):
    for table in ("_SECONDS", "_RUNS", "_LOAD_RATE", "_READ"):
        monkeypatch.setattr(stored, table, {})
    monkeypatch.setattr(stored, "DEFAULT_BUILD_SECONDS", 9.0)
    assert stored.pending(lambda: _slow_value(4)) == 9.0  # never built: the default
    assert _BUILDS == []  # probed, not built
    _slow_value(4)
    assert _BUILDS == [4]
    pkl, = glob.glob(os.path.join(store, "slow_value-*.pkl"))
    assert stored.pending(lambda: _slow_value(4)) == pytest.approx(
        os.path.getsize(pkl) * stored.DEFAULT_VALUE_LOAD_SECONDS_PER_BYTE)
    built = stored._SECONDS[f"{_slow_value.__module__}._slow_value"]
    (seconds, _), = built.values()
    assert stored.pending(lambda: _slow_value(5)) == pytest.approx(seconds)  # another: its build


def test_a_program_never_loaded_is_estimated_at_the_slowest_recorded_rate_of_the_others(
        tmp_path, monkeypatch):
    path = tmp_path / "f.exe"
    path.write_bytes(b"x" * 1000)
    monkeypatch.setattr(stored, "_LOAD_RATE", {"a": 1e-4, "b": 3e-4, "value": 1.0})
    assert stored._load_estimate("f", str(path), 7e-3, {"a", "b"}) == pytest.approx(0.3)
    assert stored._load_estimate("a", str(path), 7e-3, {"a", "b"}) == pytest.approx(0.1)
    assert stored._load_estimate("f", str(path), 7e-3) == pytest.approx(7.0)  # none recorded


def test_the_next_process_loads_ahead_the_programs_the_last_one_used_next(store, monkeypatch):
    """A first "process" uses two stored programs (a square, then the swarms'); its order is
    written beside the first file. The next one's first call queues the others for the
    prefetch thread: loaded before they are called (pending: no load left), taken by their
    calls, the same answer as the plain jit."""
    config.enable_program_store(None)
    plain = _run()
    config.enable_program_store(store)
    for name, value in (("_ORDER", []), ("_USED", set()), ("_STATE", {}), ("_QUEUE", [])):
        monkeypatch.setattr(prefetch, name, value)
    x = jnp.arange(5.0)
    float(_square_jit(x))
    _run()
    prefetch.write_order()
    first, *later = prefetch._ORDER
    with open(f"{first}.next") as f:
        assert [line.strip() for line in f] == [os.path.basename(p) for p in later]
    for name, value in (("_ORDER", []), ("_USED", set()), ("_STATE", {}), ("_QUEUE", [])):
        monkeypatch.setattr(prefetch, name, value)  # another process
    stored._LOADED.clear()
    float(_square_jit(x))  # loads its file; the thread loads the swarms' programs
    for thread in list(prefetch._THREAD):
        thread.join(60.0)
    assert all(prefetch._STATE[p][0] == "done" for p in later)
    assert all(prefetch.seconds_left(p, 5.0) == 0.0 for p in later)
    again = _run()
    assert all(prefetch._STATE[p] == "taken" for p in later)
    np.testing.assert_array_equal(np.asarray(again.state.global_best_value),
                                  np.asarray(plain.state.global_best_value))
