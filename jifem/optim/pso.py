"""Particle swarm optimisation as pure functions on a pytree state (paper eqs. 25-27,
docs/reference.md section 5), in the evosax ask/tell style.

Minimisation: criteria that are maximised are negated by the caller (the placement registry does
it). One iteration is

    v <- alpha v + c1 r1 (p_i - a) + c2 r2 (p_g - a);   a <- a + v

with r1, r2 ~ U(0, 1) drawn per particle and per dimension, the velocity clamped to a fraction
of the box, positions clipped to the box (the velocity component that hit a wall is multiplied
by ``-restitution``: 0 stops it, 1 reflects it) and non-finite objective values mapped to +inf,
so that NaN or inf never becomes a personal or global best.

The caller evaluates the objective (evosax): :func:`pso_init` draws a swarm without evaluating
it, :func:`pso_ask` returns the positions to evaluate (the first time, the initial ones) and
:func:`pso_tell` takes their values::

    state = pso_init(k_init, lower, upper, n_particles, params)
    for key in keys:
        x, state = pso_ask(key, state, params, lower, upper)
        state = pso_tell(state, x, jax.vmap(objective)(x), params)

All three are pure (jit, vmap over swarms, scan). :func:`pso_step` is ask, evaluate, tell with
the objective passed in; :func:`pso_scan`, :func:`pso_run` and :func:`pso_run_swarms` iterate it
under one jit. The objective is a traced pytree argument of those jits: pass a
:class:`jax.tree_util.Partial` of a module-level function and the data it needs (a layout space,
a problem) to reuse one compilation for every value of that data; any other callable is hashed
like a static argument (a new closure recompiles).

The paper stops when the global best reaches a threshold M. Under ``lax.scan`` a stop is a
freeze: once ``global_best_value <= threshold`` the state no longer changes and ``step`` (the
number of iterations performed) stops counting.

Iteration ``i`` of a run uses the key ``fold_in(key, i)``, so a run done in chunks (the command
line does this for its progress display) equals the same run done at once.
"""

from __future__ import annotations

import functools
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jifem import distributed
from jifem._typing import Array, ArrayLike
from jifem.optim.objective import as_objective
from jifem.optim.stored import stored

__all__ = ["N_PARTICLES", "N_ITERATIONS", "PSOParams", "PSOState", "PSOResult", "pso_init",
           "pso_ask", "pso_tell", "pso_step", "pso_scan", "pso_run", "uses_host_eig",
           "pso_run_swarms", "seeded"]

#: Defaults of the paper's Section 3: 50 particles, 1000 iterations.
N_PARTICLES = 50
N_ITERATIONS = 1000

Objective = Callable[[Array], Array]  # (n_dims,) -> () to minimise


class PSOParams(NamedTuple):
    """Hyperparameters (a pytree: runs can be vmapped over them).

    The paper does not print alpha, c1, c2; the defaults are Clerc's constriction values.

    Attributes:
      inertia: alpha, dimensionless.
      cognitive: c1, pull towards the particle's own best.
      social: c2, pull towards the swarm's best.
      velocity_clamp: largest |v_d| as a fraction of the box width (upper_d - lower_d).
      threshold: stop (freeze) once the global best value is <= threshold (minimisation; the
        paper's M = 1000 on a maximised gap is threshold = -1000). -inf: never stop.
      restitution: at a wall the velocity component becomes -restitution * v (0 zero, 1 reflect).
    """

    inertia: ArrayLike = 0.7298
    cognitive: ArrayLike = 1.49618
    social: ArrayLike = 1.49618
    velocity_clamp: ArrayLike = 0.25
    threshold: ArrayLike = -np.inf
    restitution: ArrayLike = 0.0


class PSOState(NamedTuple):
    """State of one swarm.

    Attributes:
      position: (n_particles, n_dims) current positions a_i.
      velocity: (n_particles, n_dims) current velocities v_i.
      best_position: (n_particles, n_dims) personal bests p_i.
      best_value: (n_particles,) objective at p_i; +inf where no finite value was seen.
      global_best_position: (n_dims,) p_g.
      global_best_value: () objective at p_g.
      step: () int32, iterations performed (stops counting once the threshold is reached);
        -1 for a swarm whose initial positions are not evaluated yet, 0 once they are.
    """

    position: Array
    velocity: Array
    best_position: Array
    best_value: Array
    global_best_position: Array
    global_best_value: Array
    step: Array


