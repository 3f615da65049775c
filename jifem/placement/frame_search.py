"""Placement over a whole frame: every member assignment searched, the analytic RMSD criterion
screens and steers, the Monte Carlo decides (as :mod:`jifem.placement.robust_search` does for one
tube).

For each :class:`~jifem.placement.frame_layout.FrameSpace` (one vector of counts per member):
PSO swarms on :func:`jifem.placement.frame_criterion.worst_ratio` with the analytic estimator,
Adam refinement of the best particles (and of the baseline, when it lies in the space) on its
soft maximum, then the ``n_candidates`` best
layouts of every space are judged by the Monte Carlo on many draws (common random numbers with
the baseline's); the best by that value is returned.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jifem._typing import Array
from jifem.optim import pso
from jifem.optim.refine import make_refiner
from jifem.placement import frame_criterion as fc
from jifem.placement import frame_layout as fl
from jifem.sensors import Sites

N_CANDIDATES = 12


class FramePlacement(NamedTuple):
    """Outcome of :func:`place_frame`.

    Attributes:
      sites: the best layout (rows grouped by member; mm, rad). space: its
        :class:`~jifem.placement.frame_layout.FrameSpace`.
      value: its Monte-Carlo worst ratio to the baseline (the decision's draws).
      screened: its analytic worst ratio.
      evaluations: criterion evaluations (PSO, refinement, decision).
      seconds: wall time, compilation included.
    """

    sites: Sites
    space: fl.FrameSpace
    value: float
    screened: float
    evaluations: int
    seconds: float


def _search_space(key, space, screen, n_swarms, n_particles, n_iterations, refine_steps,
                  n_refine, n_candidates, learning_rate, params, start):
    lower, upper = fl.bounds(space)

    def cost(z):
        v = fc.worst_ratio(fl.decode(z, space), screen)
        return jnp.where(jnp.isfinite(v), v, jnp.inf)

    def smooth(z):
        return fc.soft_worst_ratio(fl.decode(z, space), screen)

    res = pso.pso_run_swarms(jax.random.split(key, n_swarms), cost, lower, upper, params,
                             n_particles, n_iterations, shard=False)
    st = res.state
    evaluations = int(n_particles * np.sum(1 + np.asarray(st.step)))
    pos = st.best_position.reshape(-1, space.n_dims)
    order = jnp.argsort(st.best_value.reshape(-1))
    cands = [pos[order[:n_candidates]]]
    n_refine = int(min(n_refine, pos.shape[0]))
    if refine_steps > 0 and n_refine > 0:
        init, update = make_refiner(cost, smooth, lower, upper, optax.adam(learning_rate))

        @jax.jit
        def refine(starts):
            def one(x0):
                s, _ = jax.lax.scan(lambda s, _: update(s), init(x0), None, length=refine_steps)
                return s.best_position
            return jax.vmap(one)(starts)

        starts = pos[order[:n_refine]]
        if start is not None:  # the baseline itself, when it lies in this space
            starts = jnp.concatenate([start[None], starts])
        cands.insert(0, refine(starts))
        evaluations += starts.shape[0] * refine_steps
    elif start is not None:
        cands.insert(0, start[None])
    return jnp.concatenate(cands)[:max(n_candidates, 1)], evaluations


def place_frame(key: Array, problem: fc.FrameProblem, spaces, baseline: Sites, *,
                decide_draws: int = 2000, n_swarms: int = 2, n_particles: int = 24,
                n_iterations: int = 30, refine_steps: int = 20, n_refine: int = 4,
                n_candidates: int = N_CANDIDATES, learning_rate: float = 0.01,
                params: pso.PSOParams | None = None) -> FramePlacement:
    """Search the frame layout that minimises the worst RMSD ratio to ``baseline``.

    Args:
      key: PRNG key (split: swarms, decision draws).
      problem: :class:`~jifem.placement.frame_criterion.FrameProblem`.
      spaces: :class:`~jifem.placement.frame_layout.FrameSpace` list (one per member
        assignment, :func:`~jifem.placement.frame_layout.frame_spaces`).
      baseline: the layout to beat (rows grouped by member), e.g. the paper's pattern repeated.
      decide_draws: Monte-Carlo draws of the decision.
      n_swarms, n_particles, n_iterations: PSO sizes per space; refine_steps, n_refine: Adam;
      n_candidates: layouts per space the Monte Carlo judges.

    Returns:
      :class:`FramePlacement`.
    """
    t0 = time.perf_counter()
    params = pso.PSOParams() if params is None else params
    k_search, k_decide = jax.random.split(key)
    best, evaluations = None, 0
    for i, space in enumerate(spaces):
        member = space.site_member()
        screen = fc.frame_model(problem, member, baseline=baseline)
        decide = fc.frame_model(problem, member, k_decide, estimator="montecarlo",
                                n_draws=decide_draws, baseline=baseline)
        cands, n_eval = _search_space(jax.random.fold_in(k_search, i), space, screen, n_swarms,
                                      n_particles, n_iterations, refine_steps, n_refine,
                                      n_candidates, learning_rate, params,
                                      fl.encode(baseline, space))

        @jax.jit
        def judge(zs, fm):
            def one(z):
                v = fc.worst_ratio(fl.decode(z, space), fm)
                return jnp.where(jnp.isfinite(v), v, jnp.inf)
            return jax.lax.map(one, zs)

        decided = np.asarray(judge(cands, decide))
        evaluations += n_eval + int(cands.shape[0])
        j = int(np.argmin(decided))
        if best is None or decided[j] < best[0]:
            sites = fl.decode(cands[j], space)
            best = (float(decided[j]), sites, space,
                    float(jax.jit(fc.worst_ratio)(sites, screen)))
    value, sites, space, screened = best
    return FramePlacement(sites=sites, space=space, value=value, screened=screened,
                          evaluations=evaluations, seconds=time.perf_counter() - t0)
