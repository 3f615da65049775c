"""Nelder-Mead polish (jifem.optim.neldermead, jifem.placement.stages), the tilt slot as a search
variable, the threshold that stops the whole search, reproducibility and the compilation cache."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jifem.optim import neldermead as nm
from jifem.placement import space as lay
from jifem.placement import stages as pl
from jifem.placement import registry
from jifem.placement import PolishConfig, RefineConfig, SwarmConfig
from jifem.placement.search import place

ROOT = Path(__file__).resolve().parents[1]
END = registry.make_problem("end")
SPACE6 = lay.tube_space(6)
GAP = registry.get("gap")


def gap_cost():
    return lay.make_fixed_cost(lambda s: GAP.value(s, END), SPACE6, "max")


def random_z(key, n):
    lo, hi = lay.bounds(SPACE6)
    return lo + (hi - lo) * jax.random.uniform(key, (n, SPACE6.n_dims))


def test_nm_minimises_a_quadratic_per_simplex_with_its_own_aux():
    f = lambda x, a: jnp.sum((x - a) ** 2)  # noqa: E731
    aux = jnp.array([0.3, -0.2, 0.55])
    st = nm.nm_run(f, jnp.zeros((3, 4)), aux, -jnp.ones(4), jnp.ones(4), n_steps=400)
    x, v = nm.nm_best(st)
    np.testing.assert_allclose(x, jnp.broadcast_to(aux[:, None], (3, 4)), atol=1e-3)
    assert np.all(np.diff(np.asarray(st.values), axis=1) >= 0)  # sorted, best first
    assert np.all(np.asarray(st.evaluations) >= 5 + 2 * 400)


def test_polish_never_returns_a_worse_value_than_its_start_on_the_gap():
    cost = gap_cost()
    lo, hi = lay.bounds(SPACE6)
    z0 = random_z(jax.random.key(3), 8)
    c0 = jnp.arange(8) % 6
    v0 = jax.vmap(cost)(z0, c0)
    state = nm.nm_init_jit(cost, z0, c0, lo, hi)
    best = state.values[:, 0]
    np.testing.assert_array_less(best, v0 + 1e-12)  # the start is a vertex
    for _ in range(3):
        state = nm.nm_continue(state, cost, c0, nm.NMParams(), lo, hi, n_steps=20)
        assert np.all(np.asarray(state.values[:, 0]) <= np.asarray(best))  # never rises
        best = state.values[:, 0]
    # and the reported vertex value is the true cost there
    x, v = nm.nm_best(state)
    np.testing.assert_allclose(jax.vmap(cost)(x, c0), v, rtol=1e-12)
    res = pl.polish(cost, z0, c0, lo, hi, [(8, 20), (8, 20)])  # same shapes: no recompilation
    assert float(res.cost) <= float(jnp.min(v0))
    assert float(res.cost) == pytest.approx(float(cost(res.z, res.choice)), rel=1e-12)
    assert np.all(np.diff(res.round_costs) <= 0)


def test_polish_threshold_stops_at_once():
    cost = gap_cost()
    lo, hi = lay.bounds(SPACE6)
    z0 = random_z(jax.random.key(4), 4)
    c0 = jnp.zeros(4, jnp.int32)
    start = float(jnp.min(jax.vmap(cost)(z0, c0)))
    # a threshold the starts already pass: no step at all
    st = nm.nm_continue(nm.nm_init_jit(cost, z0, c0, lo, hi), cost, c0,
                        nm.NMParams(threshold=start + 1.0), lo, hi, n_steps=200)
    assert int(st.step) == 0
    # a threshold reached on the way: stops before the step budget
    free = nm.nm_continue(nm.nm_init_jit(cost, z0, c0, lo, hi), cost, c0, nm.NMParams(), lo,
                          hi, n_steps=200)
    target = 0.5 * (start + float(jnp.min(free.values[:, 0])))
    st = nm.nm_continue(nm.nm_init_jit(cost, z0, c0, lo, hi), cost, c0,
                        nm.NMParams(threshold=target), lo, hi, n_steps=200)
    assert 0 < int(st.step) < 200 and float(jnp.min(st.values[:, 0])) <= target


def test_slot_objective_equals_the_fixed_choice():
    vf = lambda s: GAP.value(s, END)  # noqa: E731
    obj = lay.make_slot_objective(vf, SPACE6, "max")
    lo, hi = lay.slot_bounds(SPACE6)
    assert lo.shape == (13,) and float(hi[-1]) == 6.0
    z = random_z(jax.random.key(5), 1)[0]
    for s, c in ((0.0, 0), (2.7, 2), (6.0, 5)):
        y = jnp.append(z, s)
        assert float(obj(y)) == pytest.approx(-float(vf(lay.decode(z, SPACE6, c))), rel=1e-12)


def _small_place(seed, n_iterations=10, **kw):
    return place(jax.random.key(seed), "gap", END, SPACE6, swarm=SwarmConfig(4, 8, n_iterations),
                 refine=RefineConfig(steps=0), polish=PolishConfig(steps=20), **kw)


def test_place_with_polish_is_reproducible_and_consistent():
    a, b = _small_place(0), _small_place(0)
    assert a.value == b.value and np.array_equal(np.asarray(a.z), np.asarray(b.z))
    assert a.value >= a.polish_value - 1e-9 >= a.pso_value - 1e-9
    # the value reported is the best over all tilt choices at the layout found
    vals = lay.choice_values(lambda s: GAP.value(s, END), a.z, SPACE6)
    assert a.value == pytest.approx(float(jnp.max(vals)), rel=1e-12)
    # swarms: 1 evaluation per particle; starts: 6 choices each; polish; final choice: 6
    swarm = 8 * int(np.sum(1 + a.iterations))
    assert a.evaluations > swarm + 4 * 6


def test_threshold_stops_swarms_and_polish():
    free = _small_place(1, n_iterations=50, chunk=10)
    assert not free.reached and np.all(free.iterations == 50)
    # a threshold the first chunk of swarms reaches: no more iterations, no polish
    low = float(np.max(free.history[:, 9])) * 0.5
    stop = _small_place(1, n_iterations=50, chunk=10, threshold=low)
    assert stop.reached and stop.value >= low
    assert np.all(stop.iterations <= 10) and stop.history.shape[1] == 10
    assert stop.evaluations <= 8 * 4 * 11 + 6


def test_cached_second_command_equals_the_first(tmp_path):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("JIFEM_NO_CACHE", None)
    env["JIFEM_CACHE_DIR"] = str(tmp_path / "cache")
    cmd = [sys.executable, "-m", "jifem", "place", "--form", "end", "--criterion", "gap",
           "--swarms", "2", "--particles", "6", "--iterations", "5", "--refine-steps", "0",
           "--polish-steps", "10", "--epigraph-steps", "0", "--report-draws", "0", "--json"]
    outs = []
    for _ in range(2):
        r = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
        assert r.returncode == 0, r.stderr[-2000:]
        outs.append(json.loads(r.stdout))
    assert any((tmp_path / "cache").iterdir())  # the first run wrote compiled programs
    a, b = outs
    assert a["best"] == b["best"] and a["layout"] == b["layout"]
    assert a["evaluations"] == b["evaluations"]
    for o in outs:
        assert 0 <= o["compile_seconds"] <= o["search_seconds"] <= o["seconds"]


def test_cache_dir_environment(monkeypatch):
    from jifem import config

    monkeypatch.delenv("JIFEM_NO_CACHE", raising=False)
    monkeypatch.setenv("JIFEM_CACHE_DIR", "/some/where")
    assert config.compilation_cache_dir() == "/some/where"
    monkeypatch.setenv("JIFEM_CACHE_DIR", "off")
    assert config.compilation_cache_dir() is None
    monkeypatch.delenv("JIFEM_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", "/xdg")
    assert config.compilation_cache_dir() == os.path.join("/xdg", "jifem")
    monkeypatch.setenv("JIFEM_NO_CACHE", "1")
    assert config.compilation_cache_dir() is None