class PSOResult(NamedTuple):
    """Result of :func:`pso_run`.

    Attributes:
      state: the final :class:`PSOState` (``state.step``: the iteration reached).
      history: (n_iterations,) global best value after each iteration (non-increasing).
    """

    state: PSOState
    history: Array


def _box(lower: ArrayLike, upper: ArrayLike) -> tuple[Array, Array]:
    lower = jnp.asarray(lower, dtype=jnp.result_type(float))
    upper = jnp.asarray(upper, dtype=lower.dtype)
    if lower.ndim != 1 or lower.shape != upper.shape:
        raise ValueError(f"lower and upper must be 1-D of equal shape, got {lower.shape}, {upper.shape}")
    return lower, upper


def _uniform(key: Array, shape: tuple[int, ...], dtype) -> Array:
    """U(0, 1) of ``shape``, drawn flat in one threefry call (multi-dimensional draws take
    seconds to compile on CPU with the partitionable threefry; a flat one does not)."""
    return jax.random.uniform(key, (int(np.prod(shape)),), dtype).reshape(shape)


def _values(objective: Objective, position: Array) -> Array:
    """Objective vmapped over particles: (n_particles, n_dims) -> (n_particles,)."""
    return jax.vmap(objective)(position)


def pso_init(key: Array, lower: ArrayLike, upper: ArrayLike, n_particles: int,
             params: PSOParams = PSOParams()) -> PSOState:
    """A new swarm, not yet evaluated: positions uniform in the box, velocities uniform within
    the clamp, every best value +inf and ``step`` -1.

    The first :func:`pso_ask` returns these positions; telling their values makes ``step`` 0
    (the paper's initial swarm, evaluated).

    Args:
      key: PRNG key (used once, split).
      lower, upper: (n_dims,) box bounds.
      n_particles: swarm size N (static).
      params: :class:`PSOParams` (for the velocity clamp).

    Returns:
      :class:`PSOState` with step -1.

    Raises:
      ValueError: on bounds of different shapes or not 1-D, or n_particles < 1.
    """
    lower, upper = _box(lower, upper)
    if n_particles < 1:
        raise ValueError(f"n_particles must be >= 1, got {n_particles}")
    width = upper - lower
    shape = (n_particles, lower.shape[0])
    r_pos, r_vel = _uniform(key, (2,) + shape, lower.dtype)
    position = lower + width * r_pos
    vmax = params.velocity_clamp * width
    velocity = vmax * (2.0 * r_vel - 1.0)
    inf = jnp.full((n_particles,), jnp.inf, lower.dtype)
    return PSOState(position=position, velocity=velocity, best_position=position,
                    best_value=inf, global_best_position=position[0],
                    global_best_value=inf[0], step=jnp.full((), -1, jnp.int32))


def _frozen(state: PSOState, params: PSOParams) -> Array:
    """() bool: an evaluated swarm whose global best reached the threshold."""
    return (state.step >= 0) & (state.global_best_value <= params.threshold)


def pso_ask(key: Array, state: PSOState, params: PSOParams, lower: ArrayLike,
            upper: ArrayLike) -> tuple[Array, PSOState]:
    """The positions to evaluate next: one velocity and position update (paper eq. 26).

    v <- alpha v + c1 r1 (p_i - a) + c2 r2 (p_g - a), clamped to ``velocity_clamp`` of the box
    width; a <- a + v, clipped to the box (the velocity component that hit a wall times
    ``-restitution``). A new swarm (step -1) returns its initial positions, a frozen one (its
    global best reached the threshold) its current ones; both leave the state as it is (the
    key is then unused).

    Args:
      key: PRNG key for r1, r2 (U(0, 1), per particle and dimension).
      state: :class:`PSOState`.
      params: :class:`PSOParams`.
      lower, upper: (n_dims,) box bounds.

    Returns:
      (positions (n_particles, n_dims), state holding them): evaluate the objective at the
      positions (vmapped) and pass the values to :func:`pso_tell`.
    """
    lower, upper = _box(lower, upper)
    dtype = state.position.dtype
    r1, r2 = _uniform(key, (2,) + state.position.shape, dtype)
    a = state.position
    v = (params.inertia * state.velocity + params.cognitive * r1 * (state.best_position - a)
         + params.social * r2 * (state.global_best_position[None, :] - a))
    vmax = params.velocity_clamp * (upper - lower)
    v = jnp.clip(v, -vmax, vmax)
    a = a + v
    hit = (a < lower) | (a > upper)
    a = jnp.clip(a, lower, upper)
    v = jnp.where(hit, -params.restitution * v, v)
    keep = (state.step < 0) | _frozen(state, params)
    position = jnp.where(keep, state.position, a)
    velocity = jnp.where(keep, state.velocity, v)
    return position, state._replace(position=position, velocity=velocity)


