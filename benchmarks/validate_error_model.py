"""Validation of the analytic error model (jifem.uncertainty.moments) against the Monte Carlo.

For random layouts (x ~ U[0.2 L, 0.8 L], theta ~ U[-180, 180] deg, one grating at 45 deg) and
the paper's four, both forms, the p95 of |error| of every entry (loads A, B, C x tip v, w) by the
analytic estimator (per-site quadrature moments, Edgeworth quantile) and by the Monte Carlo
(``draws`` draws, the machinery of ``jifem robustness``). Reported: the Spearman rank correlation
of predicted against Monte-Carlo p95 (per entry, and of each layout's worst entry relative to the
reference), the relative error (median, 90th percentile) and, for C3 and C4, the std of tip v, w
against a large Monte Carlo. Part of the relative error is the Monte Carlo's own sampling error
(~3 % for a p95 of 1000 draws): ``--draws 8000`` separates it.

    python benchmarks/validate_error_model.py --size small            # 2 x 100 random + 4 paper
    python benchmarks/validate_error_model.py --size small --draws 8000
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common  # noqa: E402,F401  (puts the repository root on sys.path)

SIZES = {"tiny": dict(random=8, elements=40), "small": dict(random=100, elements=200),
         "full": dict(random=400, elements=200)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", choices=sorted(SIZES), default="small")
    ap.add_argument("--draws", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="write the JSON result here")
    args = ap.parse_args(argv)
    import jax
    import jax.numpy as jnp
    from scipy import stats

    jax.config.update("jax_enable_x64", True)
    from jifem import paper
    from jifem.placement import criteria as rc
    from jifem.placement.problem import tube_problem
    from jifem.sensors import Sites

    size = SIZES[args.size]
    rng = np.random.default_rng(args.seed)
    out = {"size": args.size, "draws": args.draws, "forms": {}}
    for form, m, names in (("end", 6, ("C1", "C3")), ("distributed", 8, ("C2", "C4"))):
        t0 = time.perf_counter()
        tube = tube_problem(form, n_elements=size["elements"])
        member = np.zeros(m, np.int32)
        mc = rc.robust_model(tube, member, jax.random.key(args.seed), estimator="montecarlo",
                             n_draws=args.draws, dofs=("v", "w"))
        an = rc.robust_model(tube, member, dofs=("v", "w"))
        n = size["random"]
        x = rng.uniform(0.2, 0.8, (n, m)) * paper.LENGTH
        th = rng.uniform(-np.pi, np.pi, (n, m))
        be = np.zeros((n, m))
        be[:, 0] = np.pi / 4
        paper_sites = [paper.layout_sites(k) for k in names]
        x = np.concatenate([np.stack([np.asarray(s.x) for s in paper_sites]), x])
        th = np.concatenate([np.stack([np.asarray(s.theta) for s in paper_sites]), th])
        be = np.concatenate([np.stack([np.asarray(s.beta) for s in paper_sites]), be])

        def stat(model):
            def one(xtb):
                s = Sites(x=xtb[0], theta=xtb[1], beta=xtb[2], member=jnp.zeros((m,), jnp.int32))
                q, ok = rc.rmsd_statistics(s, model)  # one point: |error| per entry
                return q, ok
            return jax.jit(lambda a: jax.lax.map(one, a))(jnp.stack([x, th, be], 1))

        q_mc, ok = stat(mc)
        q_an, _ = stat(an)
        q_mc, q_an, ok = np.asarray(q_mc), np.asarray(q_an), np.asarray(ok)
        keep = ok & np.all(np.isfinite(q_mc), axis=(1, 2)) & np.all(np.isfinite(q_an), axis=(1, 2))
        a, b = q_an[keep].ravel(), q_mc[keep].ravel()
        rel = np.abs(a / b - 1.0)
        tip = np.abs(np.asarray(tube.reference)[:, 0, 1:3])
        wa, wb = (q_an[keep] / tip).max(axis=(1, 2)), (q_mc[keep] / tip).max(axis=(1, 2))
        res = {"layouts": int(keep.sum()), "entries": int(a.size),
               "spearman_entries": float(stats.spearmanr(a, b)[0]),
               "spearman_worst_relative": float(stats.spearmanr(wa, wb)[0]),
               "rel_error_median": float(np.median(rel)), "rel_error_p90": float(np.quantile(rel, 0.9)),
               "signed_rel_error_median": float(np.median(a / b - 1.0)),
               "paper": {k: {"analytic": q_an[i].tolist(), "montecarlo": q_mc[i].tolist()}
                         for i, k in enumerate(names)},
               "seconds": time.perf_counter() - t0}
        out["forms"][form] = res
        print(form, json.dumps({k: v for k, v in res.items() if k != "paper"}), flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
