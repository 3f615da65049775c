"""Check a layout against a baseline on the draws of ``jifem robustness`` (several fresh seeds).

For every load case (A, B, C) and seed, the same Monte Carlo as ``jifem robustness --case C
--layout L --seed S --draws N`` (:func:`jifem.studies.cantilever.robustness_case`) for the layout
and for the baseline. Reported per entry (case x tip dof): the 95th percentile of |error| and
the worst draw's |error|, each the mean over the seeds, for both layouts, and their ratio; the
worst p95 ratio over the entries per seed and of the seed means.

    jifem place --form end --sensors 6 --criterion robust --json > end6.json
    python benchmarks/check_robust_layout.py end6.json --baseline C3 --seeds 5

``--record F --name N`` appends the result, with the layout's rows, as one JSON line to F
(docs/placement.md's tables of the tube's robust layouts are such records).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common  # noqa: E402,F401  (puts the repository root on sys.path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("layout", help="layout file (e.g. jifem place --json output) or C1..C4")
    ap.add_argument("--baseline", default="C3", help="C1..C4 or a layout file (default C3)")
    ap.add_argument("--seeds", type=int, default=5, help="seeds 100..100+n-1 (default 5)")
    ap.add_argument("--first-seed", type=int, default=100)
    ap.add_argument("--draws", type=int, default=1000)
    ap.add_argument("--dofs", default="v,w")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--record", default=None,
                    help="append the result as one JSON line to this file (with --name)")
    ap.add_argument("--name", default=None, help="the layout's name in the record")
    args = ap.parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    from jifem import paper
    from jifem.paper.reference import cantilever_reference
    from jifem.studies import cantilever as study

    dofs = [d.strip() for d in args.dofs.split(",")]
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    rows, per_seed = [], np.zeros((len(seeds), 0))
    ratios_seed = []
    for case in paper.LOAD_CASES:
        ref = cantilever_reference(paper.N_ELEMENTS, cases=(case,))
        got = {w: [study.robustness_case(case, lay, draws=args.draws, seed=s, reference=ref)
                   for s in seeds] for w, lay in (("layout", args.layout),
                                                  ("baseline", args.baseline))}
        for d in dofs:
            p95 = {w: np.array([o["p95"][d]["abs"] for o in got[w]]) for w in got}
            worst = {w: np.array([o["worst"][d]["abs"] for o in got[w]]) for w in got}
            ratios_seed.append(p95["layout"] / p95["baseline"])
            rows.append({"case": case, "dof": d,
                         "p95": float(p95["layout"].mean()),
                         "p95_baseline": float(p95["baseline"].mean()),
                         "p95_ratio": float(p95["layout"].mean() / p95["baseline"].mean()),
                         "worst": float(worst["layout"].mean()),
                         "worst_baseline": float(worst["baseline"].mean()),
                         "worst_ratio": float(worst["layout"].mean() / worst["baseline"].mean())})
    per_seed = np.max(np.array(ratios_seed), axis=0)  # (n_seeds,) worst entry per seed
    out = {"layout": args.layout, "baseline": args.baseline, "draws": args.draws, "seeds": seeds,
           "entries": rows, "worst_p95_ratio": max(r["p95_ratio"] for r in rows),
           "worst_p95_ratio_per_seed": per_seed.tolist(),
           "rows": got["layout"][0]["rows"], "baseline_rows": got["baseline"][0]["rows"]}
    if args.record:
        with open(args.record, "a") as f:
            f.write(json.dumps({"name": args.name or args.layout, **out}) + "\n")
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"{args.layout} against {args.baseline}: {len(seeds)} seeds x {args.draws} draws "
          f"(jifem robustness), means over the seeds, mm")
    print("case dof   p95   base  ratio | worst  base  ratio")
    for r in rows:
        print(f"{r['case']:>4} {r['dof']:>3} {r['p95']:6.3f} {r['p95_baseline']:6.3f} "
              f"{r['p95_ratio']:6.3f} | {r['worst']:6.2f} {r['worst_baseline']:6.2f} "
              f"{r['worst_ratio']:6.3f}")
    print(f"worst p95 ratio {out['worst_p95_ratio']:.3f}; per seed "
          + " ".join(f"{v:.3f}" for v in per_seed))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
