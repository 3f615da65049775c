"""Losing any one grating: the ordinary robust optimum against the fail-safe one (issue #25).

For a tube in the end form with M gratings (the paper's cantilever, loads A-C, tip v, w), two
searches of ``jifem place --criterion robust`` against C3 (:func:`jifem.placement.search.
place_robust`, small sizes): the ordinary one and ``fail_safe=1``. Each found layout is then
measured on fresh Monte-Carlo draws: the p95 of the tip error |(dv, dw)|, worst load case,
intact (the price) and at its worst over the loss of any one grating
(:func:`jifem.placement.criteria.error_norm` with ``fail_safe=1``; infinite where a loss leaves
the section unobservable: with the tilt rule's one tilted grating, losing it loses torsion).

    python benchmarks/fail_safe_table.py --sensors 7 8
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sensors", type=int, nargs="+", default=[7])
    ap.add_argument("--draws", type=int, default=2000, help="fresh draws of the measurement")
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tilted", type=int, nargs="+", default=[1, 2],
                    help="tilted gratings of the tilt rule (a fail-safe layout needs >= 2)")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                  "results", "fail_safe.jsonl"))
    args = ap.parse_args(argv)
    jax = C.setup_jax()
    from jifem import paper  # noqa: PLC0415
    from jifem.placement import criteria as rc  # noqa: PLC0415
    from jifem.placement.configs import CorrectedConfig, SwarmConfig  # noqa: PLC0415
    from jifem.placement.problem import tube_problem  # noqa: PLC0415
    from jifem.placement.search import place_robust  # noqa: PLC0415
    from jifem.placement.space import tube_space  # noqa: PLC0415

    tube = tube_problem("end")
    base = paper.layout_sites("C3")
    rows = []
    for m, t in ((m, t) for m in args.sensors for t in args.tilted):
        space = tube_space(m, "end", n_tilted=t)
        found = {}
        for k in ((0,) if t <= 1 else (0, 1)):  # with one tilted grating no layout survives
            t0 = time.perf_counter()
            res = place_robust(jax.random.key(args.seed), tube, [space], base,
                               swarm=SwarmConfig(2, 16, args.iterations),
                               corrected=CorrectedConfig(steps=10, rounds=1, candidates=2,
                                                         draws=500),
                               against="entry",
                               model={"dofs": ("v", "w"), **({"fail_safe": k} if k else {})})
            found[k] = (res.sites, time.perf_counter() - t0)
        member = np.zeros(m, np.int32)
        key = jax.random.key(args.seed + 1000)
        for k, (sites, secs) in found.items():
            intact = rc.robust_model(tube, member, key, estimator="montecarlo",
                                     n_draws=args.draws, dofs=("v", "w"))
            lost = rc.robust_model(tube, member, key, estimator="montecarlo",
                                   n_draws=args.draws, dofs=("v", "w"), fail_safe=1)
            row = dict(structure=f"tube, end form, {m} gratings, {t} tilted",
                       layout="fail-safe optimum" if k else "ordinary robust optimum",
                       p95_tip_intact_mm=float(jax.jit(rc.error_norm)(sites, intact)),
                       p95_tip_worst_loss_of_one_mm=float(jax.jit(rc.error_norm)(sites, lost)),
                       search_seconds=secs, draws=args.draws,
                       layout_rows=np.column_stack([np.asarray(sites.x) / paper.LENGTH,
                                                    np.rad2deg(np.asarray(sites.theta)),
                                                    np.rad2deg(np.asarray(sites.beta))]
                                                   ).round(4).tolist())
            rows.append(row)
            print(json.dumps(row), flush=True)
    if args.out:
        os.makedirs(os.path.dirname(args.out), exist_ok=True)
        with open(args.out, "w") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