def pso_tell(state: PSOState, positions: ArrayLike, values: ArrayLike,
             params: PSOParams) -> PSOState:
    """Record the objective values at the positions :func:`pso_ask` returned.

    Non-finite values count as +inf (never a personal or global best). A particle whose value
    beats its personal best moves that best there, and the best personal best becomes the
    global best if it beats it; ``step`` counts one more iteration. A frozen swarm (its
    global best reached the threshold) is returned unchanged.

    Args:
      state: :class:`PSOState` from :func:`pso_ask`.
      positions: (n_particles, n_dims) the positions it returned.
      values: (n_particles,) objective at them (to minimise).
      params: :class:`PSOParams` (threshold).

    Returns:
      The next :class:`PSOState`.
    """
    a = jnp.asarray(positions, state.position.dtype)
    value = jnp.asarray(values)
    value = jnp.where(jnp.isfinite(value), value, jnp.inf)
    better = value < state.best_value
    best_position = jnp.where(better[:, None], a, state.best_position)
    best_value = jnp.where(better, value, state.best_value)
    g = jnp.argmin(best_value)
    improved = best_value[g] < state.global_best_value
    new = PSOState(
        position=a, velocity=state.velocity, best_position=best_position,
        best_value=best_value,
        global_best_position=jnp.where(improved, best_position[g], state.global_best_position),
        global_best_value=jnp.where(improved, best_value[g], state.global_best_value),
        step=state.step + 1)
    done = _frozen(state, params)
    return jax.tree_util.tree_map(lambda old, nw: jnp.where(done, old, nw), state, new)


def pso_step(key: Array, state: PSOState, objective: Objective, params: PSOParams,
             lower: ArrayLike, upper: ArrayLike) -> PSOState:
    """One PSO iteration: :func:`pso_ask`, the objective vmapped over the positions, then
    :func:`pso_tell`; frozen once the threshold is reached.

    Args:
      key: PRNG key for r1, r2.
      state: current :class:`PSOState` (step -1: this step evaluates the initial swarm).
      objective: (n_dims,) -> () to minimise.
      params: :class:`PSOParams`.
      lower, upper: (n_dims,) box bounds.

    Returns:
      The next :class:`PSOState` (the same state if ``global_best_value <= threshold``).
    """
    x, state = pso_ask(key, state, params, lower, upper)
    return pso_tell(state, x, _values(objective, x), params)


def seeded(state: PSOState, seeds: Array | None, lower: Array, upper: Array) -> PSOState:
    """``state`` (not yet evaluated) with its first particles at ``seeds`` (k, n_dims), clipped
    to the box (the first min(k, n_particles)); unchanged for None."""
    if seeds is None:
        return state
    k = min(int(seeds.shape[0]), state.position.shape[0])
    pos = state.position.at[:k].set(jnp.clip(jnp.asarray(seeds[:k], lower.dtype), lower, upper))
    return state._replace(position=pos, best_position=pos, global_best_position=pos[0])


def _start(key: Array, objective: Objective, lower: Array, upper: Array, n_particles: int,
           params: PSOParams, seeds: Array | None = None) -> PSOState:
    """:func:`pso_init` (its first particles at ``seeds``) with its positions evaluated and
    told (step 0)."""
    state = seeded(pso_init(key, lower, upper, n_particles, params), seeds, lower, upper)
    return pso_tell(state, state.position, _values(objective, state.position), params)


def _scan(key: Array, state: PSOState, objective: Objective, params: PSOParams, lower: Array,
          upper: Array, n_iterations: int, start) -> tuple[PSOState, Array]:
    def body(st, i):
        st = pso_step(jax.random.fold_in(key, i), st, objective, params, lower, upper)
        return st, st.global_best_value

    return jax.lax.scan(body, state, start + jnp.arange(n_iterations))


