"""One small settings object per stage of a placement search (:mod:`jifem.placement.stages`).

:func:`~jifem.placement.search.place` and :func:`~jifem.placement.search.place_robust` take one
of these per stage instead of a flat list of keywords, so a stage's settings travel together
and a new stage adds one argument, not five. Each is a ``NamedTuple`` (immutable, hashable where
its fields are, ``._replace`` for a variant):

- :class:`SwarmConfig`: the particle swarms (:func:`~jifem.placement.stages.swarm_starts`);
- :class:`RefineConfig`: Adam on the smoothed criterion (:func:`~jifem.placement.stages.refine_many`);
- :class:`PolishConfig`: Nelder-Mead by successive halving (:func:`~jifem.placement.stages.polish`);
- :class:`EpigraphConfig`: proximal epigraph steps of a max-min criterion
  (:func:`~jifem.placement.stages.epigraph_polish`);
- :class:`CorrectedConfig`: the robust criteria's polish on the analytic model corrected by the
  Monte Carlo, and the decision on other draws
  (:func:`~jifem.placement.stages.polish_and_decide`).

:func:`from_sizes` turns a table of :mod:`jifem.placement.presets` (what ``jifem place`` runs
without flags) into these objects.
"""

from __future__ import annotations

from typing import NamedTuple

from jifem.optim import neldermead as nm
from jifem.optim import pso
from jifem.optim.refine import DEFAULT_LEARNING_RATE
from jifem.uncertainty.statistics import SOFT_MAX_TAU

__all__ = ["SwarmConfig", "RefineConfig", "PolishConfig", "EpigraphConfig", "CorrectedConfig",
           "from_sizes", "epigraph_starts"]


class SwarmConfig(NamedTuple):
    """Particle swarms: ``n_swarms`` independent swarms of ``n_particles`` for ``n_iterations``
    (each swarm vmapped over its particles, the swarms vmapped too).

    Attributes:
      n_swarms, n_particles, n_iterations: sizes (per swarm).
      params: :class:`~jifem.optim.pso.PSOParams` (inertia, acceleration; its threshold is set
        by the search's own ``threshold``).
    """

    n_swarms: int = 4
    n_particles: int = pso.N_PARTICLES
    n_iterations: int = pso.N_ITERATIONS
    params: pso.PSOParams = pso.PSOParams()


class RefineConfig(NamedTuple):
    """Adam on the smoothed criterion from the best starts, each at its tilt choice; never
    returns worse than its start.

    Attributes:
      steps: Adam steps per start (0: no refinement).
      n_starts: best starts refined.
      learning_rate: Adam step on the sigmoid-reparametrised variables (unit-free).
    """

    steps: int = 0
    n_starts: int = 8
    learning_rate: float = DEFAULT_LEARNING_RATE


class PolishConfig(NamedTuple):
    """Batched Nelder-Mead on the true criterion, by successive halving: the first round runs
    ``steps`` steps on every start, later rounds keep 1/8 of them for 4 times the steps
    (:func:`~jifem.placement.stages.halving_rounds`).

    Attributes:
      steps: steps of the first round (0: no polish).
      n_starts: starts polished (None: one per swarm).
      params: :class:`~jifem.optim.neldermead.NMParams` (its threshold is the search's).
    """

    steps: int = 0
    n_starts: int | None = None
    params: nm.NMParams = nm.NMParams()


class EpigraphConfig(NamedTuple):
    """Proximal epigraph steps (:mod:`jifem.optim.maxmin`) on the pieces of a max-min criterion
    (the gap's closest eigenvalue pairs); ignored by other criteria.

    Attributes:
      steps: steps of the first round on the ``n_starts`` best starts (a second round keeps 1/8
        of them for 4 times the steps; 0: none).
      n_starts: best starts of the first round.
    """

    steps: int = 0
    n_starts: int = 16


class CorrectedConfig(NamedTuple):
    """The robust criteria's polish and decision: the ``candidates`` best swarm layouts polished
    by ``rounds`` rounds of ``steps`` Adam steps on the analytic model, each round corrected by
    the Monte Carlo on ``polish_draws`` fixed draws, then judged on ``draws`` other draws.

    Attributes:
      steps: Adam steps per round (0: the candidates are judged as they are).
      rounds: rounds of the polish.
      candidates: best swarm layouts per layout space polished and judged (plus the baseline
        where it lies in the space).
      learning_rate: Adam step of the first round, halved each round (unit-free).
      draws: Monte-Carlo draws of the decision.
      polish_draws: draws of the corrections (None: ``draws``; other draws than the decision's).
      tau: temperature of the soft maximum over entries (ratios, unit-free).
    """

    steps: int = 60
    rounds: int = 4
    candidates: int = 8
    learning_rate: float = DEFAULT_LEARNING_RATE
    draws: int = 2000
    polish_draws: int | None = None
    tau: float = SOFT_MAX_TAU


def from_sizes(size: dict) -> dict:
    """The stage configs of a :mod:`~jifem.placement.presets` table (``swarms``,
    ``particles``, ``iterations``, ``refine``, ``polish``, ``epigraph``, and for the robust
    searches ``rounds``, ``candidates``, ``draws``), as keywords of
    :func:`~jifem.placement.search.place` (``swarm``, ``refine``, ``polish``, ``epigraph``) and,
    where the table has ``rounds``, of :func:`~jifem.placement.search.place_robust` (``swarm``,
    ``corrected``: the table's ``refine`` is then the corrected polish's steps per round).

    >>> from jifem.placement import presets
    >>> from_sizes(presets.GAP)["epigraph"]
    EpigraphConfig(steps=100, n_starts=128)
    """
    swarm = SwarmConfig(int(size["swarms"]), int(size["particles"]), int(size["iterations"]))
    if "rounds" in size:
        return dict(swarm=swarm,
                    corrected=CorrectedConfig(steps=int(size["refine"]),
                                              rounds=int(size["rounds"]),
                                              candidates=int(size["candidates"]),
                                              draws=int(size["draws"])))
    return dict(swarm=swarm, refine=RefineConfig(steps=int(size.get("refine", 0))),
                polish=PolishConfig(steps=int(size.get("polish", 0))),
                epigraph=EpigraphConfig(steps=int(size.get("epigraph", 0)),
                                        n_starts=epigraph_starts(size)))


def epigraph_starts(size: dict) -> int:
    """Starts of the epigraph steps of a :mod:`~jifem.placement.presets` table: its
    ``starts`` (every swarm's best where it has none), at most one per swarm."""
    return int(min(size.get("starts", size["swarms"]), size["swarms"]))
