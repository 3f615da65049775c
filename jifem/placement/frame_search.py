"""Placement over a whole frame: every member assignment searched, the analytic RMSD criterion
screens and steers, the Monte Carlo decides (as :mod:`jifem.placement.robust_search` does for one
tube).

For each :class:`~jifem.placement.frame_layout.FrameSpace` (one vector of counts per member):
PSO swarms on :func:`jifem.placement.frame_criterion.worst_ratio` with the analytic estimator;
their ``n_candidates`` best personal bests (and the baseline, when it lies in the space) are
polished on the analytic model corrected entry by entry by the Monte Carlo on fixed draws and
judged on other draws (common random numbers with the baseline's), as for one tube
(:func:`jifem.placement.corrected_polish.polish_and_decide`); the best by that value over every
space is returned.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jifem._typing import Array
from jifem.optim import pso
from jifem.placement import corrected_polish as cp
from jifem.placement import frame_criterion as fc
from jifem.placement import frame_layout as fl
from jifem.sensors import Sites

#: Best swarm layouts per member assignment polished and judged.
N_CANDIDATES = 8


class FramePlacement(NamedTuple):
    """Outcome of :func:`place_frame`.

    Attributes:
      sites: the best layout (rows grouped by member; mm, rad). space: its
        :class:`~jifem.placement.frame_layout.FrameSpace`.
      value: its Monte-Carlo worst ratio to the baseline (the decision's draws).
      screened: its analytic worst ratio. polished: its worst ratio on the polish's draws.
      n_spaces: member assignments searched (after the screen, if any).
      evaluations: criterion evaluations (screen, PSO, polish, decision).
      seconds: wall time, compilation included.
    """

    sites: Sites
    space: fl.FrameSpace
    value: float
    screened: float
    polished: float
    n_spaces: int
    evaluations: int
    seconds: float


def _starts(key, space, screen, n_swarms, n_particles, n_iterations, n_starts, params,
            start):
    """(starts (k, n_dims), screened values (k,), evaluations): the swarms' ``n_starts`` best
    personal bests on the analytic worst ratio, and ``start`` (the baseline) first when given."""
    lower, upper = fl.bounds(space)

    def cost(z):
        v = fc.worst_ratio(fl.decode(z, space), screen)
        return jnp.where(jnp.isfinite(v), v, jnp.inf)

    res = pso.pso_run_swarms(jax.random.split(key, n_swarms), cost, lower, upper, params,
                             n_particles, n_iterations, shard=False)
    st = res.state
    evaluations = int(n_particles * np.sum(1 + np.asarray(st.step)))
    pos = st.best_position.reshape(-1, space.n_dims)
    val = st.best_value.reshape(-1)
    order = jnp.argsort(val)[:max(1, min(int(n_starts), pos.shape[0]))]
    starts, screened = pos[order], np.asarray(val[order])
    if start is not None:
        starts = jnp.concatenate([jnp.asarray(start, starts.dtype)[None], starts])
        screened = np.concatenate([[float(jax.jit(cost)(start))], screened])
    return starts, screened, evaluations


def rank_spaces(key: Array, problem: fc.FrameProblem, spaces, baseline: Sites, *,
                n_swarms: int = 1, n_particles: int = 16, n_iterations: int = 20,
                against: str = "entry", baseline_problem: fc.FrameProblem | None = None,
                params: pso.PSOParams | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """Screen member assignments cheaply: a short PSO on the analytic worst ratio per space.

    Args:
      key: PRNG key of the swarms (folded with each space's index).
      problem, spaces, baseline, against, baseline_problem: as in :func:`place_frame`.
      n_swarms, n_particles, n_iterations: the short PSO's sizes per space.

    Returns:
      (order (n_spaces,) of the spaces, best first; their best analytic worst ratio (n_spaces,)
      in ``spaces`` order; evaluations).
    """
    params = pso.PSOParams() if params is None else params
    values, evaluations = [], 0
    for i, space in enumerate(spaces):
        screen = fc.frame_model(problem, space.site_member(), baseline=baseline, against=against,
                                baseline_problem=baseline_problem)
        _, screened, n_eval = _starts(jax.random.fold_in(key, i), space, screen, n_swarms,
                                      n_particles, n_iterations, 1, params,
                                      fl.encode(baseline, space))
        values.append(float(np.min(screened)))
        evaluations += n_eval
    values = np.asarray(values)
    return np.argsort(values, kind="stable"), values, evaluations


def place_frame(key: Array, problem: fc.FrameProblem, spaces, baseline: Sites, *,
                decide_draws: int = 2000, polish_draws: int | None = None, n_swarms: int = 2,
                n_particles: int = 24, n_iterations: int = 30,
                polish_steps: int = cp.POLISH_STEPS, polish_rounds: int = cp.POLISH_ROUNDS,
                n_candidates: int = N_CANDIDATES, learning_rate: float = cp.LEARNING_RATE,
                against: str = "entry", n_spaces: int | None = None,
                baseline_problem: fc.FrameProblem | None = None,
                params: pso.PSOParams | None = None) -> FramePlacement:
    """Search the frame layout that minimises the worst RMSD ratio to ``baseline``.

    Args:
      key: PRNG key (split: swarms, polish draws, decision draws).
      problem: :class:`~jifem.placement.frame_criterion.FrameProblem`.
      spaces: :class:`~jifem.placement.frame_layout.FrameSpace` list (one per member
        assignment, :func:`~jifem.placement.frame_layout.frame_spaces`).
      baseline: the layout to beat (rows grouped by member), e.g. the paper's pattern repeated.
      decide_draws: Monte-Carlo draws of the decision; polish_draws: of the polish's
        corrections (default ``decide_draws``; other draws).
      n_swarms, n_particles, n_iterations: PSO sizes per space.
      polish_steps, polish_rounds: Adam steps per round and rounds of the corrected polish
        (:func:`~jifem.placement.corrected_polish.polish_and_decide`; 0: none).
      n_candidates: best swarm layouts per space polished and judged (plus the baseline itself
        where it lies in the space).
      learning_rate: Adam step of the first round, halved each round.
      against: what each entry is divided by, "entry" or "dof"
        (:func:`~jifem.placement.frame_criterion.frame_model`).
      n_spaces: search only this many member assignments, the best by :func:`rank_spaces`'s
        short screen (None: every one; the screen is skipped when there are no more).
      baseline_problem: the problem the baseline is evaluated on when its forms differ from
        ``problem``'s (:func:`~jifem.placement.frame_criterion.frame_model`).

    Returns:
      :class:`FramePlacement`.
    """
    t0 = time.perf_counter()
    params = pso.PSOParams() if params is None else params
    k_search, k_polish, k_decide = jax.random.split(key, 3)
    polish_draws = decide_draws if polish_draws is None else polish_draws
    best, evaluations = None, 0
    spaces = list(spaces)
    if n_spaces is not None and len(spaces) > n_spaces:
        order, _, evaluations = rank_spaces(jax.random.fold_in(k_search, len(spaces)), problem,
                                            spaces, baseline, against=against, params=params,
                                            baseline_problem=baseline_problem)
        spaces = [spaces[i] for i in sorted(order[:max(int(n_spaces), 1)])]
    for i, space in enumerate(spaces):
        member = space.site_member()
        kw = dict(baseline=baseline, against=against, baseline_problem=baseline_problem)
        screen = fc.frame_model(problem, member, **kw)
        polish = fc.frame_model(problem, member, k_polish, estimator="montecarlo",
                                n_draws=polish_draws, **kw)
        decide = fc.frame_model(problem, member, k_decide, estimator="montecarlo",
                                n_draws=decide_draws, **kw)
        starts, screened, n_eval = _starts(jax.random.fold_in(k_search, i), space, screen,
                                           n_swarms, n_particles, n_iterations, n_candidates,
                                           params, fl.encode(baseline, space))

        def ratios(z, fm, space=space):
            return fc.entry_ratios(fl.decode(z, space), fm)

        lower, upper = fl.bounds(space)
        out = cp.polish_and_decide(ratios, starts, lower, upper, screen, polish, decide,
                                   polish_steps=polish_steps, polish_rounds=polish_rounds,
                                   learning_rate=learning_rate, tau=fc.SOFT_MAX_TAU)
        evaluations += n_eval + out.evaluations
        j = int(np.argmin(out.decided))
        if best is None or out.decided[j] < best[0]:
            sites = fl.decode(out.z[j], space)
            best = (float(out.decided[j]), sites, space,
                    float(jax.jit(fc.worst_ratio)(sites, screen)), float(out.polished[j]))
    value, sites, space, screened, polished = best
    return FramePlacement(sites=sites, space=space, value=value, screened=screened,
                          polished=polished, n_spaces=len(spaces), evaluations=evaluations,
                          seconds=time.perf_counter() - t0)