@functools.partial(jax.jit, static_argnames=("n_iterations",))
def _scan_jit(key, state, objective, params, lower, upper, n_iterations, start):
    return _scan(key, state, objective, params, lower, upper, n_iterations, start)


def pso_scan(key: Array, state: PSOState, objective: Objective, params: PSOParams,
             lower: ArrayLike, upper: ArrayLike, *, n_iterations: int,
             start: int = 0) -> tuple[PSOState, Array]:
    """Iterations ``start .. start + n_iterations - 1`` under one jit (``lax.scan``).

    Iteration i uses ``fold_in(key, i)``: chunks of a run equal the run.

    Args:
      key: PRNG key of the run's steps.
      state: :class:`PSOState` to continue from (evaluated: step >= 0).
      objective: (n_dims,) -> () to minimise; a :class:`jax.tree_util.Partial` keeps one
        compilation for every value of its arguments
        (:func:`jifem.optim.objective.as_objective`).
      params: :class:`PSOParams`.
      lower, upper: (n_dims,) box.
      n_iterations: number of iterations (static).
      start: index of the first iteration (traced: chunks reuse one compilation).

    Returns:
      (final state, (n_iterations,) global best value after each iteration).
    """
    lower, upper = _box(lower, upper)
    return _scan_jit(key, state, as_objective(objective), params, lower, upper, n_iterations,
                     jnp.asarray(start, jnp.int32))


@functools.partial(jax.jit, static_argnames=("n_particles", "n_iterations"))
def _run_jit(key, objective, lower, upper, params, n_particles, n_iterations):
    k_init, k_steps = jax.random.split(key)
    state = _start(k_init, objective, lower, upper, n_particles, params)
    state, history = _scan(k_steps, state, objective, params, lower, upper, n_iterations,
                           jnp.zeros((), jnp.int32))
    return PSOResult(state=state, history=history)


def pso_run(key: Array, objective: Objective, lower: ArrayLike, upper: ArrayLike,
            params: PSOParams = PSOParams(), *, n_particles: int = N_PARTICLES,
            n_iterations: int = N_ITERATIONS) -> PSOResult:
    """A whole PSO run under one jit: init and the initial evaluation, then ``lax.scan`` over
    the iterations (ask, evaluate, tell).

    Args:
      key: PRNG key (split into an init key and a step key; iteration i uses
        ``fold_in(step key, i)``).
      objective: (n_dims,) -> () to minimise, vmapped over particles (a traced pytree
        argument of the jit: pass the same function object, or a
        :class:`jax.tree_util.Partial` of one function, to reuse the compilation).
      lower, upper: (n_dims,) box bounds.
      params: :class:`PSOParams`.
      n_particles: swarm size (paper: 50).
      n_iterations: iterations (paper: 1000); fewer are done if the threshold is reached.

    Returns:
      :class:`PSOResult`.

    Examples:
      >>> import jax, jax.numpy as jnp
      >>> res = pso_run(jax.random.key(0), lambda z: jnp.sum(z**2), -jnp.ones(2), jnp.ones(2),
      ...               n_particles=10, n_iterations=50)
      >>> bool(res.state.global_best_value < 1e-3)
      True

    References:
      Zhao et al. 2018, eqs. 25-27; Kennedy and Eberhart (1995).
    """
    lower, upper = _box(lower, upper)
    return _run_jit(key, as_objective(objective), lower, upper, params, n_particles,
                    n_iterations)


def _jaxprs_in_params(params):
    try:
        from jax.extend.core import jaxprs_in_params  # noqa: PLC0415
    except ImportError:  # older JAX
        jaxprs_in_params = jax.core.jaxprs_in_params
    return jaxprs_in_params(params)


def uses_host_eig(objective: Objective, n_dims: int, dtype=None) -> bool:
    """Whether the objective's jaxpr calls the LAPACK ``eig`` primitive (a host call).

    Measured: a geev-based objective sharded over two forced host devices hung in every attempt,
    so :func:`pso_run_swarms` refuses that combination.
    """
    dtype = jnp.result_type(float) if dtype is None else dtype
    jaxpr = jax.make_jaxpr(objective)(jnp.zeros((n_dims,), dtype))

    def walk(jp) -> bool:
        for eqn in jp.eqns:
            if eqn.primitive.name == "eig":
                return True
            for sub in _jaxprs_in_params(eqn.params):
                if walk(sub):
                    return True
        return False

    return walk(jaxpr.jaxpr)


