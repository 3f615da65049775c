"""Default sizes of the placement searches: what ``jifem place`` runs without flags
(docs/placement.md reports what each gets and how long it takes on 2 cores).

Each table is a plain dict of stage sizes: ``swarms`` x ``particles`` x ``iterations`` of PSO;
``refine`` Adam steps (per round of the corrected polish for the robust searches);
``polish`` Nelder-Mead steps; ``epigraph`` proximal epigraph steps (the gap) from the best
``starts`` swarms' bests; ``rounds`` and
``candidates`` of the corrected polish; ``draws`` of its Monte Carlo (the polish's corrections
and, other draws, the decision).
"""

from __future__ import annotations

__all__ = ["GAP", "ROBUST", "FREE_BETA", "FRAME", "FRAME_SPLITS", "FRAME_X_BOUNDS",
           "REPORT_DRAWS", "RESTARTS", "sizes"]

#: The gap and the scaled criteria on a tube: many short swarms (the gap is very multimodal: the
#: best layout is the best of many basins), then, for the gap, proximal epigraph steps on the
#: best swarms' bests by successive halving (they, not the swarms, climb the gap's ridges, where
#: several eigenvalue pairs are equally close and Nelder-Mead stalls). The steps start from the
#: ``starts`` best swarms' bests only: over seeds 0-4 of both forms, the halving from the best
#: 128 of the 256 ended where the halving from all 256 did on nine of ten, with half the steps
#: (docs/placement.md, "The default `jifem place`").
GAP = dict(swarms=256, particles=20, iterations=25, refine=0, polish=0, epigraph=100,
           starts=128)
#: The robust criteria on a tube: swarms screen with the analytic error model, the best
#: ``candidates`` are polished on it corrected by the Monte Carlo, ``rounds`` rounds of
#: ``refine`` Adam steps, and decided on other draws.
ROBUST = dict(swarms=4, particles=32, iterations=60, refine=60, polish=0, epigraph=0, rounds=4,
              candidates=8, draws=4000)
#: ``--beta free`` searches 3 m variables instead of 2 m: more swarms and iterations (the screen
#: is the cheap analytic model).
FREE_BETA = dict(ROBUST, swarms=8, iterations=120)
#: The robust search over a model file's frame, per member assignment.
FRAME = dict(swarms=2, particles=24, iterations=40, refine=40, rounds=4, candidates=8,
             draws=4000)
#: Member assignments (over every candidate form) a frame search runs in full, the best by a
#: short analytic screen.
FRAME_SPLITS = 3
#: Axial bounds of a frame's gratings, fractions of each piece. Wider than the paper's tube
#: (0.2, 0.8; the tube commands keep them): on a steel tube of its own (examples/steel-tube)
#: the paper's bounds left the chosen six gratings at 0.96-1.0 of C3 in w, these at 0.84-0.88
#: (docs/placement.md).
FRAME_X_BOUNDS = (0.05, 0.95)
#: Fresh draws of a report.
REPORT_DRAWS = 1000
#: More passes of a robust search (tube or frame) under ``--budget``, each with other swarm
#: seeds, while the budget leaves time for one (:func:`jifem.placement.search.place_robust`'s
#: ``restarts``): a budget longer than one pass buys independent searches, the best decided
#: kept. One pass's value varies from seed to seed by more than a longer schedule improves it
#: (docs/placement.md, "Anytime searches"). Without ``--budget``: none unless asked.
RESTARTS = 8


def sizes(kind: str, free_beta: bool = False, **overrides) -> dict:
    """The table of ``kind`` ("gap", "robust" or "frame"; "robust" with ``free_beta``:
    :data:`FREE_BETA`), with every override that is not None in place of its default.

    Raises:
      ValueError: an unknown kind or a size out of range (counts >= 1, steps >= 0).
    """
    tables = {"gap": GAP, "robust": FREE_BETA if free_beta else ROBUST, "frame": FRAME}
    if kind not in tables:
        raise ValueError(f"unknown preset {kind!r}; choose from {sorted(tables)}")
    out = dict(tables[kind])
    for k, v in overrides.items():
        if v is None:
            continue
        lo = 1 if k in ("swarms", "particles", "iterations", "candidates", "draws",
                        "starts") else 0
        if int(v) < lo:
            raise ValueError(f"{k} must be >= {lo}, got {v}")
        out[k] = int(v)
    return out
