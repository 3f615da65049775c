"""The polish and decision shared by the robust searches (one tube,
:mod:`jifem.placement.robust_search`; a whole frame, :mod:`jifem.placement.frame_search`).

Given candidate search vectors (the swarms' best personal bests on the analytic criterion) and a
per-entry ratio function r(z, model) (unit-free, minimised through its worst entry):

1. ``polish_rounds`` rounds. Each round measures every candidate's per-entry ratios on the Monte
   Carlo with fixed draws (``polish``, values only) and divides them by the analytic ones
   (``screen``): a correction factor per entry, c_k = r_k(MC) / r_k(analytic). Then
   ``polish_steps`` Adam steps minimise the soft maximum of the corrected analytic ratios
   c_k r_k(analytic; z), which equal the Monte Carlo's at the round's start and have the
   analytic model's smooth gradient. The step size halves each round (a shrinking trust region);
   each candidate keeps its best iterate by the Monte Carlo.
2. The polished candidates are judged on other draws (``decide``).

The models are pytrees passed to jitted functions, so the polish and the decision share one
compilation when their draws have the same shape.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jifem._typing import Array
from jifem.optim.refine import make_refiner

#: Rounds of the corrected polish; Adam steps per round; the first round's step (on the
#: sigmoid-reparametrised variables), halved each round.
POLISH_ROUNDS = 4
POLISH_STEPS = 60
LEARNING_RATE = 0.02
STEP_DECAY = 0.5

#: r(z, model) -> (per-entry ratios (...,), () bool: the layout is usable).
RatioFn = Callable[[Array, object], tuple[Array, Array]]


class PolishOutcome(NamedTuple):
    """Outcome of :func:`polish_and_decide`.

    Attributes:
      z: (n, n_dims) the polished candidates.
      polished: (n,) their worst ratio on the ``polish`` draws (numpy).
      decided: (n,) their worst ratio on the ``decide`` draws (numpy; +inf where unusable).
      evaluations: criterion evaluations spent (measurements and Adam steps).
    """

    z: Array
    polished: np.ndarray
    decided: np.ndarray
    evaluations: int


def polish_and_decide(ratios: RatioFn, starts: Array, lower: Array, upper: Array, screen,
                      polish, decide, *, polish_steps: int = POLISH_STEPS,
                      polish_rounds: int = POLISH_ROUNDS, learning_rate: float = LEARNING_RATE,
                      tau: float = 0.01) -> PolishOutcome:
    """Polish ``starts`` on the analytic model corrected by the Monte Carlo, then judge them.

    Args:
      ratios: r(z, model) -> (per-entry ratios, usable), traceable; the worst entry is minimised.
      starts: (n, n_dims) candidate search vectors.
      lower, upper: (n_dims,) box of the search vector.
      screen: model of the analytic estimator (it steers the polish).
      polish: model of the Monte Carlo on fixed draws (the corrections).
      decide: model of the Monte Carlo on other draws (the decision).
      polish_steps, polish_rounds: Adam steps per round and rounds (0: the candidates are
        judged as they are).
      learning_rate: Adam step of the first round, halved each round.
      tau: temperature of the soft maximum over entries (ratios, unit-free).

    Returns:
      :class:`PolishOutcome`.
    """
    n = starts.shape[0]

    def masked(z, model):
        r, ok = ratios(z, model)
        return jnp.where(ok & jnp.all(jnp.isfinite(r)), r, jnp.inf)

    @jax.jit
    def measure(zs, model):  # (n, ...) per-entry ratios, inf where unusable
        return jax.lax.map(lambda z: masked(z, model), zs)

    @jax.jit
    def steer(zs, corr, lr, model):  # Adam on the corrected analytic ratios, per candidate
        def one(x0, c):
            def true_cost(z):
                return jnp.max(c * masked(z, model))

            def smooth_cost(z):
                r, _ = ratios(z, model)
                return tau * jax.nn.logsumexp(c * r / tau)

            init, update = make_refiner(true_cost, smooth_cost, lower, upper, optax.adam(lr))
            s, _ = jax.lax.scan(lambda st_, _: update(st_), init(x0), None, length=polish_steps)
            return s.best_position

        return jax.vmap(one)(zs, corr)

    def worst(r):
        return np.max(np.asarray(r).reshape(n, -1), axis=1)

    cands = starts
    r_mc = r_best = measure(cands, polish)
    best_v = worst(r_mc)
    evaluations = n
    if polish_steps > 0:
        for k in range(int(polish_rounds)):
            corr = r_mc / measure(cands, screen)
            corr = jnp.where(jnp.isfinite(corr) & (corr > 0), corr, 1.0)
            moved = steer(cands, corr, learning_rate * STEP_DECAY ** k, screen)
            r_mc = measure(moved, polish)
            v = worst(r_mc)
            evaluations += n * (1 + int(polish_steps) + 1)
            better = np.asarray(v < best_v)
            keep = jnp.asarray(better).reshape((n,) + (1,) * (r_mc.ndim - 1))
            cands = jnp.where(jnp.asarray(better)[:, None], moved, cands)
            r_mc = jnp.where(keep, r_mc, r_best)
            best_v = np.where(better, v, best_v)
            r_best = r_mc
    decided = worst(measure(cands, decide))
    return PolishOutcome(z=cands, polished=best_v, decided=decided, evaluations=evaluations + n)