def pso_run_swarms(keys: Array, objective: Objective, lower: ArrayLike, upper: ArrayLike,
                   params: PSOParams = PSOParams(), *, n_particles: int = N_PARTICLES,
                   n_iterations: int = N_ITERATIONS, shard: bool | None = None,
                   chunk: int | None = None,
                   callback: Callable[[int, PSOState], None] | None = None,
                   seeds: ArrayLike | None = None,
                   gate: Callable[[Callable[[], object]], bool] | None = None
                   ) -> PSOResult | None:
    """Independent swarms, one per key: ``vmap`` of :func:`pso_run`, sharded over devices.

    Swarm s is exactly ``pso_run(keys[s], ...)``. With several processes
    (:mod:`jifem.distributed`), each runs its own block of the swarms on its own devices and the
    per-swarm results are gathered afterwards (outside jit): every process returns all swarms.
    With more than one local device (and ``shard`` not False) a process's swarm axis is sharded
    over a 1-D mesh of its devices (``NamedSharding(mesh, P("swarm"))``); its number of swarms
    must then be a multiple of the local device count. With ``chunk``, the iterations run in
    jitted chunks of that many (the results are the same) and ``callback(iterations_done,
    state)`` is called after each (progress; the state of this process's swarms); a callback
    that returns True stops the run there (the history then ends at that chunk; with several
    processes, all stop as soon as one process's callback returns True).

    Args:
      keys: (n_swarms,) PRNG keys.
      objective: (n_dims,) -> () to minimise (as in :func:`pso_run`: a
        :class:`jax.tree_util.Partial` passes its arguments traced).
      lower, upper: (n_dims,) box.
      params: :class:`PSOParams`, shared by all swarms.
      n_particles, n_iterations: per swarm.
      shard: None: shard when more than one device exists; True/False force it.
      chunk: iterations per jitted call (None: all at once).
      callback: called as ``callback(done, state)`` after each chunk, outside jit; True: stop.
      seeds: (k, n_dims) starting positions of the first k particles of every swarm (the
        others uniform; e.g. a greedy pick, :mod:`jifem.placement.greedy`); None: all uniform.
      gate: called as ``gate(program)`` before the start and before each chunk, ``program`` a
        thunk of that call (for :func:`jifem.optim.stored.pending`: a paced search's
        estimate); True: stop before it (the run is chunked, as with ``chunk``).

    Returns:
      :class:`PSOResult` with a leading (n_swarms,) axis on every field (the history (n_swarms,
      0) when the gate stopped the first chunk); None when the gate stopped the start.

    Raises:
      ValueError: when sharding over several devices an objective that calls LAPACK ``eig``
        (use the plain-jnp eigenvalue kernel, criteria method "kernel"), or when the number of
        swarms is not a multiple of the local device count.
    """
    lower, upper = _box(lower, upper)
    objective = as_objective(objective)
    if seeds is not None:
        seeds = jnp.asarray(seeds, lower.dtype).reshape(-1, lower.shape[0])
    n_dev = jax.local_device_count()
    shard = (n_dev > 1) if shard is None else bool(shard)
    shard = shard and n_dev > 1
    n_all = keys.shape[0]
    keys = distributed.take_block(keys)  # this process's swarms (all of them when alone)
    data = jax.random.key_data(keys)  # (n_swarms, ...) uint32
    impl = jax.random.key_impl(keys)
    n_swarms = data.shape[0]
    chunk = n_iterations if chunk is None else max(1, min(int(chunk), n_iterations))
    sharding = None
    if shard:
        if uses_host_eig(objective, lower.shape[0], lower.dtype):
            raise ValueError(
                "this objective calls the LAPACK eigenvalue routine (geev), which hangs when "
                f"sharded over {n_dev} devices; use the plain-jnp eigenvalue kernel (criteria "
                "method 'kernel') or pass shard=False")
        if n_swarms % n_dev:
            raise ValueError(f"{n_swarms} swarms cannot be sharded evenly over {n_dev} devices; "
                             f"use a multiple of {n_dev} or shard=False")
        mesh = Mesh(np.array(jax.local_devices()), ("swarm",))
        sharding = NamedSharding(mesh, PartitionSpec("swarm"))
        data = jax.device_put(data, sharding)
    # The path taken must not depend on the callback where several processes split the swarms:
    # process 0 may show progress while the others do not, and all must run the same chunks and
    # exchange the same stop votes.
    if (chunk == n_iterations and callback is None and gate is None
            and not distributed.is_split()):
        states, history = _run_swarms(data, objective, n_particles, lower, upper, params,
                                      n_iterations, impl, sharding, seeds)
        return distributed.gather_blocks(PSOResult(state=states, history=history), n_all,
                                         "the swarms' results")

    def gated(program) -> bool:  # every process stops at the same call
        return gate is not None and distributed.any_process(bool(gate(program)))

    def init():
        return _init_swarms(data, objective, n_particles, lower, upper, params, impl, sharding,
                            seeds)

    if gated(init):
        return None
    states = init()
    histories = []
    done = 0
    while done < n_iterations:
        n = min(chunk, n_iterations - done)

        def step(states=states, done=done, n=n):
            return _scan_swarms(data, states, objective, lower, upper, params,
                                jnp.asarray(done, jnp.int32), n, impl, sharding)

        if gated(step):
            break
        states, hist = step()
        histories.append(hist)
        done += n
        # every process stops at the same chunk (a stop on the local swarms is agreed on)
        stop = callback is not None and bool(callback(done, states))
        if distributed.any_process(stop):
            break
    history = (jnp.zeros(states.best_value.shape[:1] + (0,), states.best_value.dtype)
               if not histories else histories[0] if len(histories) == 1
               else jnp.concatenate(histories, axis=1))
    return distributed.gather_blocks(PSOResult(state=states, history=history), n_all,
                                     "the swarms' results")


def _constrain(tree, sharding):
    if sharding is None:
        return tree
    return jax.tree_util.tree_map(lambda x: jax.lax.with_sharding_constraint(x, sharding), tree)


def _swarm_keys(data, impl):
    ks = jax.vmap(jax.random.split)(jax.random.wrap_key_data(data, impl=impl))
    return ks[:, 0], ks[:, 1]


def _init_swarms_impl(data, objective, n_particles, lower, upper, params, impl, sharding,
                      seeds=None):
    data = _constrain(data, sharding)
    k_init, _ = _swarm_keys(data, impl)
    states = jax.vmap(lambda k: _start(k, objective, lower, upper, n_particles, params,
                                       seeds))(k_init)
    return _constrain(states, sharding)


def _scan_swarms_impl(data, states, objective, lower, upper, params, start, n, impl, sharding):
    data = _constrain(data, sharding)
    states = _constrain(states, sharding)
    _, k_steps = _swarm_keys(data, impl)

    def one(k, st):
        return _scan(k, st, objective, params, lower, upper, n, start)

    states, hist = jax.vmap(one)(k_steps, states)
    return _constrain(states, sharding), _constrain(hist, sharding)


_INIT_STATIC = ("n_particles", "impl", "sharding")
_SCAN_STATIC = ("n", "impl", "sharding")
_RUN_STATIC = ("n_particles", "n_iterations", "impl", "sharding")
# Stored across processes when the command line switches the store on (jifem.optim.stored).
_init_swarms = stored(jax.jit(_init_swarms_impl, static_argnames=_INIT_STATIC), _init_swarms_impl,
                      _INIT_STATIC)
_scan_swarms = stored(jax.jit(_scan_swarms_impl, static_argnames=_SCAN_STATIC), _scan_swarms_impl,
                      _SCAN_STATIC)


def _run_swarms_impl(data, objective, n_particles, lower, upper, params, n_iterations, impl, sharding,
                     seeds=None):
    states = _init_swarms_impl(data, objective, n_particles, lower, upper, params, impl, sharding,
                               seeds)
    return _scan_swarms_impl(data, states, objective, lower, upper, params,
                             jnp.zeros((), jnp.int32), n_iterations, impl, sharding)


_run_swarms = stored(jax.jit(_run_swarms_impl, static_argnames=_RUN_STATIC), _run_swarms_impl,
                     _RUN_STATIC)
